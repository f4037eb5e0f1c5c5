"""DQN: double-DQN targets, prioritized replay, epsilon schedule, learning, checkpoints, the CLI."""

import dataclasses
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from learner_checks import learned_and_random_success, trainer

import navjax
from navjax import checkpoint as ckpt
from navjax.agents import dqn, replay, sumtree, td3
from navjax.agents.replay import Transition
from navjax.inference import load_policy

# Compiled without most of XLA's optimisations (conftest); the learning test turns them back on.
pytestmark = pytest.mark.usefixtures("fast_compiles")

SMALL = dqn.DQNConfig(num_envs=32, total_steps=32 * 40 * 2, warmup_steps=640, chunk_iterations=40, batch_size=64,
                      buffer_capacity=8192, critic_hidden=(32, 32))


def test_double_dqn_target_equals_hand_computed_values():
    online = jnp.array([[1.0, 3.0, 2.0], [0.5, -1.0, 4.0]])  # online argmax: action 1, then action 2
    target = jnp.array([[10.0, 20.0, 30.0], [7.0, 8.0, 9.0]])
    reward, discount = jnp.array([1.0, -2.0]), jnp.array([1.0, 0.0])
    got = dqn.td_target(online, target, reward, discount, gamma=0.9)
    np.testing.assert_allclose(got, [1.0 + 0.9 * 20.0, -2.0])  # target net's value of the online choice
    plain = dqn.td_target(online, target, reward, discount, gamma=0.9, double=False)
    np.testing.assert_allclose(plain, [1.0 + 0.9 * 30.0, -2.0])  # max of the target net


