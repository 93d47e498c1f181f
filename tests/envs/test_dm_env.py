"""The dm_env form of the walking environment: dm_env's own conformance tests, episodes that
end as dm_env says (discount 0 on a tip, 1 when cut), and seeded starts that repeat."""

import unittest

import numpy as np
from dm_env import StepType, test_utils

from conro_mj.envs import DmWalkEnv


class DmEnvConformance(test_utils.EnvironmentTestMixin, unittest.TestCase):
    """dm_env's checks: reset, step after reset, a long random action sequence (which
    crosses episode ends: 0.3 s episodes), the specs honoured."""

    def make_object_under_test(self):
        return DmWalkEnv(robot="snake6", seconds=0.3, seed=0)


def test_an_episode_cut_at_its_length_ends_with_discount_one_and_the_next_step_restarts():
    env = DmWalkEnv(robot="snake6", seconds=0.1, seed=1)
    first = env.reset()
    assert first.step_type == StepType.FIRST and first.reward is None
    steps = [env.step(np.zeros(env.action_spec().shape)) for _ in range(5)]
    assert [s.step_type for s in steps] == [StepType.MID] * 4 + [StepType.LAST]
    assert steps[-1].discount == 1.0  # truncated, not terminated
    assert env.step(np.zeros(env.action_spec().shape)).step_type == StepType.FIRST


def test_a_tip_ends_the_episode_with_discount_zero():
    env = DmWalkEnv(robot="snake6", seconds=5.0, seed=0)
    env.reset()
    spec = env.action_spec()
    rng = np.random.default_rng(0)
    for _ in range(250):
        t = env.step(rng.choice([spec.minimum, spec.maximum], axis=0))
        if t.last():
            break
    assert t.last() and t.discount == 0.0 and env.last_info["time_s"] < 5.0


def test_same_seed_same_episode_and_the_specs_are_the_gym_spaces():
    runs = []
    for _ in range(2):
        env = DmWalkEnv(robot="quadruped", seconds=0.2, seed=4)
        obs = [env.reset().observation]
        obs += [env.step(np.full(12, 0.2)).observation for _ in range(3)]
        runs.append(np.array(obs))
    assert np.array_equal(runs[0], runs[1])
    other = DmWalkEnv(robot="quadruped", seconds=0.2, seed=5).reset().observation
    assert not np.array_equal(other, runs[0][0])
    box = env.gym.observation_space
    assert np.array_equal(env.observation_spec().minimum, box.low)
    assert env.action_spec().shape == env.gym.action_space.shape == (12,)


def test_an_action_of_the_wrong_shape_is_refused_by_name():
    import pytest

    env = DmWalkEnv(robot="snake6", seconds=0.2, seed=0)
    env.reset()
    with pytest.raises(ValueError, match="12 joint targets"):
        env.step(np.zeros(5))
