"""The `conro-mj` command line: thin subcommands over the package's public functions.

Exit codes: 0 success, 2 bad input (an InputError: bad file, unknown name, invalid assembly,
bad option or output path), 3 unknown configuration, 4 physics diverged, 130 interrupted
(Ctrl-C). Any other exception is a bug: it shows its traceback (exit 1).

Longer than 500 lines on purpose: one thin function per subcommand and the parser that
lists them, so `conro-mj --help` and its handlers are read in one place.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
from pathlib import Path

import numpy as np

from conro_mj.errors import InputError
from conro_mj.paths import VIDEO_SUFFIXES, check_output, write_files
from conro_mj.physics.sim import PhysicsDiverged
from conro_mj.robot import shapes
from conro_mj.robot.assembly import Assembly, robots

__all__ = [
    "EXIT_BAD_INPUT", "EXIT_DIVERGED", "EXIT_INTERRUPTED", "EXIT_UNKNOWN", "UsageError",
    "build_parser", "console", "main", "robot_from_arg",
]

EXIT_BAD_INPUT = 2
EXIT_UNKNOWN = 3
EXIT_DIVERGED = 4
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report a Ctrl-C


class UsageError(InputError):
    """Bad input from the command line; printed as `error: ...`, exit 2."""


def robot_from_arg(name_or_file: str) -> Assembly:
    """A builder name (quadruped, snake6, ...) or a path to an assembly JSON file."""
    robot = shapes.builder_or_file(name_or_file)
    if robot is not None:
        return robot
    raise UsageError(
        f"{name_or_file!r} is neither a robot name ({', '.join(shapes.BUILDERS)}) nor a file"
    )


def cmd_assemble(args) -> int:
    from conro_mj.robot.model import build_model
    from conro_mj.robot.module import SEGMENTS

    out = check_output(args.out, "--out")
    for seg in SEGMENTS:  # robot.save writes the meshes beside the XML
        check_output(out.parent / f"{seg}.stl", "the mesh beside --out,")
    assembly = robot_from_arg(args.robot)
    robot = build_model(assembly)
    out = robot.save(out)
    from conro_mj.robot.assembly import robots

    info = {"xml": str(out), "modules": len(robot.docked_ids), "spare": len(assembly.spare),
            "robots": len(robots(assembly)), "scene_modules": len(robot.modules),
            "bodies": robot.model.nbody, "joints": robot.model.njnt,
            "actuators": robot.model.nu, "welds": len(robot.welds),
            "mass_kg": round(float(sum(robot.model.body_mass[b] for m in robot.docked_ids
                                       for b in robot.modules[m].body.values())), 6),
            "root_module": robot.root}
    _decided()
    if args.json:
        print(json.dumps(info))
    else:
        others = info["scene_modules"] - info["modules"] - info["spare"]
        more = info["robots"] - 1
        extra = (f" (and {more} more robot{'s' if more > 1 else ''} of {others} modules "
                 "beside it)" if more else "")
        print(f"wrote {out}: {info['modules']} modules{extra}, {info['welds']} loop welds, "
              f"{info['mass_kg']} kg, root module {robot.root}")
    return 0


def cmd_discover(args) -> int:
    from conro_mj.runs import pipeline

    if not 0.0 <= args.loss < 1.0:
        raise UsageError(f"--loss must be in [0, 1), got {args.loss}")
    friction = _friction(args.friction)
    result = pipeline.discover(robot_from_arg(args.robot), loss=args.loss, seed=args.seed,
                               friction=friction)
    _decided()
    if args.json:
        print(json.dumps(result.to_json()))
        return 0
    print(f"order (DFS from the host): {' '.join(map(str, result.order))}")
    for m in result.order:
        ports = result.adjacency[m]
        shown = "no answer" if ports is None else "  ".join(
            f"{p}:{'-' if x is None else x}" for p, x in enumerate(ports, 1))
        print(f"  module {m:>3}  {shown}")
    print(f"{result.messages} messages, {result.hops} hops, {result.retries} retries after "
          f"lost frames, {result.probes} probes of free ports, {result.link_time_s:.3f} s of "
          f"link time, complete: {result.complete}")
    if result.missing:
        print(f"  no adjacency list from: {' '.join(map(str, result.missing))}")
    if result.not_reached:
        print(f"  powered but not reached: {' '.join(map(str, result.not_reached))}")
    for line in result.differences:
        print(f"  differs from the plan: {line}")
    return 0


def cmd_identify(args) -> int:
    from conro_mj.control import catalog as cat
    from conro_mj.runs import pipeline

    catalog = cat.load_catalog(args.catalog)
    worst = 0
    failed = False
    for f in args.files:  # every file is reported, a bad one as an error line or object
        try:
            who = pipeline.identify(robot_from_arg(f), catalog)
        except InputError as e:
            failed = True
            if args.json:
                print(json.dumps({"file": f, "error": str(e)}))
            else:
                print(f"error: {f}: {e}" if f not in str(e) else f"error: {e}", file=sys.stderr)
            continue
        if args.json:
            d = who.to_json()
            print(json.dumps({"file": f, "match": d["match"], "mapping": d["mapping"],
                              "key": d["key"], "nearest": d["nearest"],
                              "automorphisms": d["automorphisms"], "anchored": d["anchored"],
                              "chosen_by": d["chosen_by"]}))
        elif who.match:
            roles = ", ".join(f"{m}={r}" for m, r in sorted(who.mapping.items()))
            print(f"{f}: {who.match} ({roles})")
        else:
            near = ", ".join(f"{n} ({s:.2f})" for n, s in who.nearest)
            print(f"{f}: unknown configuration; nearest: {near}")
        if who.match is None:
            worst = EXIT_UNKNOWN
    return EXIT_BAD_INPUT if failed else worst


def cmd_walk(args) -> int:
    from conro_mj.control import catalog as cat
    from conro_mj.control.gait import CONTROL_PERIOD
    from conro_mj.runs import pipeline

    if args.seconds < CONTROL_PERIOD:  # (finite and at most MAX_SECONDS: its type, _seconds)
        raise UsageError(f"--seconds must be a finite number >= {CONTROL_PERIOD} (one servo "
                         f"command), got {args.seconds}")
    friction = _friction(args.friction)
    if (args.robot is None) == (args.assembly is None):
        raise UsageError("walk needs a robot name or --assembly FILE.json (one of them)")
    robot = args.robot or args.assembly
    assembly = robot_from_arg(robot)
    catalog = cat.load_catalog(args.catalog)
    if args.viewer and args.no_record:
        raise UsageError("--viewer shows the recording; it cannot go with --no-record")
    if args.record and args.no_record:
        raise UsageError("--record PATH and --no-record exclude each other")
    name = Path(robot).stem
    if args.video:
        check_output(args.video, "--video", VIDEO_SUFFIXES)
    if args.plot:
        from conro_mj.runs.plots import FORMATS

        check_output(args.plot, "--plot", FORMATS)
    progress = not args.json  # drawn only when stderr is a terminal (conro_mj/progress.py)
    options = {"seed": args.seed, "gait_source": "catalog" if args.catalog_only else "auto",
               "friction": friction}
    if args.to is not None or args.heading is not None:
        from conro_mj.runs.steer import Command

        if args.to is not None and args.heading is not None:
            raise UsageError("--to X Y and --heading DEG exclude each other")
        try:
            options["steer"] = Command(heading_deg=args.heading or 0.0, goal=args.to)
        except InputError as e:
            raise UsageError(f"--to/--heading: {e}") from None
    recording = None
    if not args.no_record:
        from conro_mj.runs import record

        recording = Path(args.record) if args.record else record.default_path(name)
        check_output(recording, "--record" if args.record else "the recording")
        run, recording = record.record_walk(assembly, recording, args.seconds, catalog=catalog,
                                            spawn_viewer=args.viewer, name=name,
                                            video=args.video, progress=progress, **options)
    elif args.video:
        from conro_mj.runs import record

        run, _ = record.render_video(assembly, args.video, args.seconds, catalog=catalog,
                                     progress=progress, **options)
    else:
        run = pipeline.walk(assembly, seconds=args.seconds, catalog=catalog, progress=progress,
                            **options)
    run.recording = None if recording is None else str(recording)
    run.video = None if args.video is None else str(args.video)
    if args.plot and run.walk is not None:
        from conro_mj.runs.plots import walk_figure

        extra = {}
        if run.steering is not None:
            st = run.steering
            extra["estimated"] = st.to_world(st.trace[:, 2:4])
            if st.command.goal is not None:
                extra["goal"] = st.to_world(st.command.goal)[0]
        walk_figure(run.walk, args.plot, f"{name}: {run.walk.distance_m:.3f} m along the "
                    f"heading in {run.walk.seconds:g} s", **extra)
    _decided()
    if args.json:
        print(json.dumps(run.to_json()))
    else:
        for line in pipeline.summary_lines(run):
            print(line)
        if args.plot and run.walk is not None:
            print(f"plot: {args.plot}")
    return EXIT_UNKNOWN if run.walk is None else 0


def _positive_int(value: int, flag: str) -> int:
    if value < 1:
        raise UsageError(f"{flag} must be a positive integer, got {value}")
    return value


def _seconds(text: str) -> float:
    """argparse type of every --seconds: simulated seconds, finite, > 0, at most MAX_SECONDS."""
    from conro_mj.control.gait import MAX_SECONDS

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and 0 < value <= MAX_SECONDS):
        raise argparse.ArgumentTypeError(
            f"must be simulated seconds in (0, {MAX_SECONDS:g}], got {text}")
    return value


def _finite(text: str) -> float:
    """argparse type of --to and --heading: a finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return value


