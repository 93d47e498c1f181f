"""sweep: robots x scaled gaits (x floor frictions) from a spec, on Ray, to a CSV."""

from __future__ import annotations

import json
from pathlib import Path

from conro_mj.cli import UsageError, _decided
from conro_mj.cli.arguments import _count, _engine_args, _probe_address
from conro_mj.paths import check_output


def register(subparsers) -> None:
    sw = subparsers.add_parser(
        "sweep", help="evaluate robots x scaled gaits in parallel -> CSV",
        description="Run robots through the whole pipeline with their gaits' period and "
        "amplitude scaled over a grid (and the floor friction over a list), on Ray (all local "
        "cores, or a cluster); spec keys robots, seconds, settle_s, seed, friction, grid: see "
        "docs/commands.md, \"Sweep specs\".")
    sw.add_argument("spec", help="sweep spec JSON")
    sw.add_argument("--out", required=True, help="results CSV path")
    _engine_args(sw)
    sw.add_argument("--seed", type=_count, default=None, help="overrides the spec's seed")
    sw.add_argument("--plot", metavar="PATH.png", help="draw distance against the period "
                    "scale per robot, a line per amplitude scale and friction (.png, .svg or "
                    ".pdf)")
    sw.add_argument("--json", action="store_true", help="also print the rows as JSON")
    sw.set_defaults(func=cmd_sweep)


def cmd_sweep(args) -> int:
    from conro_mj.runs import sweep

    check_output(args.out, "--out")
    if args.plot:
        from conro_mj.runs.plots import FORMATS

        check_output(args.plot, "--plot", FORMATS)
        if Path(args.plot).resolve() == Path(args.out).resolve():
            raise UsageError(f"--out and --plot are the same file ({args.out})")
    _probe_address(args)
    rows = sweep.run_spec(args.spec, seed=args.seed, workers=args.workers,
                          address=args.address)
    sweep.write_csv(rows, args.out)
    if args.plot:
        from conro_mj.runs.plots import sweep_figure

        sweep_figure(rows, args.plot)
    _decided()
    if args.json:
        print(json.dumps(rows))
    else:
        print(f"{len(rows)} runs -> {args.out}")
        if args.plot:
            print(f"plot: {args.plot}")
    return 0
