"""The Gymnasium environment: Gymnasium's own checker, catalog and synthesized shapes, seeded
starts that repeat, the vectorised form against single environments, and clear refusals."""

import dataclasses

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import conro_mj.envs  # noqa: F401 (registers conro_mj/Walk-v0)
from conro_mj.errors import InputError
from conro_mj.robot import shapes


def _make(robot="snake6", **kw):
    return gymnasium.make("conro_mj/Walk-v0", robot=robot, seconds=kw.pop("seconds", 1.0), **kw)


def test_gymnasiums_checker_passes():
    check_env(_make("quadruped").unwrapped, skip_render_check=True)


def test_a_catalog_robot_is_driven_in_discovery_order():
    env = _make("quadruped")
    obs, info = env.reset(seed=3)
    assert info["identified"] == "quadruped" and info["gait_source"] == "catalog"
    inner = env.unwrapped
    assert inner.modules == [2, 7, 3, 9, 1, 5]  # the host's DFS order, host left out
    assert obs.shape == (8 * 6,) and env.action_space.shape == (12,)
    assert np.all(obs[24:] == np.round(obs[24:]))  # IR link bits
    assert obs[24:].sum() == 11  # five docks, two linked ports each, and the host cable


def test_a_shape_the_catalog_does_not_know_gets_its_synthesized_heading():
    q = shapes.quadruped()
    three_legs = dataclasses.replace(q, modules=q.modules[:-1], docks=q.docks[:-1])
    env = _make(three_legs)
    _, info = env.reset(seed=0)
    assert info["identified"] is None and info["gait_source"] == "synthesized"
    total = 0.0
    for _ in range(25):
        obs, r, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and np.isfinite(r)
        total += r
    assert info["time_s"] == pytest.approx(0.5, abs=1e-9) and not truncated


def test_an_episode_is_truncated_at_its_seconds_and_repeats_with_its_seed():
    def rollout(seed):
        env = _make(seconds=0.4)
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        seen = [obs]
        for _ in range(20):
            obs, r, terminated, truncated, _ = env.step(env.action_space.sample())
            seen.append(obs)
        return np.array(seen), truncated

    (a, ta), (b, _), (c, _) = rollout(5), rollout(5), rollout(6)
    assert ta and np.array_equal(a, b) and not np.array_equal(a, c)


def test_the_vectorised_env_gives_the_single_envs_rollouts():
    seeds, steps = [11, 12], 10
    vec = gymnasium.make_vec("conro_mj/Walk-v0", num_envs=2, vectorization_mode="sync",
                             robot="snake6", seconds=1.0)
    obs, _ = vec.reset(seed=seeds)
    actions = np.random.default_rng(0).uniform(-0.5, 0.5, (steps, 2, 12))
    vec_seen = [obs]
    for a in actions:
        obs, *_ = vec.step(a)
        vec_seen.append(obs)
    for i, seed in enumerate(seeds):
        env = _make()
        single = [env.reset(seed=seed)[0]]
        for a in actions:
            single.append(env.step(a[i])[0])
        assert np.array_equal(np.array(single), np.array(vec_seen)[:, i])


def test_frames_and_refusals():
    env = _make(render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and frame.std() > 1
    env.close()
    with pytest.raises(InputError, match="neither a catalog robot"):
        _make("no_such_robot")
    with pytest.raises(InputError, match="seconds"):
        _make(seconds=0.0)
    with pytest.raises(InputError, match="render_mode"):
        _make(render_mode="depth")
