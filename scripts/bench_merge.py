"""Two robots merge: an 8-snake finds a free module it is not told of and docks onto it.

Each placement is one scenario run (runs/reconfigure.py, a `merge` event at 1 s): the
snake lies straight along +x, its head (module 8) at the +x end; a free module (ID 9) lies
at `--near`..`--far` m from the head's face, at a bearing within +-`--cone` degrees of the
head's axis, turned any way (seeded). The host hears only IR, the joints and its modules'
sensors (runs/merge.py). Prints one row per placement (where it lay, how the merge ended,
the simulated seconds from the request to the latch, what the host then identified and how
far it walked with it) and the count merged.

    python scripts/bench_merge.py [--trials 10] [--seed 0] [--near 0.2] [--far 0.5]
                                  [--cone 30] [--seconds 200]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from conro_mj.robot import geometry, shapes  # noqa: E402
from conro_mj.robot import module as mod  # noqa: E402
from conro_mj.runs import reconfigure, scenario  # noqa: E402

HEAD = 8
SPARE = 9
AT_S = 1.0


def placement_scenario(distance: float, bearing_deg: float, turn_deg: float, seconds: float,
                       seed: int) -> scenario.Scenario:
    """The scene: the snake as built (head face at +x), the free module's centre
    `distance` m from the head's face at `bearing_deg`, turned `turn_deg`."""
    robot = shapes.snake(HEAD).to_json() | {"host": {"module": 1, "port": 4}}
    head_x = (HEAD - 1) / 2 * mod.LENGTH + geometry.face_pose(mod.ACTIVE_PORT)[0, 3]
    b = math.radians(bearing_deg)
    robot["spare"] = [{"id": SPARE, "position": [head_x + distance * math.cos(b),
                                                  distance * math.sin(b), 0.02],
                       "euler_deg": [0.0, 0.0, turn_deg]}]
    return scenario.from_dict({"robot": robot, "seconds": seconds, "seed": seed,
                               "events": [{"at": AT_S, "merge": {"module": HEAD}}]},
                              "merge-bench")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--near", type=float, default=0.2)
    p.add_argument("--far", type=float, default=0.5)
    p.add_argument("--cone", type=float, default=30.0)
    p.add_argument("--seconds", type=float, default=200.0)
    args = p.parse_args(argv)
    if args.trials < 1 or args.seed < 0:
        p.error("--trials must be at least 1 and --seed at least 0")
    if not 0.1 <= args.near <= args.far:
        p.error("--near must be at least 0.1 and at most --far")
    if not 0.0 <= args.cone <= 180.0:
        p.error("--cone must be within 0-180 degrees")
    if not AT_S < args.seconds <= scenario.MAX_SECONDS:
        p.error(f"--seconds must be above {AT_S:g} and at most {scenario.MAX_SECONDS:g}")
    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    print(f"{'dist m':>6} {'bearing':>7} {'turn':>6} {'merged':>6} {'s to latch':>10} "
          f"{'then':>20} {'walked m':>8}  end")
    merged = 0
    for k in range(args.trials):
        d, b, turn = (rng.uniform(args.near, args.far), rng.uniform(-args.cone, args.cone),
                      rng.uniform(-180, 180))
        out = reconfigure.run_scenario(placement_scenario(d, b, turn, args.seconds,
                                                          args.seed * 1000 + k))
        e = out.events[0]
        took = f"{e.done_s - e.at:.1f}" if e.ok else "-"
        after = [s for s in out.segments if e.done_s is not None and s.from_s >= e.done_s]
        then = (after[-1].identified or "unknown shape") if after else "-"
        walked = f"{after[-1].displacement_m:.2f}" if after else "-"
        merged += e.ok
        how = e.reason or ("merged" if e.ok else "")
        if not out.validity.physical:
            how += " [not physical]"
        print(f"{d:>6.2f} {b:>7.1f} {turn:>6.0f} {e.ok!s:>6} {took:>10} {then:>20} "
              f"{walked:>8}  {how}", flush=True)
    print(f"merged {merged} of {args.trials} ({time.perf_counter() - t0:.0f} s wall)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
