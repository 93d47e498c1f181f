"""tune, learn, atlas: searches on Ray. tune and learn run CMA-ES over a gait (learn then
adds the shape to the catalog); atlas runs the synthesized gait on every tree of N modules."""

from __future__ import annotations

import json
from pathlib import Path

from conro_mj.cli import UsageError, _decided, robot_from_arg
from conro_mj.cli.arguments import (
    CATALOG_HELP,
    _count,
    _engine_args,
    _force_arg,
    _friction,
    _positive_int,
    _probe_address,
    _seconds,
)
from conro_mj.paths import check_output, write_files
from conro_mj.robot.assembly import robots

NAME_CHARS = set("abcdefghijklmnopqrstuvwxyz0123456789_-")


def register(subparsers) -> None:
    t = subparsers.add_parser(
        "tune", help="tune a gait with CMA-ES over perturbed starts",
        description="CMA-ES over a catalog gait's waves (or, for a shape the catalog does not "
        "know, the synthesis parameters), each candidate scored over K seeded perturbed "
        "starts; runs on Ray.")
    t.add_argument("robot", help="catalog entry, robot name or assembly file")
    _batch_args(t, evals=100, seconds=10.0, seeds=3)
    t.add_argument("--write", action="store_true",
                   help="store the best gait in the catalog entry's file")
    t.add_argument("--start", choices=["catalog", "synthesized"], default="catalog",
                   help="a catalog entry's search starts from its gait (default) or from the "
                   "gait synthesized from its structure")
    t.set_defaults(func=cmd_tune)

    le = subparsers.add_parser(
        "learn", help="tune a synthesized gait and add the shape to the catalog",
        description="Synthesize a gait from the discovered structure of a shape the catalog "
        "does not know, tune it with CMA-ES, and write catalog/NAME.json with structural "
        "role names.")
    le.add_argument("robot", metavar="FILE.json", help="assembly file (or robot name)")
    le.add_argument("--name", required=True, help="the new entry's name (file NAME.json)")
    _batch_args(le, evals=100, seconds=10.0, seeds=3)
    le.set_defaults(func=cmd_learn)

    at = subparsers.add_parser(
        "atlas", help="the synthesized gait on every tree of N modules",
        description="Run the gait synthesized from structure on every straight-buildable tree "
        "of N modules, on Ray; count the shapes that move their own length without tipping.")
    at.add_argument("--modules", type=int, required=True, metavar="N",
                    help="modules per tree: every straight-buildable tree of N modules")
    at.add_argument("--seconds", type=_seconds, default=20.0, help="gait seconds (default 20)")
    at.add_argument("--tune", type=int, default=0, metavar="EVALS",
                    help="tune each shape first with this many CMA-ES candidates of 10 s, "
                    "scored by displacement")
    at.add_argument("--hold", action="store_true",
                    help="walk each gait closed loop, held to its start heading by the modules' "
                    "inertial sensors on the side swing's assumed effect (no bench calibration)")
    at.add_argument("--out", metavar="atlas.csv", help="write one row per shape")
    at.add_argument("--plot", metavar="atlas.png", help="draw displacement against robot "
                    "length per shape (.png, .svg or .pdf)")
    at.add_argument("--limit", type=int, default=None, help="only the first N shapes")
    at.add_argument("--sample", type=int, default=None, metavar="K",
                    help="a seeded random sample of K shapes (for sizes too large to run whole)")
    at.add_argument("--sample-seed", type=_count, default=0, help="seed of the sample")
    at.add_argument("--seed", type=_count, default=0, help="seed of the tuning")
    _force_arg(at)
    _engine_args(at)
    at.add_argument("--json", action="store_true", help="print one JSON summary object")
    at.set_defaults(func=cmd_atlas)


