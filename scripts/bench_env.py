"""The Gymnasium environment's speed against bare MuJoCo, side by side in one run.

Per robot: simulated seconds per wall second of `WalkEnv.step` driven by a fixed seeded
action sequence, reset (untimed, as a training loop does) whenever an episode ends, and of
bare `mujoco.mj_step` on the same compiled model from the same states, replaying the servo
controls the env sent once per 20 ms period (the least Python a controller can do); only
the steps are timed. The ratio is the median over rounds of neighbouring passes (bare, env),
since the machine's speed drifts.

    python scripts/bench_env.py [--robots quadruped snake8] [--seconds 3] [--rounds 7]
                                [--clock cpu|wall]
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


def _env_pass(env, actions, spec, clock):
    """Step the env through `actions`, resetting when an episode ends; returns the
    episodes (start state, the controls of each step) and the seconds spent in `step`."""
    m, d = env.sim.model, env.sim.data
    episodes, spent, seed = [], 0.0, 0

    def start():
        env.reset(seed=seed)
        state = np.empty(mujoco.mj_stateSize(m, spec))
        mujoco.mj_getState(m, d, state, spec)
        episodes.append((state, []))

    start()
    for a in actions:
        t = clock()
        _, _, terminated, truncated, _ = env.step(a)
        spent += clock() - t
        episodes[-1][1].append(d.ctrl.copy())
        if terminated or truncated:
            seed += 1
            start()
    return episodes, spent


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", nargs="*", default=["snake6", "quadruped", "hexapod"])
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--rounds", type=int, default=7)
    p.add_argument("--clock", choices=["wall", "cpu"], default="cpu",
                   help="time by wall clock or by the process's CPU time (default), which a "
                   "shared machine's preemption does not inflate")
    args = p.parse_args(argv)
    clock = time.perf_counter if args.clock == "wall" else time.process_time
    print(f"{'robot':>10} {'env RTF':>9} {'bare RTF':>9} {'env/bare':>9}  (target >= 0.8)")
    for name in args.robots:
        env = gymnasium.make("conro_mj/Walk-v0", robot=name, seconds=args.seconds).unwrapped
        m = env.sim.model
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        n = int(round(args.seconds / 0.02))
        actions = np.random.default_rng(0).uniform(env.action_space.low / 2,
                                                   env.action_space.high / 2, (n, len(env._acts)))
        ratios, env_rtf, bare_rtf = [], [], []
        bare_d = mujoco.MjData(m)
        for _ in range(args.rounds):
            episodes, env_s = _env_pass(env, actions, spec, clock)
            t_bare = 0.0
            for state, controls in episodes:
                mujoco.mj_setState(m, bare_d, state, spec)
                t = clock()
                for c in controls:
                    bare_d.ctrl[:] = c
                    mujoco.mj_step(m, bare_d, env._steps)
                t_bare += clock() - t
            sim_s = n * env._steps * m.opt.timestep
            ratios.append(t_bare / env_s)
            env_rtf.append(sim_s / env_s)
            bare_rtf.append(sim_s / t_bare)
        print(f"{name:>10} {statistics.median(env_rtf):>9.1f} {statistics.median(bare_rtf):>9.1f} "
              f"{statistics.median(ratios):>9.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
