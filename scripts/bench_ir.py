"""The IR layer's cost per call beside one mj_step, for 6, 30 and 100 modules (one run).

Each robot is a snake lying on the floor; the IR layer recomputes all links from MjData.
Ratios are measured side by side in the same process, so they are comparable even on a
shared, noisy machine; absolute times are only indicative.

    python scripts/bench_ir.py [--json] [--repeat N]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import mujoco

from conro_mj.physics.ir import IRSensor
from conro_mj.physics.sim import Sim
from conro_mj.robot import shapes
from conro_mj.robot.model import build_model


def per_call(fn, repeat: int) -> float:
    """Best-of-5 mean seconds per call over `repeat` calls."""
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeat):
            fn()
        best = min(best, (time.perf_counter() - t0) / repeat)
    return best


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true")
    p.add_argument("--repeat", type=int, default=50)
    args = p.parse_args(argv)
    rows = []
    for n in (6, 30, 100):
        robot = build_model(shapes.snake(n))
        sim = Sim(robot)
        sim.settle(0.5)
        ir = IRSensor(robot)
        links = ir.links(sim.data)
        model, data = robot.model, sim.data
        step = per_call(lambda m=model, d=data: mujoco.mj_step(m, d), args.repeat)
        call = per_call(lambda s=ir, d=data: s.links(d), args.repeat)
        rows.append({"modules": n, "links": len(links.pairs()),
                     "mj_step_us": round(step * 1e6, 1), "ir_call_us": round(call * 1e6, 1),
                     "ir_over_step": round(call / step, 2),
                     "ir_us_per_module": round(call * 1e6 / n, 2)})
    if args.json:
        print(json.dumps(rows))
        return 0
    print(f"{'modules':>8} {'links':>6} {'mj_step us':>11} {'IR call us':>11} "
          f"{'IR/step':>8} {'IR us/module':>13}")
    for r in rows:
        print(f"{r['modules']:>8} {r['links']:>6} {r['mj_step_us']:>11} {r['ir_call_us']:>11} "
              f"{r['ir_over_step']:>8} {r['ir_us_per_module']:>13}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
