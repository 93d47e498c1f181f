"""The walking environment for dm_control users: WalkEnv behind dm_env's interface
(TimeStep, specs), so dm_control-style agents and tools drive a Conro robot unchanged."""

from __future__ import annotations

import dm_env
import numpy as np
from dm_env import specs

from conro_mj.envs.walk import WalkEnv

__all__ = ["DmWalkEnv"]


class DmWalkEnv(dm_env.Environment):
    """`DmWalkEnv(robot="quadruped", seed=0)`: a dm_env.Environment over WalkEnv.

    dm_env's reset takes no seed, so the episodes' starts come from `seed` given here: the
    first reset seeds WalkEnv with it and later ones draw on, as Gymnasium does. An episode
    that tips ends with discount 0; one cut at `seconds` ends with discount 1 (dm_env's
    truncation). A step after the last one starts the next episode, as dm_env asks.

    Args:
        seed: seed of the episodes' perturbed starts.
        **env_kwargs: WalkEnv's (robot, seconds, friction, energy_weight, render_mode...).
    """

    def __init__(self, seed: int | None = 0, **env_kwargs):
        self.gym = WalkEnv(**env_kwargs)
        self._seed = seed
        self._reset_next = True
        box = self.gym.observation_space
        self._observation_spec = specs.BoundedArray(box.shape, box.dtype, box.low, box.high,
                                                    name="observation")
        act = self.gym.action_space
        self._action_spec = specs.BoundedArray(act.shape, act.dtype, act.low, act.high,
                                               name="joint_targets")
        self.last_info: dict = {}

    def reset(self) -> dm_env.TimeStep:
        observation, self.last_info = self.gym.reset(seed=self._seed)
        self._seed = None  # later episodes draw on from the first seed
        self._reset_next = False
        return dm_env.restart(observation)

    def step(self, action) -> dm_env.TimeStep:
        if self._reset_next:
            return self.reset()
        observation, reward, terminated, truncated, self.last_info = self.gym.step(
            np.asarray(action, dtype=float))
        if terminated:
            self._reset_next = True
            return dm_env.termination(reward, observation)
        if truncated:
            self._reset_next = True
            return dm_env.truncation(reward, observation)
        return dm_env.transition(reward, observation)

    def observation_spec(self) -> specs.BoundedArray:
        return self._observation_spec

    def action_spec(self) -> specs.BoundedArray:
        return self._action_spec

    def reward_spec(self) -> specs.Array:
        return specs.Array((), np.float64, name="reward")

    def close(self) -> None:
        self.gym.close()
