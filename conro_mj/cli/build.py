"""assemble, discover, identify: a robot's model, what its modules find out over the IR
links, and its name in the catalog."""

from __future__ import annotations

import json
import sys

from conro_mj.cli import EXIT_BAD_INPUT, EXIT_UNKNOWN, UsageError, _decided, robot_from_arg
from conro_mj.cli.arguments import CATALOG_HELP, _count, _friction, _friction_arg, _robot_arg
from conro_mj.errors import InputError
from conro_mj.paths import check_output


def register(subparsers) -> None:
    a = subparsers.add_parser(
        "assemble", help="write the MJCF model of an assembly",
        description="Validate an assembly and write its MJCF XML (and meshes).")
    _robot_arg(a)
    a.add_argument("--out", default="robot.xml", help="output XML path (default robot.xml)")
    a.add_argument("--json", action="store_true", help="print a JSON summary")
    a.set_defaults(func=cmd_assemble)

    d = subparsers.add_parser(
        "discover", help="discover the configuration over IR links",
        description="Build and settle the robot, derive IR links from the geometry, run "
        "GETID/GETADJLIST discovery from the host (ID 0). Prints retries after lost frames "
        "apart from probes of free ports, whether every powered module was reached "
        "(complete), the modules not reached, and each difference from the plan with its "
        "cause.")
    _robot_arg(d)
    d.add_argument("--loss", type=float, default=0.0, help="message loss rate in [0, 1)")
    d.add_argument("--seed", type=_count, default=0, help="seed of the loss draws")
    _friction_arg(d)
    d.add_argument("--json", action="store_true", help="print one JSON object")
    d.set_defaults(func=cmd_discover)

    i = subparsers.add_parser(
        "identify", help="identify assembly files against the catalog",
        description="For each file: IR layer, discovery, canonical key, lookup. Every file is "
        "reported; a bad one (or one without a host cable) as an error line (with --json an "
        "object with 'error'), and the exit code is 2 at the end if any failed.")
    i.add_argument("files", nargs="+", metavar="FILE.json",
                   help="assembly files (or robot names)")
    i.add_argument("--catalog", default=None, help=CATALOG_HELP)
    i.add_argument("--json", action="store_true", help="one JSON object per line per file")
    i.set_defaults(func=cmd_identify)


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
        where = "placed or beside it" if assembly.place else "beside it"
        extra = (f" (and {more} more robot{'s' if more > 1 else ''} of {_modules(others)} "
                 f"{where})" if more else "")
        print(f"wrote {out}: {_modules(info['modules'])}{extra}, {info['welds']} loop welds, "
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


def _modules(n: int) -> str:
    """'1 module', '3 modules'."""
    return f"{n} module{'s' * (n != 1)}"
