"""Paper 001's crowd: pedestrians walking under social forces, a drifting goal, per-target evaluation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from navjax.controllers import go_to_goal, scripted_policy
from navjax.env import make_env
from navjax.evaluate import evaluate
from navjax.evaluate.__main__ import parser
from navjax.scenarios import TARGET_SETS

# Compiled without most of XLA's optimisations (conftest): compiling dominates these short runs.
pytestmark = pytest.mark.usefixtures("fast_compiles")


def test_crowd_has_ten_or_more_pedestrians_at_walking_speeds():
    world = make_env("crowd").config.world
    speeds = np.array([o.speed for o in world.slots if o.speed > 0])
    assert world.motion == "social" and len(speeds) >= 10
    assert speeds.min() >= 0.1 - 1e-6 and speeds.max() <= 0.3 + 1e-6


def test_goal_drifts_during_an_episode_and_the_robot_sees_it_move():
    env = make_env("crowd")
    state = jax.jit(env.reset)(jax.random.PRNGKey(4))
    step = jax.jit(env.step)
    goals, obs = [np.asarray(state.pipeline_state.goal)], [np.asarray(state.obs)]
    for _ in range(20):  # standing still: only the goal and the pedestrians move
        state = step(state, jnp.array([-1.0, 0.0]))
        goals.append(np.asarray(state.pipeline_state.goal))
        obs.append(np.asarray(state.obs))
    moved = np.linalg.norm(np.diff(goals, axis=0), axis=-1)
    np.testing.assert_allclose(moved.sum(), env.config.world.goal_speed * env.config.control_dt * 20, rtol=0.05)
    rays = env.config.lidar.num_rays
    assert np.ptp(np.array(obs)[:, rays]) > 0  # the observed goal distance changes


def test_paper001_targets_are_a_named_set_on_the_cli():
    args = parser().parse_args(["RUN", "--targets", "paper001", "1,1"])
    flat = [t for group in args.targets for t in group]
    assert flat[:11] == list(TARGET_SETS["paper001"]) and flat[11] == (1.0, 1.0)
    assert len(TARGET_SETS["paper001"]) == 11


def test_per_target_table_on_the_crowd_starts_every_episode_at_its_target():
    env = make_env("crowd")
    targets = TARGET_SETS["paper001"][:3]
    result = evaluate(env, scripted_policy(go_to_goal, env.config), targets=targets, per_target=4, seed=0, spl=False)
    np.testing.assert_allclose(result.episodes.goal, np.repeat(targets, 4, axis=0), atol=1e-6)
    rows = result.per_target
    assert [r["episodes"] for r in rows] == [4, 4, 4]
    for r in rows:
        assert r["success"] + r["collision_obstacle"] + r["collision_wall"] + r["timeout"] == r["episodes"]
