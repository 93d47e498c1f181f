"""The Gymnasium environment's speed against bare MuJoCo, side by side in one run.

Per robot: simulated seconds per wall second of `WalkEnv.step` driven by a fixed seeded
action sequence, and of bare `mujoco.mj_step` on the same compiled model from the same start
state, replaying the servo controls the env sent once per 20 ms period (the least Python a
controller can do); the ratio is the median over rounds of neighbouring passes (bare, env),
since the machine's speed drifts.

    python scripts/bench_env.py [--robots quadruped snake8] [--seconds 3] [--rounds 7]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import gymnasium
import mujoco
import numpy as np

import conro_mj.envs  # noqa: F401


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", nargs="*", default=["snake6", "quadruped", "hexapod"])
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--rounds", type=int, default=7)
    args = p.parse_args(argv)
    print(f"{'robot':>10} {'env RTF':>9} {'bare RTF':>9} {'env/bare':>9}  (target >= 0.8)")
    for name in args.robots:
        env = gymnasium.make("conro_mj/Walk-v0", robot=name, seconds=args.seconds).unwrapped
        env.reset(seed=0)
        sim = env.sim
        m = sim.model
        state = np.empty(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS))
        mujoco.mj_getState(m, sim.data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        n = int(round(args.seconds / 0.02))
        actions = np.random.default_rng(0).uniform(env.action_space.low / 2,
                                                   env.action_space.high / 2, (n, len(env._acts)))
        controls = []
        for a in actions:  # the controls the env sends (its servo slews), to replay bare
            env.step(a)
            controls.append(sim.data.ctrl.copy())
        bare_d = mujoco.MjData(m)
        ratios, env_rtf, bare_rtf = [], [], []
        for _ in range(args.rounds):
            mujoco.mj_setState(m, bare_d, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
            t = time.perf_counter()
            for c in controls:
                bare_d.ctrl[:] = c
                mujoco.mj_step(m, bare_d, env._steps)
            bare = args.seconds / (time.perf_counter() - t)
            env.reset(seed=0)
            t = time.perf_counter()
            for a in actions:
                env.step(a)
            got = args.seconds / (time.perf_counter() - t)
            ratios.append(got / bare)
            env_rtf.append(got)
            bare_rtf.append(bare)
        print(f"{name:>10} {statistics.median(env_rtf):>9.1f} {statistics.median(bare_rtf):>9.1f} "
              f"{statistics.median(ratios):>9.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