def _batch_args(p, evals: int, seconds: float, seeds: int) -> None:
    """The options every tuning command shares."""
    from conro_mj.runs.tune import OBJECTIVES

    p.add_argument("--evals", type=int, default=evals,
                   help=f"CMA-ES candidates, the start included (default {evals})")
    p.add_argument("--seconds", type=_seconds, default=seconds,
                   help=f"gait seconds per run (default {seconds:g})")
    p.add_argument("--seeds", type=int, default=seeds,
                   help=f"perturbed starts per candidate (default {seeds})")
    p.add_argument("--seed", type=_count, default=0, help="seed of the search and the starts")
    _engine_args(p)
    p.add_argument("--catalog", default=None, help=CATALOG_HELP)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--friction", type=float, nargs="+", default=None, metavar="F",
                   help="floor friction of every run (default 0.3); several values score "
                   "every start on each floor")
    p.add_argument("--objective", choices=OBJECTIVES, default="heading",
                   help="what a run scores: distance along the gait's heading, straying "
                   "penalised (default), or displacement in any direction (the atlas's)")
    p.add_argument("--sigma", type=float, default=None,
                   help="initial CMA-ES step as a fraction of each parameter's range (default "
                   "0.05 for a catalog gait, 0.15 for synthesis parameters)")
    p.add_argument("--carry", action="store_true",
                   help="a legged robot must carry its body: spine clear of the floor, every "
                   "foot lifting, the body's height steady (docs/catalog.md, \"Gait quality\")")


def cmd_tune(args) -> int:
    from conro_mj.control import catalog as cat
    from conro_mj.runs import tune

    budget = _tune_budget(args)
    catalog = cat.load_catalog(args.catalog)
    assembly = cat.robot_assembly(args.robot, catalog)
    target = tune.target_for(assembly, catalog, Path(args.robot).stem, start=args.start)
    if args.write and target.kind != "catalog":
        raise UsageError(f"{args.robot} is not in the catalog, so there is no file to write; "
                         f"use: conro-mj learn {args.robot} --name NAME")
    best = tune.tune(target, **budget)
    written = None
    if args.write:
        spec = cat.find(catalog, target.name)
        raw = json.loads(spec.path.read_text())
        raw["gait"] = best.gait
        write_files({spec.path: json.dumps(raw, indent=1) + "\n"}, "the catalog entry")
        written = str(spec.path)
    info = _tune_info(target, best, written)
    _decided()
    if args.json:
        print(json.dumps(info))
    else:
        print(f"tuned {target.name} ({target.kind} gait, scoring {best.objective}): score "
              f"{best.start_score:.3f} -> {best.score:.3f} after {best.evaluations} candidates "
              f"x {args.seeds} starts of {args.seconds:g} s; best {_measured(info)}")
        if written:
            print(f"wrote {written}")
    return 0


def _tune_budget(args) -> dict:
    """tune.tune's keyword arguments from the options tune and learn share, checked."""
    _probe_address(args)
    return {"evals": _positive_int(args.evals, "--evals"),
            "seeds": _positive_int(args.seeds, "--seeds"),
            "seconds": args.seconds,  # (checked by its argparse type, _seconds)
            "seed": args.seed, "workers": args.workers, "address": args.address,
            "progress": not args.json, "sigma0": args.sigma, "objective": args.objective,
            "friction": [_friction(f) for f in args.friction] if args.friction else None,
            "carry": args.carry}


def _tune_info(target, best, written) -> dict:
    return {"robot": target.name, "gait_source": target.kind, "objective": best.objective,
            "start_score": round(best.start_score, 4), "score": round(best.score, 4),
            "evaluations": best.evaluations, "history": [round(h, 4) for h in best.history],
            "distances_m": [round(r.get("distance_m", float("nan")), 3) for r in best.runs],
            "displacements_m": [round(r.get("displacement_m", float("nan")), 3)
                                for r in best.runs],
            "written": written, "gait": best.gait}


def _measured(info: dict) -> str:
    """What the objective scored, run by run, for a line of text output."""
    if info["objective"] == "displacement":
        return f"displacements {info['displacements_m']} m"
    return f"distances along the heading {info['distances_m']} m"