def _count(text: str) -> int:
    """argparse type of every --seed and --workers: a non-negative integer."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text}")
    return value


class _Parser(argparse.ArgumentParser):
    """Bad options are bad input like any other: one line `error: ...`, exit 2 (argparse
    would print its usage first); --help still shows the usage."""

    def error(self, message: str):
        raise UsageError(f"{self.prog}: {message} (see {self.prog} --help)")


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


def _probe_address(args) -> None:
    """A cluster --address that does not answer fails now, before any work, in one line."""
    if args.address:
        from conro_mj.runs import engine

        engine.probe(args.address)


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


CATALOG_HELP = "catalog directory (default: the catalog/ beside the conro_mj package)"
NAME_CHARS = set("abcdefghijklmnopqrstuvwxyz0123456789_-")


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
                             sample_seed=args.sample_seed)
    if args.out:
        atlas.write_csv(rows, args.out)
    if args.plot:
        from conro_mj.runs.plots import atlas_figure

        atlas_figure(rows, args.plot, f"{info['moved']} of {info['shapes']} trees of "
                     f"{args.modules} modules moved their own length in {args.seconds:g} s")
    _decided()
    if args.json:
        print(json.dumps(info))
    else:
        print(f"{info['modules']} modules: {info['moved']} of {info['shapes']} shapes moved "
              f"their own length in {args.seconds:g} s without tipping ({info['fraction']:.1%}); "
              f"{info['tipped']} tipped, {info['failed']} failed; {info['wall_s']:.1f} s"
              + (f"; rows in {args.out}" if args.out else ""))
    return 0


def cmd_enumerate(args) -> int:
    from conro_mj.topology import enumerate as en

    if args.max_modules < 1:
        raise UsageError(f"--max-modules must be at least 1, got {args.max_modules}")
    en.check_size(args.max_modules, "--max-modules", args.orientations, args.force)
    data = en.count_configurations(args.max_modules, args.orientations,
                                   progress=not args.json,
                                   buildable=not args.no_buildable)
    _decided()
    if args.json:
        print(json.dumps(data))
        return 0
    view = "belly-up/down told apart" if args.orientations else "orientations ignored"
    print(f"non-isomorphic Conro trees ({view}):")
    print(f"{'modules':>8} {'configurations':>15} {'straight-buildable':>19}")
    for n, c in data["counts"].items():
        b = "-" if data["straight_buildable"] is None else data["straight_buildable"][n]
        print(f"{n:>8} {c:>15} {b:>19}")
    return 0


def cmd_catalog(args) -> int:
    from conro_mj.control import catalog as cat

    catalog = cat.load_catalog(args.catalog)
    if args.action == "list":
        if args.name:
            raise UsageError(f"catalog list takes no NAME, got {args.name!r}")
        rows = [{"name": e.name, "modules": len(e.configuration.modules),
                 "file": e.data.path.name, "description": e.data.description}
                for e in sorted(catalog, key=lambda e: e.name)]
        if args.json:
            print(json.dumps(rows))
        else:
            for r in rows:
                print(f"{r['name']:<12} {r['modules']:>2} modules  {r['description']}")
        return 0
    if not args.name:
        raise UsageError("catalog show needs a NAME (see: conro-mj catalog list)")
    spec = cat.find(catalog, args.name)
    data = json.loads(spec.path.read_text())
    if args.json:
        print(json.dumps(data))
    else:
        print(f"{spec.name}: {spec.description}")
        print(f"file: {spec.path}")
        print(f"gait: period {spec.gait.period:.3f} s, heading {spec.gait.heading_deg:g} deg "
              f"of role {spec.gait.heading_role}")
        for m, role in spec.roles.items():
            waves = spec.gait.roles.get(role, {})
            shown = "  ".join(
                f"{j} {np.degrees(w.offset):+.1f}{np.degrees(w.amplitude):+.1f}sin(.+{w.phase:.2f})"
                for j, w in waves.items())
            print(f"  module {m:>3} {role:<20} {shown}")
    return 0


def cmd_reconfigure(args) -> int:
    from conro_mj.control import catalog as cat
    from conro_mj.runs import reconfigure, scenario

    if args.record and args.no_record:
        raise UsageError("--record PATH and --no-record exclude each other")
    catalog = cat.load_catalog(args.catalog)
    overrides = {k: v for k, v in (("seconds", args.seconds), ("seed", args.seed))
                 if v is not None}
    sc = scenario.load_scenario(args.scenario, catalog, overrides)
    recording = None
    if not args.no_record:
        from conro_mj.runs import record

        recording = Path(args.record) if args.record else record.default_path(sc.name)
        check_output(recording, "--record" if args.record else "the recording")
    if recording is None:
        outcome = reconfigure.run_scenario(sc, catalog)
    else:
        from conro_mj.runs.record_scenario import record_scenario

        outcome = record_scenario(sc, recording, catalog)
    _decided()
    if args.json:
        print(json.dumps(outcome.to_json()))
        return 0
    for line in reconfigure.summary_lines(outcome):
        print(line)
    return 0


def cmd_sweep(args) -> int:
    from conro_mj.runs import sweep

    check_output(args.out, "--out")
    _probe_address(args)
    rows = sweep.run_spec(args.spec, seed=args.seed, workers=args.workers,
                          address=args.address)
    sweep.write_csv(rows, args.out)
    _decided()
    if args.json:
        print(json.dumps(rows))
    else:
        print(f"{len(rows)} runs -> {args.out}")
    return 0


def _friction(value: float | None) -> float:
    """The --friction option checked (positive, finite); None: the default floor."""
    from conro_mj.robot import module as mod
    from conro_mj.robot.model import check_friction

    if value is None:
        return mod.FLOOR_FRICTION
    try:
        return check_friction(value)
    except InputError as e:
        raise UsageError(f"--{e}") from None


def _friction_arg(p) -> None:
    from conro_mj.robot import module as mod

    p.add_argument("--friction", type=float, default=None, metavar="F",
                   help="floor sliding friction, a positive number (default "
                   f"{mod.FLOOR_FRICTION}: Delrin on a hard floor, see conro_mj/robot/module.py)")


def _robot_arg(p) -> None:
    p.add_argument("robot", help="assembly JSON file or robot name "
                   f"({', '.join(shapes.BUILDERS)})")


def _force_arg(p) -> None:
    from conro_mj.topology.enumerate import LIMIT_S

    p.add_argument("--force", action="store_true",
                   help=f"run a size whose enumeration would take more than {LIMIT_S / 60:g} "
                   "min (refused otherwise, with the estimate)")


def _engine_args(p) -> None:
    """Where the runs of a batch go (conro_mj.runs.engine)."""
    p.add_argument("--workers", type=_count, default=None,
                   help="runs at once (default: all CPUs of the Ray instance; 0: one after "
                   "another in this process, without Ray)")
    p.add_argument("--address", default=None, help="join the Ray cluster at this address")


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


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="conro-mj",
        description="Conro modular robots in MuJoCo: assemble a robot, let it discover its "
        "configuration over infrared links, identify it against the catalog, and walk it.",
        epilog="Exit codes: 0 ok, 1 a bug (with its traceback), 2 bad input (one line: "
        "error: ...), 3 unknown configuration, 4 physics diverged, 130 interrupted (Ctrl-C).",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    a = sub.add_parser("assemble", help="write the MJCF model of an assembly",
                       description="Validate an assembly and write its MJCF XML (and meshes).")
    _robot_arg(a)
    a.add_argument("--out", default="robot.xml", help="output XML path (default robot.xml)")
    a.add_argument("--json", action="store_true", help="print a JSON summary")
    a.set_defaults(func=cmd_assemble)

    d = sub.add_parser("discover", help="discover the configuration over IR links",
                       description="Build and settle the robot, derive IR links from the "
                       "geometry, run GETID/GETADJLIST discovery from the host (ID 0). Prints "
                       "retries after lost frames apart from probes of free ports, whether "
                       "every powered module was reached (complete), the modules not reached, "
                       "and each difference from the plan with its cause.")
    _robot_arg(d)
    d.add_argument("--loss", type=float, default=0.0, help="message loss rate in [0, 1)")
    d.add_argument("--seed", type=_count, default=0, help="seed of the loss draws")
    _friction_arg(d)
    d.add_argument("--json", action="store_true", help="print one JSON object")
    d.set_defaults(func=cmd_discover)

    i = sub.add_parser("identify", help="identify assembly files against the catalog",
                       description="For each file: IR layer, discovery, canonical key, lookup. "
                       "Every file is reported; a bad one (or one without a host cable) as an "
                       "error line (with --json an object with 'error'), and the exit code is "
                       "2 at the end if any failed.")
    i.add_argument("files", nargs="+", metavar="FILE.json",
                   help="assembly files (or robot names)")
    i.add_argument("--catalog", default=None, help=CATALOG_HELP)
    i.add_argument("--json", action="store_true", help="one JSON object per line per file")
    i.set_defaults(func=cmd_identify)

    w = sub.add_parser("walk", help="discover, identify and run the catalog gait",
                       description="The whole pipeline: build, settle, IR links, discovery, "
                       "identification, then the identified entry's gait through the mapping. "
                       "Output paths are checked before anything runs; progress bars appear "
                       "only when stderr is a terminal; Ctrl-C stops the run, closes the "
                       "recording and exits 130.")
    w.add_argument("robot", nargs="?", help="robot name "
                   f"({', '.join(shapes.BUILDERS)}) or assembly JSON file")
    w.add_argument("--assembly", metavar="FILE.json", help="assembly file to walk")
    w.add_argument("--seconds", type=_seconds, default=20.0, help="gait duration (default 20)")
    _friction_arg(w)
    w.add_argument("--catalog", default=None, help=CATALOG_HELP)
    w.add_argument("--json", action="store_true", help="print one JSON object")
    w.add_argument("--record", metavar="PATH", help="rerun recording path "
                   "(default runs/<time>_<robot>.rrd)")
    w.add_argument("--no-record", action="store_true", help="do not write a recording")
    w.add_argument("--viewer", action="store_true",
                   help="also open the rerun viewer (where a display exists)")
    w.add_argument("--plot", metavar="PATH.png",
                   help="draw the top view of the walk's path (.png, .svg or .pdf)")
    w.add_argument("--video", metavar="OUT.mp4",
                   help="render a tracking-camera clip with MuJoCo's renderer (.mp4, .mkv, "
                   ".mov or .avi)")
    w.add_argument("--to", nargs=2, type=_finite, metavar=("X", "Y"), default=None,
                   help="closed loop: walk to the point X m ahead (along the gait's heading) "
                   "and Y m to the left of the start, by the modules' inertial sensors, and "
                   "stop there (docs/steering.md)")
    w.add_argument("--heading", type=_finite, metavar="DEG", default=None,
                   help="closed loop: hold this heading (deg counter-clockwise from the "
                   "gait's heading at the start)")
    w.add_argument("--seed", type=_count, default=None,
                   help="perturb the start pose (each joint up to 0.5 deg) with this seed")
    w.add_argument("--catalog-only", action="store_true",
                   help="walk only catalog shapes: an unknown one exits 3 instead of walking "
                   "a gait synthesized from its structure")
    w.set_defaults(func=cmd_walk)

    t = sub.add_parser("tune", help="tune a gait with CMA-ES over perturbed starts",
                       description="CMA-ES over a catalog gait's waves (or, for a shape the "
                       "catalog does not know, the synthesis parameters), each candidate "
                       "scored over K seeded perturbed starts; runs on Ray.")
    t.add_argument("robot", help="catalog entry, robot name or assembly file")
    _batch_args(t, evals=100, seconds=10.0, seeds=3)
    t.add_argument("--write", action="store_true",
                   help="store the best gait in the catalog entry's file")
    t.add_argument("--start", choices=["catalog", "synthesized"], default="catalog",
                   help="a catalog entry's search starts from its gait (default) or from the "
                   "gait synthesized from its structure")
    t.set_defaults(func=cmd_tune)

    le = sub.add_parser("learn", help="tune a synthesized gait and add the shape to the "
                        "catalog", description="Synthesize a gait from the discovered "
                        "structure of a shape the catalog does not know, tune it with CMA-ES, "
                        "and write catalog/NAME.json with structural role names.")
    le.add_argument("robot", metavar="FILE.json", help="assembly file (or robot name)")
    le.add_argument("--name", required=True, help="the new entry's name (file NAME.json)")
    _batch_args(le, evals=100, seconds=10.0, seeds=3)
    le.set_defaults(func=cmd_learn)

    at = sub.add_parser("atlas", help="the synthesized gait on every tree of N modules",
                        description="Run the gait synthesized from structure on every "
                        "straight-buildable tree of N modules, on Ray; count the shapes that "
                        "move their own length without tipping.")
    at.add_argument("--modules", type=int, required=True, metavar="N",
                    help="modules per tree: every straight-buildable tree of N modules")
    at.add_argument("--seconds", type=_seconds, default=20.0, help="gait seconds (default 20)")
    at.add_argument("--tune", type=int, default=0, metavar="EVALS",
                    help="tune each shape first with this many CMA-ES candidates of 10 s, "
                    "scored by displacement")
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

    e = sub.add_parser("enumerate", help="count non-isomorphic Conro trees",
                       description="Every non-isomorphic tree of 1..N modules, by docking and "
                       "canonical keys; also how many build with straight joints.")
    e.add_argument("--max-modules", type=int, required=True, metavar="N",
                   help="list the configurations of 1 to N modules")
    e.add_argument("--orientations", action="store_true",
                   help="count belly-up and belly-down docks as different")
    e.add_argument("--no-buildable", action="store_true", help="skip the geometry check")
    _force_arg(e)
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.set_defaults(func=cmd_enumerate)

    c = sub.add_parser("catalog", help="list or show catalog entries",
                       description="The known configurations in catalog/ and their gaits.")
    c.add_argument("action", choices=["list", "show"])
    c.add_argument("name", nargs="?", help="entry to show")
    c.add_argument("--catalog", default=None, help=CATALOG_HELP)
    c.add_argument("--json", action="store_true", help="print JSON")
    c.set_defaults(func=cmd_catalog)

    rc = sub.add_parser("reconfigure", help="run a scenario in which the robot changes shape",
                        description="A scenario (file or shipped name: "
                        "catalog/scenarios) drives a run: latches open and close, modules lose "
                        "power; the firmware's topology watch notices, the host re-discovers, "
                        "re-identifies and switches gaits, all on the physics clock.")
    from conro_mj.runs.scenario import named

    rc.add_argument("scenario", help="SCENARIO.json or a shipped scenario's name ("
                    + ", ".join(named()) + ")")
    rc.add_argument("--seconds", type=_seconds, default=None,
                    help="run this long instead of the scenario's seconds")
    rc.add_argument("--seed", type=_count, default=None, help="instead of the scenario's seed")
    rc.add_argument("--catalog", default=None, help=CATALOG_HELP)
    rc.add_argument("--json", action="store_true", help="print one JSON object")
    rc.add_argument("--record", metavar="PATH", help="rerun recording path "
                    "(default runs/<time>_<scenario>.rrd)")
    rc.add_argument("--no-record", action="store_true", help="do not write a recording")
    rc.set_defaults(func=cmd_reconfigure)

    sw = sub.add_parser("sweep", help="evaluate robots x scaled gaits in parallel -> CSV",
                        description="Run robots through the whole pipeline with their gaits' "
                        "period and amplitude scaled over a grid (and the floor friction over a "
                        "list), on Ray (all local cores, or a cluster); spec keys robots, "
                        "seconds, settle_s, seed, friction, grid: see conro_mj/runs/sweep.py and "
                        "docs/commands.md.")
    sw.add_argument("spec", help="sweep spec JSON")
    sw.add_argument("--out", required=True, help="results CSV path")
    _engine_args(sw)
    sw.add_argument("--seed", type=_count, default=None, help="overrides the spec's seed")
    sw.add_argument("--json", action="store_true", help="also print the rows as JSON")
    sw.set_defaults(func=cmd_sweep)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run one command (argv: the words after `conro-mj`, default sys.argv's) and return
    its exit code. A Ctrl-C once the result is printed is ignored until main returns (the
    run finished: exit 0); then the caller's SIGINT handler is back."""
    previous = signal.getsignal(signal.SIGINT)
    try:
        return _run(argv)
    finally:
        if _in_main_thread() and previous is not None:
            signal.signal(signal.SIGINT, previous)


