"""A world whose state goes non-finite is reset and counted, and never reaches a replay buffer,
a rollout's loss or a gradient."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import navjax
from navjax.agents import ppo, td3
from navjax.env import NavEnv
from navjax.training.logbook import chunk_rows
from navjax.training.program import Program
from navjax.wrappers import VecEnv

# Short runs, compiled without most of XLA's optimisations (conftest).
pytestmark = pytest.mark.usefixtures("fast_compiles")

POISON_STEP = 3


class Diverging(NavEnv):
    """A navjax env whose worlds with a goal right of the centre blow up at their third step:
    robot state, observation and reward all turn NaN (as a diverged physics step would)."""

    def step(self, state, action):
        state = super().step(state, action)
        nav = state.pipeline_state
        poison = (nav.steps == POISON_STEP) & (nav.goal[0] > 0)
        nan = lambda x: jnp.where(poison, jnp.nan, x) if jnp.issubdtype(x.dtype, jnp.floating) else x  # noqa: E731
        return state.replace(pipeline_state=nav.replace(robot=jax.tree.map(nan, nav.robot)), obs=nan(state.obs),
                             reward=nan(state.reward))


def diverging_env() -> Diverging:
    return Diverging(navjax.configure("empty"))


def finite(tree) -> bool:
    return all(bool(np.isfinite(np.asarray(x)).all()) for x in jax.tree.leaves(tree)
               if np.issubdtype(np.asarray(x).dtype, np.floating))


def test_batched_env_resets_and_flags_a_world_that_went_non_finite():
    vec = VecEnv(diverging_env(), 16)
    state = jax.jit(vec.reset)(jax.random.PRNGKey(0))
    poisoned = np.asarray(state.pipeline_state.goal[:, 0] > 0)
    assert 0 < poisoned.sum() < 16
    step = jax.jit(vec.step)
    action = jnp.zeros((16, 2))
    for t in range(1, POISON_STEP + 1):
        before = state.obs
        state = step(state, action)
        assert finite(state.obs) and finite(state.pipeline_state.robot) and finite(state.info["last_obs"])
    flagged = np.asarray(state.info["nan_reset"]) > 0
    np.testing.assert_array_equal(flagged, poisoned)
    # the flagged worlds start over; their step reads as a time-out from where it began, reward 0,
    # and counts as no episode
    np.testing.assert_array_equal(np.asarray(state.pipeline_state.steps)[flagged], 0)
    np.testing.assert_array_equal(np.asarray(state.pipeline_state.steps)[~flagged], POISON_STEP)
    np.testing.assert_array_equal(np.asarray(state.info["last_obs"])[flagged], np.asarray(before)[flagged])
    assert (np.asarray(state.reward)[flagged] == 0).all() and (np.asarray(state.done)[flagged] == 1).all()
    assert (np.asarray(state.info["truncation"])[flagged] == 1).all()
    assert (np.asarray(state.info["episode"]["done"]) == 0).all()


def test_td3_never_stores_or_learns_from_a_diverged_world():
    config = td3.TD3Config(num_envs=16, total_steps=16 * 20, warmup_steps=160, chunk_iterations=20,
                           batch_size=32, buffer_capacity=1024, actor_hidden=(16, 16), critic_hidden=(16, 16))
    program = Program(td3.make_agent(diverging_env(), config))
    state, metrics = program.train_chunk(program.init(0))  # half warm-up, half updates
    resets = float(metrics["nan_resets"])
    assert resets >= 1 and np.isfinite(float(metrics["critic_loss"]))
    assert finite(state.learner) and finite(state.buffer.data)
    # metrics.csv gets the count as it is (not divided by the episodes like the episode columns)
    (row,) = chunk_rows(jax.device_get(metrics), 320, 1.0, 320.0, [0])
    assert row["nan_resets"] == resets
    data = state.buffer.data
    size = int(state.buffer.size)
    obs, next_obs = np.asarray(data.obs)[0, :size], np.asarray(data.next_obs)[0, :size]
    # no stored transition is the diverged step's stand-in (next_obs = obs, reward 0)
    assert not np.any(np.all(obs == next_obs, axis=1) & (np.asarray(data.reward)[0, :size] == 0))


def test_ppo_masks_a_diverged_world_out_of_its_loss():
    config = ppo.PPOConfig(num_envs=16, unroll_length=8, num_minibatches=2, update_epochs=1, chunk_iterations=2,
                           policy_hidden=(16, 16), value_hidden=(16, 16))
    program = Program(ppo.make_agent(diverging_env(), config))
    state, metrics = program.train_chunk(program.init(0))
    assert float(metrics["nan_resets"]) > 0
    assert finite(state.params) and finite(state.opt_state)
    assert all(np.isfinite(float(metrics[k])) for k in ("policy_loss", "value_loss", "entropy"))