def test_the_loss_regresses_on_the_double_dqn_target_of_the_stored_action():
    config = dataclasses.replace(SMALL, critic_hidden=(8,), gamma=0.5, critic_loss="mse", n_step=1)
    actions = np.eye(3, 2, dtype=np.float32)
    state = jax.jit(lambda key: dqn.init(key, config, 4, 2, actions))(jax.random.PRNGKey(0))
    state = state.replace(target_q=jax.tree.map(lambda x: x * 2.0 + 0.1, state.target_q))
    k = jax.random.split(jax.random.PRNGKey(1), 2)
    batch = Transition(obs=jax.random.normal(k[0], (5, 4)), action=jnp.array([0, 1, 2, 1, 0]),
                       reward=jnp.arange(5.0), discount=jnp.array([1.0, 1, 0, 1, 1]),
                       next_obs=jax.random.normal(k[1], (5, 4)))
    net = dqn.build_module(state.network)
    q_next, q_next_target = net.apply(state.q, batch.next_obs), net.apply(state.target_q, batch.next_obs)
    best = np.argmax(np.asarray(q_next), axis=1)
    target = np.asarray(batch.reward) + 0.5 * np.asarray(batch.discount) * np.asarray(q_next_target)[np.arange(5), best]
    q = np.asarray(net.apply(state.q, batch.obs))[np.arange(5), np.asarray(batch.action)]
    _, metrics, td = jax.jit(dqn.update)(state, batch, jax.random.PRNGKey(2), jnp.ones(5))
    np.testing.assert_allclose(td, target - q, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(metrics["q_loss"], np.mean(0.5 * (target - q) ** 2), rtol=1e-5)


def test_a_pessimistic_q_table_takes_plain_sgd_steps_of_half_the_td_error():
    # The grid DQN's setting: a 4-cell table from -1 / (1 - gamma), SGD at lr = 0.5 x batch.
    config = dataclasses.replace(SMALL, critic_hidden=(), cells=4, initial_q=-10.0, gamma=0.9, critic_loss="mse",
                                 optimizer="sgd", critic_lr=0.5 * 2, n_step=1, tau=1.0)
    state = dqn.init(jax.random.PRNGKey(0), config, 1, 2, np.eye(2, dtype=np.float32))
    net = dqn.build_module(state.network)
    table = lambda params: np.asarray(net.apply(params, jnp.arange(4.0)[:, None]))
    np.testing.assert_array_equal(table(state.q), np.full((4, 2), -10.0))
    # cell 1, action 0 reaches the goal (terminal, -1); cell 2, action 1 steps to cell 3 (-1 + 0.9 * -10)
    batch = Transition(obs=jnp.array([[1.0], [2.0]]), action=jnp.array([0, 1]), reward=jnp.array([-1.0, -1.0]),
                       discount=jnp.array([0.0, 1.0]), next_obs=jnp.array([[0.0], [3.0]]))
    state, _, _ = dqn.update(state, batch, jax.random.PRNGKey(1), jnp.ones(2))
    expected = np.full((4, 2), -10.0)
    expected[1, 0] = -10.0 + 0.5 * (-1.0 + 10.0)
    expected[2, 1] = -10.0 + 0.5 * (-1.0 + 0.9 * -10.0 + 10.0)
    np.testing.assert_allclose(table(state.q), expected, rtol=1e-6)
    with pytest.raises(ValueError, match="optimizer='rmsprop'; allowed: 'adam', 'adamw', 'sgd'"):
        dqn.init(jax.random.PRNGKey(0), dataclasses.replace(config, optimizer="rmsprop"), 1, 2,
                 np.eye(2, dtype=np.float32))
    with pytest.raises(ValueError, match="optimizer='rmsprop'; allowed: 'adam', 'adamw', 'sgd'"):
        dqn.make_agent(navjax.make_env("empty"), dataclasses.replace(SMALL, optimizer="rmsprop"))


def test_epsilon_falls_linearly_to_its_final_value():
    config = dataclasses.replace(SMALL, epsilon_start=1.0, epsilon_final=0.1, exploration_fraction=0.5)
    decay = int(0.5 * config.total_updates)
    assert float(dqn.epsilon(config, jnp.array(0))) == 1.0
    np.testing.assert_allclose(float(dqn.epsilon(config, jnp.array(decay // 2))), 1.0 - 0.9 * (decay // 2) / decay,
                               rtol=1e-6)
    assert abs(float(dqn.epsilon(config, jnp.array(10 * decay))) - 0.1) < 1e-6


def test_sum_tree_keeps_every_partial_sum():
    tree = sumtree.init(5)  # padded to 8 leaves
    tree = sumtree.set_priorities(tree, jnp.array([0, 3, 4]), jnp.array([1.0, 2.0, 4.0]))
    tree = sumtree.set_priorities(tree, jnp.array([3]), jnp.array([0.5]))
    assert float(sumtree.total(tree)) == 5.5
    np.testing.assert_array_equal(sumtree.priorities(tree, 5), [1.0, 0, 0, 0.5, 4.0])
    # Prefix sums 1 | 1.5 | 5.5: masses map to the leaf whose interval holds them.
    np.testing.assert_array_equal(sumtree.find(tree, jnp.array([0.0, 0.99, 1.0, 1.49, 1.5, 5.49])), [0, 0, 3, 3, 4, 4])


def test_prioritized_sampling_frequencies_match_the_priorities():
    example = Transition(obs=jnp.zeros(1), action=jnp.zeros(1), reward=jnp.zeros(()), discount=jnp.zeros(()),
                         next_obs=jnp.zeros(1))
    buffer = replay.init(example, 8, prioritized=True)
    batch = jax.tree.map(lambda x: jnp.broadcast_to(x, (6,) + x.shape), example)
    buffer = replay.add(buffer, batch.replace(reward=jnp.arange(6.0)))  # 6 of 8 slots used
    np.testing.assert_array_equal(sumtree.priorities(buffer.priorities[0], 8), [1, 1, 1, 1, 1, 1, 0, 0])
    td = jnp.array([[0.0, 1.0, 2.0, 3.0, 4.0, 5.0]])
    buffer = replay.set_priorities(buffer, jnp.arange(6)[None], td, alpha=1.0, eps=0.0)
    draw = jax.jit(lambda k: replay.sample_prioritized(buffer, k, 64, beta=1.0))
    counts = np.zeros(6)
    for i in range(200):
        sample, index, weights = draw(jax.random.PRNGKey(i))
        counts += np.bincount(np.asarray(index).ravel(), minlength=6)[:6]
        np.testing.assert_array_equal(sample.reward, np.asarray(index).ravel().astype(np.float32))
    expected = np.arange(6) / 15.0
    np.testing.assert_allclose(counts / counts.sum(), expected, atol=0.01)
    assert counts[0] == 0  # zero priority: never drawn
    # Importance weights (N P(i))^-1, over their batch maximum: P(1) = 1/15 gets weight 1.
    _, index, weights = draw(jax.random.PRNGKey(0))
    p = np.asarray(index).ravel() / 15.0
    np.testing.assert_allclose(weights, (1 / (6 * p)) / np.max(1 / (6 * p)), rtol=1e-5)
    new = replay.add(buffer, batch.replace(reward=jnp.full(6, 9.0)))  # new entries at the top priority
    np.testing.assert_array_equal(sumtree.priorities(new.priorities[0], 8)[6:], [5.0, 5.0])


def test_an_env_without_discrete_actions_is_refused():
    from brax import envs as brax_envs

    with pytest.raises(ValueError, match="no `discrete_actions` table"):
        dqn.make_agent(brax_envs.get_environment("fast"), SMALL)


LEARNING = dataclasses.replace(dqn.DQNConfig(), num_envs=64, total_steps=64 * 1200, warmup_steps=3200,
                               chunk_iterations=600, critic_hidden=(64, 64), buffer_capacity=65536,
                               prioritized=True, dueling=True)


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    """The learning check's run (directory, held-out success, random's), which the checkpoint test
    reads instead of training a run of its own."""
    run_dir = tmp_path_factory.mktemp("dqn") / "run"
    return (run_dir, *learned_and_random_success(trainer(dqn), LEARNING, run_dir=run_dir))


def test_short_training_with_prioritized_replay_and_a_dueling_head_beats_random_policy(learned):
    _, success, random = learned
    assert success >= random + 0.4, (success, random)


def test_prioritized_replay_serves_td3_too():
    # TD3's update takes the importance weights and returns the TD errors that become priorities.
    config = dataclasses.replace(td3.TD3Config(), actor_hidden=(8,), critic_hidden=(8,))
    state = jax.jit(lambda key: td3.init(key, config, 3, 2))(jax.random.PRNGKey(0))
    k = jax.random.split(jax.random.PRNGKey(1), 3)
    example = Transition(obs=jnp.zeros(3), action=jnp.zeros(2), reward=jnp.zeros(()), discount=jnp.zeros(()),
                         next_obs=jnp.zeros(3))
    data = Transition(obs=jax.random.normal(k[0], (16, 3)), action=jnp.zeros((16, 2)),
                      reward=jax.random.normal(k[1], (16,)), discount=jnp.ones(16),
                      next_obs=jax.random.normal(k[2], (16, 3)))
    # jitted, each a single compile instead of one per operation
    buffer = jax.jit(lambda: replay.add(replay.init(example, 16, prioritized=True), data))()
    buffer = jax.jit(lambda b: replay.set_priorities(b, jnp.arange(16)[None], jnp.arange(16.0), alpha=1.0))(buffer)
    batch, index, weights = jax.jit(lambda b: replay.sample_prioritized(b, jax.random.PRNGKey(2), 8, beta=0.4))(buffer)
    update = jax.jit(td3.update)
    _, metrics, td = update(state, batch, jax.random.PRNGKey(3), weights)
    _, plain, _ = update(state, batch, jax.random.PRNGKey(3), jnp.ones(8))
    assert td.shape == (8,) and np.all(np.isfinite(td))
    buffer = jax.jit(lambda b: replay.set_priorities(b, index, td, alpha=0.6))(buffer)
    leaves = sumtree.priorities(buffer.priorities[0], 16)
    np.testing.assert_allclose(leaves[np.asarray(index[0])], (np.abs(np.asarray(td)) + 1e-6) ** 0.6, rtol=1e-5)
    assert float(jnp.min(weights)) < 0.9  # unequal priorities give unequal weights ...
    assert float(metrics["critic_loss"]) < float(plain["critic_loss"])  # ... which scale the loss down


def test_bad_epsilon_range_is_refused_with_one_line():
    with pytest.raises(ValueError, match="epsilon-start=0.1, epsilon-final=0.5"):
        dqn.make_agent(navjax.make_env("empty"), dataclasses.replace(SMALL, epsilon_start=0.1, epsilon_final=0.5))


def test_checkpointed_policy_plays_only_the_drlnav_actions(learned):
    run_dir, _, _ = learned  # the learning check's run: a dueling head over the same action table
    env = navjax.make_env("empty")
    _, meta = ckpt.read_meta(run_dir)
    assert meta["algorithm"] == "dqn" and meta["network"]["kind"] == "discrete_q_mlp"
    actions = np.asarray(load_policy(run_dir)(jax.random.normal(jax.random.PRNGKey(0), (64, 44))))
    table = env.discrete_actions
    assert all(np.any(np.all(np.abs(table - a) < 1e-6, axis=1)) for a in actions)
    assert len({tuple(a) for a in actions}) >= 2  # not one constant action