def cmd_learn(args) -> int:
    from conro_mj.control import catalog as cat
    from conro_mj.runs import tune

    if not args.name or not set(args.name) <= NAME_CHARS or args.name[0] in "-_":
        raise UsageError(f"--name must be lower-case letters, digits, '_' or '-' (starting "
                         f"with a letter or digit), got {args.name!r}")
    budget = _tune_budget(args)
    catalog = cat.load_catalog(args.catalog)
    if any(e.name == args.name for e in catalog):
        raise UsageError(f"the catalog already has an entry named {args.name!r}")
    out = Path(args.catalog) / f"{args.name}.json"
    if out.exists():
        raise UsageError(f"{out} already exists")
    assembly = robot_from_arg(args.robot)
    parts = robots(assembly)
    if len(parts) > 1:
        others = ", ".join(str(m) for part in parts[1:] for m in part)
        raise UsageError(f"{args.robot} holds {len(parts)} separate robots (modules {others} "
                         f"are not docked to module {parts[0][0]}); a catalog entry is one robot")
    target = tune.target_for(assembly, catalog, args.name)
    if target.kind == "catalog":
        raise UsageError(f"{args.robot} is already in the catalog as {target.name!r}; "
                         f"tune it with: conro-mj tune {target.name}")
    target = tune.Target(args.name, target.kind, target.assembly, target.mapping,
                         target.gait, target.configuration)
    best = tune.tune(target, **budget)
    entry = {"name": args.name,
             "description": f"Learned from {Path(args.robot).name}: a gait synthesized from "
             f"the discovered structure, tuned by CMA-ES ({best.evaluations} candidates x "
             f"{args.seeds} perturbed starts of {args.seconds:g} s, seed {args.seed}, "
             f"scoring {args.objective}).",
             "assembly": target.assembly,
             "roles": {str(m): r for m, r in sorted(target.mapping.items())},
             "gait": best.gait}
    write_files({out: json.dumps(entry, indent=1) + "\n"}, "the catalog entry")
    try:
        cat.load_catalog(args.catalog)
    except cat.CatalogError:
        out.unlink()  # nothing half-written
        raise
    info = _tune_info(target, best, str(out))
    _decided()
    if args.json:
        print(json.dumps(info))
    else:
        print(f"learned {args.name} (scoring {best.objective}): score "
              f"{best.start_score:.3f} -> {best.score:.3f}; best {_measured(info)}; wrote {out}")
    return 0


def cmd_atlas(args) -> int:
    from conro_mj.runs import atlas

    _positive_int(args.modules, "--modules")
    from conro_mj.topology.enumerate import check_size

    check_size(args.modules, "--modules", force=args.force)
    _probe_address(args)
    if args.limit is not None:
        _positive_int(args.limit, "--limit")
    if args.sample is not None:
        _positive_int(args.sample, "--sample")
        if args.limit is not None:
            raise UsageError("--sample and --limit each choose the shapes: give one of them")
    if args.out:
        check_output(args.out, "--out")
    if args.plot:
        from conro_mj.runs.plots import FORMATS

        check_output(args.plot, "--plot", FORMATS)
    if args.tune < 0:
        raise UsageError(f"--tune must be a non-negative number of evaluations, got {args.tune}")
    rows, info = atlas.atlas(args.modules, args.seconds, tune_evals=args.tune,
                             workers=args.workers, address=args.address, seed=args.seed,
                             progress=not args.json, limit=args.limit, sample=args.sample,
                             sample_seed=args.sample_seed, hold=args.hold)
    if args.out:
        atlas.write_csv(rows, args.out)
    if args.plot:
        from conro_mj.runs.plots import atlas_figure

        atlas_figure(rows, args.plot, f"{info['moved']} of {info['shapes']} trees of "
                     f"{args.modules} modules moved their own length in {args.seconds:g} s"
                     + (", heading held" if args.hold else ""))
    _decided()
    if args.json:
        print(json.dumps(info))
    else:
        print(f"{info['modules']} modules: {info['moved']} of {info['shapes']} shapes moved "
              f"their own length in {args.seconds:g} s without tipping"
              + (", heading held" if args.hold else "") + f" ({info['fraction']:.1%}); "
              f"{info['tipped']} tipped, {info['failed']} failed; {info['wall_s']:.1f} s"
              + (f"; rows in {args.out}" if args.out else ""))
        if args.plot:
            print(f"plot: {args.plot}")
    return 0
