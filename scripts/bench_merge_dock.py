"""The last step of a merge, probed: can a snake dock its head onto a module it has no chain to?

Not a product feature (two robots cannot merge yet, docs/known-limits.md): a bench of the
step the merge would end with. An 8-snake lies straight; its head's three yaws are bent
RETRACT_M short (a straight chain cannot push its face forwards); a free module is put
0.5-2 cm ahead of the head's face (up to +-1.5 cm sideways, turned up to +-20 deg; seeded).
The controller hears only the head's port-1 receiver (the sum of every emitter it reads)
and moves the face by the chain's kinematics (face poses solved into the three yaws from
the reported angles): at each standoff a 3 x 3 grid of sideways offsets x turns, a
quadratic fitted to the log strengths, the face moved to its peak, then half the distance
the strength gives (aligned) closer; near contact a slow press and a step back. The latch
is watched all along (the faces within its tolerance and the IR pair linked).

    python scripts/bench_merge_dock.py [--trials 10] [--seed 0]

Measured 2026-12-24 (mujoco 4.2.0): 3 of 10, 93 s wall (a scratch version of it, 4 of
10). The misses: faces arriving 10-40 deg turned (cos^k barely tells a few degrees), the
light module pushed or turned by a corner at the first touch, targets near the arm's reach
(the solve trades angle for position).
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
from scipy.optimize import least_squares  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from conro_mj.control import docking  # noqa: E402
from conro_mj.control.aim import ANGLE_WEIGHT_M, STAY_WEIGHT_M  # noqa: E402
from conro_mj.physics import latches  # noqa: E402
from conro_mj.robot import geometry, shapes  # noqa: E402
from conro_mj.robot import module as mod  # noqa: E402
from conro_mj.robot.assembly import Spare  # noqa: E402
from conro_mj.runs import pipeline  # noqa: E402
from conro_mj.runs.world import World  # noqa: E402

N = 8  # the snake
TARGET = 20  # the free module's ID
RETRACT_M = 0.05  # how far the head's face is drawn back first
TIMEOUT_S = 30.0


class Head:
    """The head's face moved by the kinematics of the snake's discovered configuration:
    face poses in the frame of module N - 3, solved into the three yaws nearest the
    head from the angles the modules report."""

    def __init__(self, sim):
        self.config = pipeline.discover(shapes.snake(N)).configuration()
        self.base = N - 3
        self.arm = [(m, "yaw") for m in (N - 2, N - 1, N)]
        self.angles = docking.angle_reader(sim, list(self.config.modules))

    def face(self, angles=None) -> np.ndarray:
        angles = self.angles() if angles is None else angles
        poses, _ = geometry.module_poses(self.config, angles, root=self.base)
        return geometry.port_face_pose(poses[N], mod.ACTIVE_PORT, *angles[N])

    def solve(self, want: np.ndarray) -> dict:
        """Yaw targets that bring the face to `want` (or as near as the joints reach)."""
        now = self.angles()
        x0 = np.array([now[m][0] for m, _ in self.arm])

        def residual(x):
            a = dict(now)
            for (m, _), v in zip(self.arm, x, strict=True):
                a[m] = (float(v), a[m][1])
            rel = np.linalg.inv(want) @ self.face(a)
            turn = Rotation.from_matrix(rel[:3, :3]).as_rotvec()
            return np.concatenate([rel[:3, 3], ANGLE_WEIGHT_M * turn, STAY_WEIGHT_M * (x - x0)])

        lo, hi = np.radians(mod.YAW_RANGE_DEG)
        fit = least_squares(residual, np.clip(x0, lo, hi), bounds=(lo, hi), x_scale=0.1)
        return {j: float(v) for j, v in zip(self.arm, fit.x, strict=True)}


class Latched(Exception):
    """The latch can close."""


def trial(gap: float, side: float, turn_deg: float, seed: int = 0) -> tuple[bool, float, str]:
    """One approach: (latched, simulated seconds, how it ended)."""
    assembly = dataclasses.replace(shapes.snake(N), spare=(Spare(TARGET, (0.0, 0.5, 0.02)),))
    world = World(assembly, seed, None)
    sim, ir = world.sim, world.ir
    head = Head(sim)

    def heard() -> float:
        return sum(ir.strengths(sim.data).get((N, mod.ACTIVE_PORT), {}).values())

    def latch_ok() -> bool:
        far = ir.links(sim.data).across(N, mod.ACTIVE_PORT)
        return (far is not None and far[1] in mod.PASSIVE_PORTS
                and latches.latch_tolerance(sim, N, *far, ir)[0])

    def go(want: np.ndarray, seconds: float = 0.12) -> float:
        sim.set_targets({m: {j: v} for (m, j), v in head.solve(want).items()})
        for _ in range(max(1, round(seconds / mod.SERVO_COMMAND_PERIOD))):
            sim.step(sim.control_steps)
            if latch_ok():
                raise Latched
        return heard()

    cmd = head.face() @ geometry.transform(None, [-RETRACT_M, 0, 0])
    go(cmd, 1.0)
    place = sim.module_pose(N) @ geometry.dock_pose(mod.ACTIVE_PORT, "belly-down", 3)
    face = geometry.face_pose(3)
    turn = face @ geometry.transform(geometry.rot_z(math.radians(turn_deg))) @ \
        np.linalg.inv(face)
    sim.place_free_module(TARGET, place @ geometry.transform(None, [gap, side, 0]) @ turn)
    t0 = sim.time

    def distance(s: float) -> float:  # the strength model read backwards, faces aligned
        return mod.IR_STRENGTH_NEAR * math.sqrt(max(1.0 / max(s, 1e-6) - 1.0, 0.0))

    def at(c, y, a):
        return c @ geometry.transform(geometry.rot_z(a), [0, y, 0])

    def peak(c, span_y, span_a):
        grid = [(y, a) for y in (-span_y, 0.0, span_y) for a in (-span_a, 0.0, span_a)]
        s = np.array([go(at(c, y, a)) for y, a in grid])
        xy = np.array(grid) / [span_y, span_a]
        ok = s > 0
        if ok.sum() < 6:
            if not ok.any():
                return c, 0.0
            y, a = np.array(grid)[ok][np.argmax(s[ok])]
        else:
            u, v = xy[ok].T
            basis = np.column_stack([np.ones_like(u), u, v, u * u, v * v, u * v])
            k = np.linalg.lstsq(basis, np.log(s[ok]), rcond=None)[0]
            hess = np.array([[2 * k[3], k[5]], [k[5], 2 * k[4]]])
            best = (np.linalg.solve(hess, -k[1:3]) if np.all(np.linalg.eigvalsh(hess) < 0)
                    else xy[ok][np.argmax(s[ok])])
            y, a = np.clip(best, -1.5, 1.5) * [span_y, span_a]
        c = at(c, y, a)
        return c, go(c, 0.25)

    try:
        s = heard()
        while sim.time - t0 < TIMEOUT_S:
            d = distance(s) if s > 0 else 0.06
            cmd, s = peak(cmd, float(np.clip(0.4 * d, 0.002, 0.012)),
                          math.radians(float(np.clip(400 * d, 5, 20))))
            if s == 0:  # lost: a wide look round
                cmd, s = peak(cmd, 0.015, math.radians(30))
                continue
            d = distance(s)
            if d > 0.006:
                cmd = cmd @ geometry.transform(None, [0.5 * d, 0, 0])
                s = go(cmd, 0.3)
            else:  # onto it, slowly, a little past contact, then a step back
                for k in range(1, 11):
                    go(cmd @ geometry.transform(None, [(d + 0.004) * k / 10, 0, 0]), 0.05)
                go(cmd @ geometry.transform(None, [d + 0.004, 0, 0]), 0.4)
                cmd = cmd @ geometry.transform(None, [-0.004, 0, 0])
                s = go(cmd, 0.3)
    except Latched:
        return True, sim.time - t0, "latched"
    centre, angle, _ = latches.face_error(sim, N, TARGET, 3)
    return False, sim.time - t0, f"{centre * 1000:.1f} mm, {angle:.1f} deg off port 3"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    print(f"{'gap mm':>6} {'side mm':>7} {'turn deg':>8} {'latched':>7} {'sim s':>6}  end")
    ok = 0
    for _ in range(args.trials):
        gap, side, turn = (rng.uniform(0.005, 0.02), rng.uniform(-0.015, 0.015),
                           rng.uniform(-20, 20))
        done, seconds, how = trial(gap, side, turn)
        ok += done
        print(f"{gap * 1000:>6.1f} {side * 1000:>7.1f} {turn:>8.1f} {done!s:>7} "
              f"{seconds:>6.2f}  {how}", flush=True)
    print(f"latched {ok} of {args.trials} ({time.perf_counter() - t0:.0f} s wall)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
