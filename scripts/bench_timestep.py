"""Catalog gaits at the 2 ms step and at the 5 ms step of large robots: how far each goes.

Why: robots of LARGE_ROBOT_MODULES or more (loop-free) step at module.LARGE_TIMESTEP; this
measures what the coarser step does to the catalog gaits (all smaller, so all at 2 ms in
use). Each robot is the catalog's reference assembly, driven through its catalog roles
after the pipeline's settling, over 20 s, at the default floor friction.

    python scripts/bench_timestep.py [--seconds 20] [--friction F] [names...]
"""

from __future__ import annotations

import argparse
import sys

from conro_mj.control import catalog as cat
from conro_mj.control.gait import run_gait
from conro_mj.physics.sim import PhysicsDiverged, Sim
from conro_mj.robot import module as mod
from conro_mj.robot.model import build_model
from conro_mj.runs.pipeline import SETTLE_S


def distance(spec, timestep: float, seconds: float, friction: float | None):
    """(distance m, tipped) of one run, or (None, reason) if the physics diverged."""
    sim = Sim(build_model(spec.assembly, timestep=timestep, friction=friction))
    try:
        sim.settle(SETTLE_S)
        w = run_gait(sim, spec.gait, spec.roles, seconds)
    except PhysicsDiverged as e:
        return None, str(e).splitlines()[0]
    return w.distance_m, w.tipped


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=20.0)
    p.add_argument("--friction", type=float, default=None)
    p.add_argument("names", nargs="*")
    args = p.parse_args(argv)
    catalog = cat.load_catalog()
    names = args.names or sorted(e.name for e in catalog)
    friction = mod.FLOOR_FRICTION if args.friction is None else args.friction
    print(f"floor friction {friction}, {args.seconds:g} s of gait")
    print(f"{'robot':>10} {'2 ms m':>8} {'tipped':>7} {'5 ms m':>8} {'tipped':>7} {'change':>8}")
    for name in names:
        spec = cat.find(catalog, name)
        a, ta = distance(spec, mod.TIMESTEP, args.seconds, friction)
        b, tb = distance(spec, mod.LARGE_TIMESTEP, args.seconds, friction)
        change = f"{100 * (b - a) / a:+.1f}%" if a and b is not None else "-"
        print(f"{name:>10} {a if a is None else round(a, 3)!s:>8} {ta!s:>7} "
              f"{b if b is None else round(b, 3)!s:>8} {tb!s:>7} {change:>8}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
