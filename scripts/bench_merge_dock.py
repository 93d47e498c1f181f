"""The last step of a merge: a snake docks its head onto a module it has no chain to.

Two robots cannot merge yet (docs/known-limits.md): this bench measures the step the merge
would end with, `control/merge_dock.py`. An 8-snake lies straight and draws its head's face
back (`draw_back`); a free module is then put 1.5-3.5 cm ahead of that face, up to 1.5 cm
sideways and turned up to 20 degrees (seeded), its port 3 (`--port`) towards the head.
The controller hears only the head's port-1 receiver (the sum of every emitter it reads), the tail's
attitude sensor and the joints' angles; the latch closes when the faces are within its
tolerance and their IR pair links (latches.latch_tolerance, the latch's mechanics).

    python scripts/bench_merge_dock.py [--trials 10] [--seed 0] [--port 3]

Prints one row per placement (the located face's error against the module's real face
after the first scan, simulated seconds, how it ended, and the validity report where the
run was not physical) and the count latched and physical.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from conro_mj.control import locate, merge_dock  # noqa: E402
from conro_mj.physics import latches  # noqa: E402
from conro_mj.robot import geometry, shapes  # noqa: E402
from conro_mj.robot import module as mod  # noqa: E402
from conro_mj.robot.assembly import Spare  # noqa: E402
from conro_mj.runs import pipeline  # noqa: E402
from conro_mj.runs.world import World  # noqa: E402

N = 8  # the snake
TARGET = 20  # the free module's ID


def trial(gap: float, side: float, turn_deg: float, seed: int = 0, port: int = 3
          ) -> tuple[bool, float, str, str]:
    """One approach: (latched, simulated seconds, first fix's face error, how it ended, with
    the run's validity report where it was not physical)."""
    assembly = dataclasses.replace(shapes.snake(N), spare=(Spare(TARGET, (0.0, 0.5, 0.02)),))
    world = World(assembly, seed, None)
    sim = world.sim
    arm = merge_dock.arm_of(pipeline.discover(shapes.snake(N)).configuration(), N)
    body = world.merge_body(arm, seed)
    merge_dock.draw_back(arm, body)
    head = sim.module_pose(N) @ geometry.face_pose(mod.ACTIVE_PORT)
    face = head @ geometry.transform(geometry.rot_z(math.radians(turn_deg)), [gap, side, 0.0]) \
        @ geometry.transform(geometry.rot_z(math.pi))
    sim.place_free_module(TARGET, face @ np.linalg.inv(geometry.face_pose(port)))
    level_at_start = geometry.transform(body.attitude()) @ np.linalg.inv(
        sim.module_pose(arm.reference))
    result = merge_dock.merge_dock(arm, body)
    first = "-"
    if result.fixes:  # the first fix against the truth (the bench's eyes, not the robot's)
        true = level_at_start @ face
        got = locate.facing_face(result.fixes[0], true @ geometry.transform(
            geometry.rot_z(math.pi)))
        first = (f"{np.linalg.norm(got[:3, 3] - true[:3, 3]) * 1000:.1f} mm "
                 f"{math.degrees(math.acos(np.clip(got[:3, 0] @ true[:3, 0], -1, 1))):.1f} deg")
    how = result.reason
    v = sim.validity()
    if not v.physical:
        how += (f" [not physical: floor {v.max_floor_penetration_mm:.2f} mm, modules "
                f"{v.max_module_penetration_mm:.2f} mm, joints {v.max_joint_overshoot_deg:.2f} "
                "deg]")
    if not result.latched:
        centre, angle, _ = latches.face_error(sim, N, TARGET, port)
        how += f" ({centre * 1000:.1f} mm, {angle:.1f} deg off port {port})"
    return result.latched, result.seconds, first, how


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--port", type=int, choices=mod.PASSIVE_PORTS, default=3,
                   help="the free module's face put towards the head")
    args = p.parse_args(argv)
    if args.trials < 1 or args.seed < 0:
        p.error("--trials must be at least 1 and --seed at least 0")
    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    print(f"{'gap mm':>6} {'side mm':>7} {'turn deg':>8} {'first fix':>16} {'latched':>7} "
          f"{'sim s':>6}  end")
    ok = physical = 0
    for _ in range(args.trials):
        gap, side, turn = (rng.uniform(0.015, 0.035), rng.uniform(-0.015, 0.015),
                           rng.uniform(-20, 20))
        done, seconds, first, how = trial(gap, side, turn, args.seed, args.port)
        ok += done
        physical += "not physical" not in how
        print(f"{gap * 1000:>6.1f} {side * 1000:>7.1f} {turn:>8.1f} {first:>16} {done!s:>7} "
              f"{seconds:>6.2f}  {how}", flush=True)
    print(f"latched {ok} of {args.trials}, physical {physical} of {args.trials} "
          f"({time.perf_counter() - t0:.0f} s wall)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