def console() -> None:
    """The `conro-mj` console script: main, and the process ends with SIGINT still ignored
    after the result, so a Ctrl-C while it exits cannot turn a finished run into 130. After
    a recording failed to write and rerun's writer is stuck, it ends without exit handlers
    (they would wait for that writer)."""
    code = _run(None)
    record = sys.modules.get("conro_mj.runs.record")
    if record is not None and record.writer_stuck():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


def _in_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _run(argv: list[str] | None) -> int:
    """The command's exit code; Ray (if a command started it) stopped before returning, so
    no Ray process outlives the command, interrupted or not."""
    import mujoco

    # MuJoCo's own warning line would come before ours: a divergence is reported once, by
    # Sim.check, from the warning counters MuJoCo keeps whatever prints them
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: None)
    try:
        return _main(argv)
    finally:
        mujoco.set_mju_user_warning(previous)
        if "ray" in sys.modules:
            from conro_mj.runs import engine

            if engine.started():
                engine.stop()


def _decided() -> None:
    """No more KeyboardInterrupts in this command: the outcome is decided (the result about
    to be printed, or the interruption itself reported); only the clean-up is left. Called
    before the result's first line, so a Ctrl-C that follows a line the user has seen cannot
    report the finished run as interrupted (stdout may be unbuffered)."""
    if _in_main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _main(argv: list[str] | None) -> int:
    try:
        args = build_parser().parse_args(argv)
        if getattr(args, "catalog", None) is None and hasattr(args, "catalog"):
            from conro_mj.control.catalog import CATALOG_DIR

            args.catalog = CATALOG_DIR
        code = args.func(args)
        _decided()  # (again, for commands that print as they go)
        sys.stdout.flush()
        return code
    except InputError as e:  # only input errors; anything else is a bug and shows itself
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except PhysicsDiverged as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_DIVERGED
    except KeyboardInterrupt:  # recordings and videos are closed by their `finally`s
        _decided()
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    console()
