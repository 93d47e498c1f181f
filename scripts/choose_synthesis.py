"""Choose the synthesis defaults: each candidate setting run as the atlas runs it, on every
straight-buildable tree of one size (the choice set), on Ray; a table of how many moved.

    python scripts/choose_synthesis.py --modules 5 --try lift_deg=20,30 --try plant_deg=25
    python scripts/choose_synthesis.py --modules 5 --base plant_deg=25 --try period_s=0.5
    python scripts/choose_synthesis.py --modules 8 --sample 400 --sample-seed 100 \
        --try deep_step=0.25,0.75

`--sample K --sample-seed S` runs the atlas's seeded sample of K trees (the same trees as
`conro-mj atlas --sample K --sample-seed S`): the development sample of eight-module trees on
which the rules for larger robots were chosen.

Each `--try NAME=V1,V2` adds one setting per value, changing that one parameter from the base
(today's SynthParams with any `--base` overrides); the base itself is always row one. Moved
counts as in the atlas: displacement of at least the robot's own length, upright, physical.
Report the chosen setting on other sizes (held out) with `conro-mj atlas`, never on this set.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

from conro_mj.control.synthesis import SynthParams
from conro_mj.errors import InputError
from conro_mj.runs import atlas, engine
from conro_mj.topology.enumerate import from_configuration
from conro_mj.topology.identification import canonical_key


def _pairs(text: str) -> list[tuple[str, float]]:
    """'a=1' -> [('a', 1.0)]; names checked against SynthParams."""
    name, _, value = text.partition("=")
    if name not in SynthParams.names():
        raise SystemExit(f"error: {name!r} is not a synthesis parameter "
                         f"(one of {', '.join(SynthParams.names())})")
    return [(name, float(v)) for v in value.split(",")]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--modules", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--base", action="append", default=[], help="NAME=VALUE")
    ap.add_argument("--try", dest="tries", action="append", default=[], help="NAME=V1,V2,..")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--sample", type=int, default=None, metavar="K",
                    help="a seeded sample of K trees, as the atlas draws it")
    ap.add_argument("--sample-seed", type=int, default=0)
    args = ap.parse_args(argv)
    base = tuple(p for b in args.base for p in _pairs(b))
    settings = [base] + [tuple((dict(base) | {n: v}).items())
                         for t in args.tries for n, v in _pairs(t)]
    for s in settings:
        dataclasses.replace(SynthParams(), **dict(s))  # fails early on a bad value
    configs = atlas.shapes_of(args.modules)
    try:
        picked = atlas.pick(len(configs), args.modules, sample=args.sample,
                            sample_seed=args.sample_seed)
    except InputError as e:
        raise SystemExit(f"error: {e}") from None
    shapes = [(i, canonical_key(configs[i]), from_configuration(configs[i]).to_json())
              for i in picked]
    tasks = [atlas.ShapeTask(i, k, a, args.seconds, 1.0, params=s)
             for s in settings for i, k, a in shapes]
    t0 = time.perf_counter()
    rows = engine.map_tasks(atlas.run_shape, tasks, workers=args.workers, progress=True,
                            desc=f"{len(settings)} settings x {len(shapes)} shapes")
    wall = time.perf_counter() - t0
    print(f"\n{len(shapes)} trees of {args.modules} modules"
          + (f" (sample seed {args.sample_seed})" if args.sample is not None else "") + ","
          + f" {args.seconds:g} s of gait, "
          f"{wall:.0f} s wall; base {dict(base) or 'the defaults'}")
    print(f"{'setting':<34} {'moved':>6} {'fraction':>9} {'tipped':>7} {'unphysical':>11}")
    for k, s in enumerate(settings):
        part = [r for r in rows[k * len(shapes):(k + 1) * len(shapes)] if isinstance(r, dict)]
        label = ", ".join(f"{n}={v:g}" for n, v in s if (n, v) not in base) or "(base)"
        print(f"{label:<34} {sum(r['moved'] for r in part):>6} "
              f"{sum(r['moved'] for r in part) / len(shapes):>9.3f} "
              f"{sum(r['tipped'] for r in part):>7} "
              f"{sum(not r['physical'] for r in part):>11}"
              + (f"  ({len(shapes) - len(part)} failed)" if len(part) < len(shapes) else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
