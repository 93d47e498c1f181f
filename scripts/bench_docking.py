"""IR-guided docking of a snake's head into its own tail: docked fraction over seeds.

Each run: a belly-down snake of n modules (host cable on the tail's side port 4, so the
tail's end face is free), a seeded start (pipeline.perturb_start), 0.3 s settling, the
open-loop curl (docking.curl_targets: every yaw 360/n deg, the three nearest the head
CURL_STANDOFF_DEG short) for CURL_SECONDS, then docking.dock: aimed by the kinematics of the
structure discovery found on the IR links and the joints' reported angles (control/aim.py,
every yaw of the chain), then climbing the IR strengths with the yaws of the head and the
two modules behind it, until the latch tolerance holds or DOCK_TIMEOUT_S. "sloppy" adds a
seeded +-5 deg error to every curl target. `--no-aim` runs the IR search alone (as before
the aim); `--angle-bias-deg B` biases every potentiometer the aim reads by a seeded +-B deg
(a calibration error it cannot see). The defaults were chosen on seeds 0-9;
`--first-seed 10` reports held-out seeds.

    python scripts/bench_docking.py [--seeds 10] [--first-seed 0] [--sizes 6 8] [--no-aim]
                                    [--angle-bias-deg B] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import numpy as np

from conro_mj.control import docking
from conro_mj.control.aim import Aim
from conro_mj.physics import latches
from conro_mj.physics.ir import IRSensor
from conro_mj.physics.sim import Sim
from conro_mj.robot import module as mod
from conro_mj.robot import shapes
from conro_mj.robot.model import build_model
from conro_mj.runs.pipeline import perturb_start
from conro_mj.sense.discovery import run_discovery

SETTLE_S = 0.3
SLOPPY_DEG = 5.0


def curled_snake(n: int, seed: int, sloppy: bool = False, welded=None):
    """A settled, curled n-snake ready for the approach: (sim, sensor, chain tail->head).
    `welded(robot, active, passive, port)` may recompile the robot first (bench_standup's
    latch emulation)."""
    robot = build_model(shapes.snake(n, host=(1, 4)))
    if welded is not None:
        robot = welded(robot, n, 1, 3)
    sim = Sim(robot)
    perturb_start(sim, seed)
    sim.settle(SETTLE_S)
    chain = list(range(1, n + 1))
    rng = np.random.default_rng([seed, 1])
    error = {m: float(rng.uniform(-SLOPPY_DEG, SLOPPY_DEG)) for m in chain} if sloppy else None
    sim.set_targets(docking.curl_targets(chain, error_deg=error))
    sim.run(mod.CURL_SECONDS)
    return sim, IRSensor(robot), chain


def one_run(n: int, seed: int, sloppy: bool = False, aim: bool = True,
            bias_deg: float = 0.0) -> dict:
    sim, ir, chain = curled_snake(n, seed, sloppy)
    head, tail = chain[-1], chain[0]
    start = latches.latch_tolerance(sim, head, tail, 3, ir)
    aiming = None
    if aim:  # the host's view: the structure discovered on the links, the reported angles
        found = run_discovery(ir.links(sim.data), chain)
        read = docking.angle_reader(sim, chain)
        rng = np.random.default_rng([seed, 7])
        bias = {m: np.radians(rng.uniform(-bias_deg, bias_deg, 2)) for m in chain}
        aiming = Aim(found.configuration(), head, tail, 3, tuple((m, "yaw") for m in chain),
                     lambda: {m: (y + bias[m][0], p + bias[m][1])
                              for m, (y, p) in read().items()})
    result = docking.dock(sim, [(m, "yaw") for m in chain[::-1][:3]],
                          docking.ir_reader(ir, sim, head, tail, 3),
                          lambda: latches.latch_tolerance(sim, head, tail, 3, ir)[0],
                          aim=aiming)
    ok, centre, angle = latches.latch_tolerance(sim, head, tail, 3, ir)
    return {"n": n, "seed": seed, "sloppy": sloppy, "ok": result.ok, "time_s": result.time_s,
            "start_centre_mm": start[1], "start_angle_deg": start[2], "centre_mm": centre,
            "angle_deg": angle, "probes": result.probes, "reason": result.reason}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--sizes", type=int, nargs="+", default=[6, 8])
    p.add_argument("--no-aim", action="store_true")
    p.add_argument("--angle-bias-deg", type=float, default=0.0)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    if min(args.sizes) < 4 or args.seeds < 1 or args.first_seed < 0:
        p.error("--sizes must be 4 or more modules, --seeds at least 1, --first-seed >= 0")
    if not 0.0 <= args.angle_bias_deg <= 45.0:
        p.error(f"--angle-bias-deg must be in [0, 45], got {args.angle_bias_deg}")
    t0 = time.perf_counter()
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    runs = [one_run(n, s, sloppy, not args.no_aim, args.angle_bias_deg) for n in args.sizes
            for sloppy in (False, True) for s in seeds]
    if args.json:
        json.dump(runs, sys.stdout, indent=1)
        print()
        return 0
    print(f"{'n':>2} {'curl':<7} {'docked':>7} {'t med s':>8} {'t max s':>8} "
          f"{'start mm':>9} {'start deg':>9} {'centre mm':>10} {'angle deg':>10}")
    for n in args.sizes:
        for sloppy in (False, True):
            rs = [r for r in runs if r["n"] == n and r["sloppy"] == sloppy]
            ok = [r for r in rs if r["ok"]]
            t = [r["time_s"] for r in ok] or [float("nan")]
            print(f"{n:>2} {'sloppy' if sloppy else 'exact':<7} {len(ok):>3}/{len(rs):<3} "
                  f"{statistics.median(t):>8.2f} {max(t):>8.2f} "
                  f"{statistics.mean(r['start_centre_mm'] for r in rs):>9.1f} "
                  f"{statistics.mean(r['start_angle_deg'] for r in rs):>9.1f} "
                  f"{statistics.mean(r['centre_mm'] for r in ok or rs):>10.2f} "
                  f"{statistics.mean(r['angle_deg'] for r in ok or rs):>10.2f}")
            for r in rs:
                if not r["ok"]:
                    print(f"   seed {r['seed']}: {r['reason']}")
    print(f"({time.perf_counter() - t0:.0f} s wall; centre/angle: final errors of the docked "
          "runs, start: before the approach)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
