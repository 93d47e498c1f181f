"""The cost of a latch event: the scene rebuilt (compose + compile) and the state carried over.

For snakes of 6, 30 and 100 modules: opening the middle module's latch and closing it again
(a weld), in wall-clock milliseconds (median of REPEATS), beside one control period of plain
physics of the straight snake (10 steps at 2 ms, 4 at 5 ms) for scale, and the largest
position and relative velocity change of any segment at the event (as the tests assert).

    python scripts/bench_events.py
"""

import statistics
import time

import numpy as np

from conro_mj.physics import latches
from conro_mj.physics.sim import Sim
from conro_mj.robot import shapes
from conro_mj.robot.model import build_model

REPEATS = 3


def _state(sim) -> dict:
    return sim.segment_states()


def _jump(a, b):
    dpos = max(np.linalg.norm(b[k][0] - a[k][0]) for k in a)
    dvel = max(np.linalg.norm(b[k][1] - a[k][1]) / max(np.linalg.norm(a[k][1]), 1e-6)
               for k in a)
    return dpos, dvel


def main() -> None:
    print("| modules | open latch (ms) | close latch (ms) | one control period (ms) | "
          "max position jump (m) | max velocity change |")
    print("|---|---|---|---|---|---|")
    for n in (6, 30, 100):
        opens, closes, jumps = [], [], []
        for _ in range(REPEATS):
            sim = Sim(build_model(shapes.snake(n)))
            mid = n // 2
            sim.set_targets({m: {"yaw": 0.2} for m in range(1, n + 1)})
            sim.run(0.2)
            before = _state(sim)
            t = time.perf_counter()
            latches.open_latch(sim, mid)
            opens.append(time.perf_counter() - t)
            after = _state(sim)
            t = time.perf_counter()
            latches.close_latch(sim, mid, mid + 1, 3)
            closes.append(time.perf_counter() - t)
            jumps.append(max(_jump(before, after), _jump(after, _state(sim))))
        sim = Sim(build_model(shapes.snake(n)))  # plain physics of the same snake, for scale
        steps = sim.control_steps
        t = time.perf_counter()
        for _ in range(50):
            sim.step(steps)
        control = (time.perf_counter() - t) / 50
        dpos, dvel = max(jumps)
        print(f"| {n} | {1000 * statistics.median(opens):.0f} | "
              f"{1000 * statistics.median(closes):.0f} | {1000 * control:.2f} | {dpos:.1e} | "
              f"{dvel:.1e} |")


if __name__ == "__main__":
    main()
