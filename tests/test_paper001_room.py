"""Paper 001's own setting: one fixed room, its eleven targets, pedestrians blind to the robot and
the DQN's four actions (navjax.scenarios `paper001_room`, navjax.presets `paper001-*`). The numbers
typed here are the paper's (../shared/seeds/001: Table 1, section 3.1)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from navjax import cli
from navjax.env import Outcome, make_env
from navjax.scenarios import PAPER001_TARGETS

pytestmark = pytest.mark.usefixtures("fast_compiles")

WORLDS = 8


def _resets(name, **overrides):
    env = make_env(name, **overrides)
    return env, jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(3), WORLDS))


def test_every_world_is_the_same_room_with_its_own_pedestrians_start_at_the_origin_and_a_paper_target():
    env, state = _resets("paper001_room")
    nav = state.pipeline_state
    moving = np.array(env.config.world.moving)
    pos = np.asarray(nav.obstacles.pos)
    np.testing.assert_array_equal(pos[:, ~moving], np.broadcast_to(pos[0, ~moving], pos[:, ~moving].shape))
    assert np.ptp(pos[:, moving], axis=0).max() > 0.1  # the pedestrians start elsewhere in each world
    footprint = np.asarray(jax.vmap(env.footprint)(nav))
    np.testing.assert_allclose(footprint, 0.0, atol=1e-6)
    goals = np.asarray(nav.goal)
    assert all(np.min(np.linalg.norm(np.asarray(PAPER001_TARGETS) - g, axis=-1)) < 1e-6 for g in goals)
    _, crowd = _resets("crowd")  # navjax's crowd draws a room per world
    crowd_pos = np.asarray(crowd.pipeline_state.obstacles.pos)
    assert np.ptp(crowd_pos[:, ~moving], axis=0).max() > 0.1


def _stand_still(name):
    """Outcomes (WORLDS,) and distances driven of robots that never move, over one 50 s episode."""
    env, state = _resets(name)
    stand = jnp.tile(jnp.array([-1.0, 0.0]), (WORLDS, 1))  # v = v_min = 0, omega = 0

    def step(carry, _):
        state, outcome = carry
        nxt = jax.vmap(env.step)(state, stand)
        first = (outcome == 0) & (nxt.info["outcome"] != 0)
        return (nxt, jnp.where(first, nxt.info["outcome"], outcome)), None

    (state, outcome), _ = jax.jit(lambda s: jax.lax.scan(step, (s, jnp.zeros(WORLDS, jnp.int32)), None,
                                                         length=env.config.max_steps))(state)
    return np.asarray(outcome), np.asarray(state.pipeline_state.path_length)


def test_pedestrians_walk_into_a_robot_that_stands_still_and_that_is_a_collision():
    outcome, driven = _stand_still("paper001_room")
    assert np.all(driven == 0.0)
    assert np.sum(outcome == Outcome.COLLISION_OBSTACLE) >= 2, outcome
    # In navjax's `crowd` pedestrians step around a robot: one standing still is never touched.
    outcome, _ = _stand_still("crowd")
    assert not np.any(outcome == Outcome.COLLISION_OBSTACLE), outcome


def test_a_room_that_blocks_its_start_is_refused_in_one_line():
    env, state = _resets("paper001_room")
    furniture = np.asarray(state.pipeline_state.obstacles.pos)[0, ~np.array(env.config.world.moving)][0]
    with pytest.raises(ValueError) as error:
        make_env("paper001_room", **{"world.start_point": [float(furniture[0]), float(furniture[1])]})
    assert "start_point" in str(error.value) and "layout_seed=" in str(error.value) and "\n" not in str(error.value)
    with pytest.raises(ValueError, match=r"goal_set=.*within 2.8 m"):
        make_env("paper001_room", **{"world.goal_set": [[2.9, 0.0]]})


def test_the_dqn_plays_forward_backward_and_turns_in_place():
    env = make_env("paper001_room", action_set="paper001", v_min=-0.22)
    actions = jnp.asarray(env.discrete_actions)
    assert actions.shape == (4, 2)
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    step = jax.jit(env.step)
    x0, y0, yaw0 = (float(v) for v in env.dynamics.pose(state.pipeline_state.robot))
    moves = []
    for index in range(4):
        nxt = step(state, actions[index])
        x, y, yaw = (float(v) for v in env.dynamics.pose(nxt.pipeline_state.robot))
        along = (x - x0) * np.cos(yaw0) + (y - y0) * np.sin(yaw0)
        moves.append((along, float(np.angle(np.exp(1j * (yaw - yaw0))))))
    dt = 0.2  # one LDS-01 scan period
    np.testing.assert_allclose(moves, [(0.22 * dt, 0.0), (-0.22 * dt, 0.0), (0.0, 1.0 * dt), (0.0, -1.0 * dt)],
                               atol=1e-5)
    with pytest.raises(ValueError, match=r"action_set='paper001' drives at -0.22 m/s; needs robot.v_min <= -0.22"):
        make_env("paper001_room", action_set="paper001")


@pytest.mark.parametrize("algorithm", ["td3", "ddpg", "dqn"])
def test_paper001_presets_hold_table_1(algorithm):
    spec = cli.parse(algorithm, ["--preset", f"paper001-{algorithm}"]).spec(algorithm)
    learner, env = spec.learner, spec.env_config
    assert (learner.optimizer, learner.critic_loss, learner.buffer_capacity, learner.gamma) == ("adamw", "huber", 1_000_000, 0.99)
    assert learner.critic_hidden == (512, 512) and learner.prioritized
    if algorithm == "dqn":
        assert (learner.batch_size, learner.critic_lr, learner.tau) == (128, 0.003, 0.003)
        assert (learner.epsilon_start, learner.epsilon_final) == (1.0, 0.05) and env.action_set == "paper001"
    else:
        assert (learner.batch_size, learner.actor_lr, learner.critic_lr, learner.tau) == (1024, 3e-4, 3e-4, 3e-4)
        assert learner.actor_hidden == (512, 512)
    assert env.reward == "drlnav_a_001" and env.observation_size == 44
    assert (env.robot.v_max, env.robot.omega_max, env.time_limit) == (0.22, 2.0, 50.0)
    assert not env.world.pedestrians_yield and env.world.layout_seed >= 0
