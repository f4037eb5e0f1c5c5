"""The Gymnasium adapters (`navjax.gym`): Gymnasium's own env checker, same-step auto-reset
with the final observation in `info`, discrete actions, and a CleanRL-style loop."""

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import navjax
from navjax import gym as navgym

pytestmark = pytest.mark.usefixtures("fast_compiles")


@pytest.mark.parametrize("actions", ["continuous", "discrete"])
def test_one_world_passes_gymnasiums_env_checker(actions):
    env = navgym.make("arena", actions=actions, render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    # the one warning left is that an env built without gymnasium.make has no spec to re-make
    assert [str(w.message) for w in caught if "spec" not in str(w.message)] == []
    image = env.render()
    assert image.shape == (400, 400, 3) and image.dtype == np.uint8 and image.std() > 0


def test_episodes_end_as_terminated_or_truncated_with_the_outcome():
    env = navgym.make("empty", time_limit=1.0)  # 5 control steps
    obs, info = env.reset(seed=0)
    assert info["outcome"] == "running" and env.observation_space.contains(obs)
    for step in range(1, 6):
        obs, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
        if terminated or truncated:
            break
    assert (step, terminated, truncated, info["outcome"]) == (5, False, True, "timeout")
    with pytest.raises(ValueError, match="outside the action space"):
        env.step(np.array([2.0, 0.0], np.float32))
    with pytest.raises(ValueError, match="actions='joystick'; allowed: 'continuous', 'discrete'"):
        navgym.make("empty", actions="joystick")


def test_vector_env_resets_in_the_same_step_and_reports_the_final_observation():
    envs = navgym.make_vec("empty", num_envs=4, time_limit=1.0)
    obs, _ = envs.reset(seed=3)
    assert obs.shape == (4, 44) and envs.observation_space.contains(obs)
    again, _ = envs.reset(seed=3)
    np.testing.assert_array_equal(obs, again)
    action = np.tile(np.array([1.0, 0.5], np.float32), (4, 1))
    for _ in range(4):
        obs, reward, terminated, truncated, info = envs.step(action)
        assert not (terminated | truncated).any() and not info["_final_obs"].any()
    obs, reward, terminated, truncated, info = envs.step(action)  # the 5th step: every world times out
    assert truncated.all() and not terminated.any() and info["_final_obs"].all()
    final = info["final_obs"]
    # the final observation still holds the last command; the returned one starts a fresh episode
    np.testing.assert_allclose(final[:, -2:], np.tile([1.0, 0.5], (4, 1)), atol=1e-6)
    np.testing.assert_array_equal(obs[:, -2:], 0.0)
    assert list(info["final_info"]["outcome"]) == ["timeout"] * 4
    np.testing.assert_array_equal(info["episode"]["l"], 5)
    assert envs.metadata["autoreset_mode"].name == "SAME_STEP"


def test_cleanrl_style_random_loop_counts_episodes_like_the_batched_env():
    envs = navgym.make_vec("arena", num_envs=8, actions="discrete")
    envs.action_space.seed(0)
    obs, _ = envs.reset(seed=0)
    finished, successes = 0, 0
    for _ in range(100):
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        assert envs.observation_space.contains(obs) and np.isfinite(reward).all()
        finished += int(info["_episode"].sum())
        successes += int(info["episode"]["success"][info["_episode"]].sum())
        assert ((terminated | truncated) == info["_final_obs"]).all()
    assert finished > 8  # random actions crash often in the arena
    assert successes < finished
    assert isinstance(envs.nav, navjax.NavEnv)
