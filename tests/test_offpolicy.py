"""The off-policy learners' update rules and loop, checked against hand-computed values: TD3's
target smoothing, policy delay and Polyak order, SAC's temperature, time-outs in the replay,
logged losses, and what a resume keeps (the best policy, warm-up without a buffer; DDPG's OU noise:
tests/test_td3.py, beside the other DDPG run it shares its program with)."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from learner_checks import metrics_rows

import navjax
from navjax.agents import ddpg, sac, td3
from navjax.agents.base import reduce_chunk
from navjax.agents.replay import Transition
from navjax.evaluate import episodes
from navjax.training import train
from navjax.training.program import Program

# Compiled without most of XLA's optimisations (conftest), as in test_td3.py and test_seeds.py, whose
# programs of SMALL these tests share.
pytestmark = pytest.mark.usefixtures("fast_compiles")

SMALL = td3.TD3Config(num_envs=32, total_steps=32 * 40 * 4, warmup_steps=640, chunk_iterations=40,
                      batch_size=64, buffer_capacity=8192, actor_hidden=(32, 32), critic_hidden=(32, 32))
OBS, ACT = 44, 2


def _batch(key, n: int = 64) -> Transition:
    k = jax.random.split(key, 4)
    return Transition(obs=jax.random.normal(k[0], (n, OBS)), action=jax.random.uniform(k[1], (n, ACT), minval=-1),
                      reward=jax.random.normal(k[2], (n,)), discount=jnp.ones(n), next_obs=jax.random.normal(k[3], (n, OBS)))


def _leaves_equal(a, b) -> bool:
    return all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def test_smoothing_noise_is_clipped_before_it_is_added():
    config = dataclasses.replace(td3.TD3Config(), target_noise=100.0, target_noise_clip=0.3)
    pi = jnp.linspace(-0.9, 0.9, 2000).reshape(-1, 2)
    smoothed = np.asarray(td3.smoothed_target_action(pi, jax.random.PRNGKey(0), config))
    offset = smoothed - np.clip(np.asarray(pi), -1, 1)
    # With noise std 100 nearly every draw hits the clip: the offset is +-0.3, then the action is
    # clipped to [-1, 1] (so near the bounds the offset can be smaller, never larger).
    assert np.all(np.abs(offset) <= 0.3 + 1e-6)
    inside = np.abs(np.asarray(pi)) < 0.7
    assert np.mean(np.isclose(np.abs(offset[inside]), 0.3, atol=1e-6)) > 0.98  # |eps| < 0.3 has p = 0.0024
    assert np.all(np.abs(smoothed) <= 1.0)
    quiet = dataclasses.replace(config, target_noise=0.0)
    np.testing.assert_array_equal(np.asarray(td3.smoothed_target_action(pi, jax.random.PRNGKey(0), quiet)), pi)


def test_policy_delay_and_polyak_toward_the_updated_actor():
    config = dataclasses.replace(td3.TD3Config(), actor_hidden=(16,), critic_hidden=(16,), policy_delay=2, tau=0.1)
    update, batch = jax.jit(td3.update), jax.jit(_batch)
    state = jax.jit(lambda key: td3.init(key, config, OBS, ACT))(jax.random.PRNGKey(0))
    # A target that differs from the online actor, so the Polyak average is visible.
    state = state.replace(target_actor=jax.tree.map(lambda x: x + 0.5, state.target_actor))
    history = [state]
    losses = []
    for i in range(4):
        state, metrics, _ = update(state, batch(jax.random.PRNGKey(10 + i)), jax.random.PRNGKey(20 + i))
        history.append(state)
        losses.append(float(metrics["actor_loss"]))
    for i in range(4):
        before, after = history[i], history[i + 1]
        assert not _leaves_equal(before.critic, after.critic)  # the critic learns at every step
        if i % 2 == 0:  # updates 0 and 2: actor, then both targets toward the networks just updated
            assert not _leaves_equal(before.actor, after.actor)
            expected_actor = jax.tree.map(lambda t, a: 0.9 * t + 0.1 * a, before.target_actor, after.actor)
            expected_critic = jax.tree.map(lambda t, c: 0.9 * t + 0.1 * c, before.target_critic, after.critic)
            for got, want in ((after.target_actor, expected_actor), (after.target_critic, expected_critic)):
                for x, y in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
                    np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-6, atol=1e-7)
            assert np.isfinite(losses[i])
        else:  # delayed: actor and targets untouched, no actor loss to log
            assert _leaves_equal(before.actor, after.actor)
            assert _leaves_equal(before.target_actor, after.target_actor)
            assert _leaves_equal(before.target_critic, after.target_critic)
            assert np.isnan(losses[i])


def test_logged_actor_loss_averages_only_steps_that_updated_the_actor():
    metrics = {"actor_loss": jnp.array([[2.0], [jnp.nan], [4.0], [jnp.nan]]), "episodes": jnp.array([1.0, 0, 2, 0])}
    reduced = reduce_chunk(metrics)
    assert float(reduced["actor_loss"]) == 3.0  # not 1.5, the mean with the skipped steps as zeros
    assert float(reduced["episodes"]) == 3.0


@pytest.mark.parametrize("target_entropy, direction", [(-20.0, -1), (20.0, +1)])
def test_sac_temperature_moves_toward_the_target_entropy(target_entropy, direction):
    # The initial policy's entropy (about -1.2 nats at log-std -1.5 after the tanh) lies between
    # the two targets: alpha must fall when the entropy is above its target and rise below it.
    config = dataclasses.replace(sac.SACConfig(), actor_hidden=(16,), critic_hidden=(16,), init_alpha=0.1,
                                 target_entropy=target_entropy, alpha_lr=0.01)
    state = jax.jit(lambda key: sac.init(key, config, OBS, ACT))(jax.random.PRNGKey(0))
    update, batch = jax.jit(sac.update), jax.jit(_batch)  # one compile, not one per operation
    alphas = [float(jnp.exp(state.log_alpha))]
    for i in range(5):
        state, metrics, _ = update(state, batch(jax.random.PRNGKey(i)), jax.random.PRNGKey(100 + i))
        alphas.append(float(metrics["alpha"]))
    assert all(np.sign(b - a) == direction for a, b in zip(alphas, alphas[1:])), alphas


def test_time_outs_are_stored_with_discount_one_and_the_true_last_observation():
    # 5-step (1 s) episodes in an empty arena with random actions: no robot can reach a wall or
    # its goal in 0.22 m, so every episode ends by the time limit.
    env = navjax.make_env("empty", time_limit=1.0)
    config = dataclasses.replace(SMALL, num_envs=8, warmup_steps=8 * 20, chunk_iterations=20, buffer_capacity=1024,
                                 n_step=1)
    program = Program(td3.make_agent(env, config))
    state, metrics = program.train_chunk(program.init(0))
    data = jax.device_get(state.buffer.data)
    n = 20 * 8
    obs, action = data.obs[0, :n].reshape(20, 8, OBS), data.action[0, :n].reshape(20, 8, ACT)
    next_obs, discount = data.next_obs[0, :n].reshape(20, 8, OBS), data.discount[0, :n].reshape(20, 8)
    assert float(metrics["episodes"]) == 4 * 8 and float(metrics["success"]) == 0.0
    np.testing.assert_array_equal(discount, 1.0)  # time-outs bootstrap, and nothing terminated
    robot = env.config.robot
    ends = np.arange(20) % 5 == 4
    # The stored next observation is the episode's own last one: it reports the command of the
    # last action (previous v, omega entries), unlike the next episode's first observation.
    v = robot.v_min + (action[..., 0] + 1) / 2 * (robot.v_max - robot.v_min)
    np.testing.assert_allclose(next_obs[..., -2], v / robot.v_max, atol=1e-5)
    np.testing.assert_allclose(next_obs[..., -1], action[..., 1], atol=1e-5)
    assert np.all(np.any(next_obs[ends[:-1].nonzero()[0]] != obs[ends[:-1].nonzero()[0] + 1], axis=-1))
    np.testing.assert_array_equal(next_obs[:-1][~ends[:-1]], obs[1:][~ends[:-1]])


def test_reward_scale_scales_the_replay_but_not_the_logged_returns():
    # Warm-up only (random actions drawn from the same keys), so both runs step the same worlds.
    env = navjax.make_env("empty", time_limit=1.0)
    config = dataclasses.replace(SMALL, num_envs=8, warmup_steps=8 * 20, chunk_iterations=20, buffer_capacity=1024,
                                 n_step=1)
    runs = [Program(td3.make_agent(env, dataclasses.replace(config, reward_scale=scale))) for scale in (1.0, 0.01)]
    (plain, plain_metrics), (scaled, scaled_metrics) = [program.train_chunk(program.init(0)) for program in runs]
    plain_reward = np.asarray(plain.buffer.data.reward[0, :160])
    assert np.std(plain_reward) > 0.01  # the progress terms move, so a scale would show
    np.testing.assert_allclose(np.asarray(scaled.buffer.data.reward[0, :160]), 0.01 * plain_reward, rtol=1e-5,
                               atol=1e-9)
    np.testing.assert_allclose(float(scaled_metrics["return"]), float(plain_metrics["return"]), rtol=1e-5)


def test_best_policy_selection_survives_a_resume(tmp_path):
    env = navjax.make_env("empty")
    config = dataclasses.replace(SMALL, total_steps=32 * 40 * 4)
    options = dict(seed=1, eval_episodes=40, validation_episodes=20, progress=False)  # test_seeds' sizes
    full = train(td3.make_agent(env, config), run_dir=tmp_path / "full", **options)
    part = tmp_path / "part"
    train(td3.make_agent(env, config), run_dir=part, checkpoint_every=32 * 40 * 2, **options)
    # Cut back to the mid-run checkpoint, as if stopped there, and resume.
    import shutil

    shutil.rmtree(part / "checkpoints" / str(config.total_steps))
    resumed = train(td3.make_agent(env, config), run_dir=part, resume=True, **options)
    scores = [float(r["validation_success"]) for r in metrics_rows(tmp_path / "full")]
    assert full["validation_success"] == max(scores)
    for key in ("validation_success", "policy_env_steps", "success_rate", "collision_rate"):
        assert resumed[key] == full[key], key
    assert json.loads((part / "eval.json").read_text())["policy_env_steps"] == full["policy_env_steps"]


def test_resume_without_a_saved_buffer_warms_up_again(tmp_path):
    from navjax.training.driver import load_parent

    env = navjax.make_env("empty")
    run = tmp_path / "run"
    half = dataclasses.replace(SMALL, total_steps=SMALL.total_steps // 2)

    def updates() -> int:  # the learner's update count in the run's latest checkpoint
        return int(load_parent(td3.make_agent(env, SMALL), run).learned["learner"]["updates"])

    # SMALL (the programs of the tests above): 40 iterations of 32 worlds per chunk, one update per
    # iteration once the buffer holds its 640 warm-up transitions (20 iterations of transitions; the
    # first n_step - 1 iterations only fill the n-step windows, which checkpoints keep).
    train(td3.make_agent(env, half), run_dir=run, eval_episodes=0, progress=False, save_buffer=False)
    assert updates() == 2 * 40 - (SMALL.n_step - 1) - 20
    first = updates()
    train(td3.make_agent(env, SMALL), run_dir=run, resume=True, eval_episodes=0, progress=False, save_buffer=False)
    losses = [float(r["critic_loss"]) for r in metrics_rows(run)]
    assert len(losses) == 4 and all(np.isfinite(losses)), losses
    # The resume starts with an empty buffer, so it warms up again for 20 iterations instead of
    # sampling empty rows: 60 updates in its two chunks, not 80.
    assert updates() == first + 2 * 40 - 20


def test_validation_compiles_its_rollout_once():
    from navjax.evaluate import evaluate

    env = navjax.make_env("empty")
    program = Program(td3.make_agent(env, SMALL))
    state = program.init(0)
    first = program.policies(state)[0]
    state, _ = program.train_chunk(state)
    second = program.policies(state)[0]
    # (20 worlds: the validation size of the best-policy test above, whose rollout this one is)
    evaluate(env, first, 20, 0, spl=False, timing=False, record=False, validation=True)
    compiled = episodes._scan._cache_size()
    score = evaluate(env, second, 20, 0, spl=False, timing=False, record=False, validation=True)
    assert episodes._scan._cache_size() == compiled  # a new policy of the same network: no recompile
    again = evaluate(env, second, 20, 0, spl=False, timing=False, record=False, validation=True)
    untimed = lambda summary: {k: v for k, v in summary.items() if not k.endswith("_seconds")}  # noqa: E731
    np.testing.assert_equal(untimed(again.summary), untimed(score.summary))  # same worlds and policy: same score


@contextlib.contextmanager
def compiles():
    """The names of the functions XLA compiles inside (jax's `jax_log_compiles` records)."""
    names = []

    class Names(logging.Handler):
        def emit(self, record):
            match = re.match(r"Compiling (?:jit\()?([\w<>.]+)", record.getMessage())
            if match:
                names.append(match.group(1))

    handler, logger = Names(), logging.getLogger("jax")
    logger.addHandler(handler)
    try:
        with jax.log_compiles(True):
            yield names
    finally:
        logger.removeHandler(handler)


def test_a_second_run_of_an_equal_agent_compiles_nothing():
    env, again = navjax.make_env("empty"), navjax.make_env("empty")
    assert env == again and hash(env) == hash(again) and env != navjax.make_env("arena")
    # equal env and config: equal agents (their functions are module-level), so jit's caches serve both
    assert td3.make_agent(again, SMALL) == td3.make_agent(env, SMALL)
    assert hash(td3.make_agent(again, SMALL)) == hash(td3.make_agent(env, SMALL))
    assert td3.make_agent(env, dataclasses.replace(SMALL, batch_size=32)) != td3.make_agent(env, SMALL)
    assert ddpg.make_agent(env, ddpg.DDPGConfig()) != td3.make_agent(env, ddpg.DDPGConfig())  # another name
    # SMALL and 40 held-out worlds, as the best-policy test above: in the whole file, its programs
    train(td3.make_agent(env, SMALL), eval_episodes=40, progress=False)
    rollouts = episodes._scan._cache_size()
    with compiles() as compiled:
        train(td3.make_agent(navjax.make_env("empty"), SMALL), seed=3, eval_episodes=40, progress=False)
    # init, the chunk, the policy and the held-out rollout of a rebuilt env compile nothing again; only
    # the evaluation's latency timing jits the policy's `act` afresh, with its parameters baked in as
    # deployment would (`navjax.evaluate.timing`: one batched, one single-observation program)
    assert sorted(compiled) == ["act", "act"], compiled
    assert episodes._scan._cache_size() == rollouts


def test_n_step_transition_matches_hand_computed_returns():
    from navjax.agents.offpolicy import Step, nstep_transition

    gamma = 0.9
    # Five worlds, windows of 3 steps (oldest first): world 0 runs on, world 1 terminates at its
    # second step, world 2 times out at its first step, world 3 goes non-finite at its third step
    # and world 4 at its first (the wrapper reports those as time-outs with reward 0).
    reward = np.array([[1.0, 2.0, 4.0]] * 3 + [[1.0, 2.0, 0.0], [0.0, 2.0, 4.0]])
    ended = np.array([[0, 0, 0], [0, 1, 0], [1, 0, 0], [0, 0, 1], [1, 0, 0]], np.float32)
    terminated = np.array([[0, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]], np.float32)
    dropped = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 1], [1, 0, 0]], np.float32)
    next_obs = np.arange(5 * 3 * 2, dtype=np.float32).reshape(5, 3, 2)
    window = Step(obs=jnp.asarray(next_obs - 100), action=jnp.zeros((5, 3, 2)), reward=jnp.asarray(reward),
                  terminated=jnp.asarray(terminated), ended=jnp.asarray(ended), next_obs=jnp.asarray(next_obs),
                  dropped=jnp.asarray(dropped))
    t, valid = nstep_transition(window, gamma)
    np.testing.assert_allclose(t.reward[:4], [1 + 0.9 * 2 + 0.81 * 4, 1 + 0.9 * 2, 1.0, 1 + 0.9 * 2], rtol=1e-6)
    # bootstrap r + gamma * discount * Q(next_obs): gamma^3 after 3 steps, none after a termination,
    # gamma^1 from the true last observation at a time-out, and gamma^2 from where the dropped
    # step started (its next_obs is that observation) for world 3
    np.testing.assert_allclose(t.discount[:4], [0.81, 0.0, 1.0, 0.9], rtol=1e-6)
    np.testing.assert_array_equal(t.next_obs[:4], [next_obs[0, 2], next_obs[1, 1], next_obs[2, 0], next_obs[3, 2]])
    np.testing.assert_array_equal(t.obs, next_obs[:, 0] - 100)
    np.testing.assert_array_equal(valid, [True, True, True, True, False])  # world 4's oldest step is no step
    one = jax.tree.map(lambda x: x[:, :1], window)  # n = 1 is the one-step transition
    t1, valid1 = nstep_transition(one, gamma)
    np.testing.assert_allclose(t1.reward, reward[:, 0])
    np.testing.assert_allclose(t1.discount[:4], 1.0 - terminated[:4, 0])
    np.testing.assert_array_equal(valid1, dropped[:, 0] == 0)


def test_n_step_and_layer_norm_train_and_fill_the_buffer_with_n_step_returns():
    config = dataclasses.replace(SMALL, n_step=3, critic_layer_norm=True, num_envs=8, warmup_steps=8 * 10,
                                 chunk_iterations=20, buffer_capacity=1024)
    env = navjax.make_env("empty", time_limit=1.0)  # 5-step episodes, every one a time-out
    program = Program(td3.make_agent(env, config))
    state, metrics = program.train_chunk(program.init(0))
    assert np.isfinite(float(metrics["critic_loss"]))
    assert int(state.buffer.size) == (20 - 2) * 8  # the first n - 1 steps wait for their window to fill
    discount = np.asarray(state.buffer.data.discount[0, :18 * 8]).reshape(18, 8)
    # The transition stored at iteration i starts at step i - 2 of every world's 5-step episodes:
    # 3 steps ahead (gamma^2 stored) at steps 0-2 of an episode, then cut by the time-out at 3 and 4.
    per_step = np.array([0.99**2, 0.99**2, 0.99**2, 0.99, 1.0])
    np.testing.assert_allclose(discount, np.broadcast_to(per_step[np.arange(18) % 5, None], (18, 8)), rtol=1e-6)
    assert "LayerNorm_0" in str(jax.tree_util.tree_structure(state.learner.critic))


# -- hand-computed critic targets: the learners' update functions called directly, no monkeypatching ------------


def _mlp(params: dict, x: np.ndarray) -> np.ndarray:
    """An `networks.MLP`'s forward pass in numpy: Dense layers, ReLU between them."""
    layers = sorted(params, key=lambda name: int(name.split("_")[-1]))
    for i, name in enumerate(layers):
        x = x @ np.asarray(params[name]["kernel"], np.float64) + np.asarray(params[name]["bias"], np.float64)
        if i < len(layers) - 1:
            x = np.maximum(x, 0.0)
    return x


def _critics(params: dict, obs: np.ndarray, action: np.ndarray) -> np.ndarray:
    """A `QEnsemble`'s (num_critics, N) values in numpy: one MLP per slice of the stacked params."""
    stacked = params["params"]["VmapMLP_0"]
    count = next(iter(stacked.values()))["bias"].shape[0]
    x = np.concatenate([obs, action], axis=-1)
    return np.stack([_mlp(jax.tree.map(lambda p, i=i: np.asarray(p)[i], stacked), x)[:, 0] for i in range(count)])


def _numpy(tree):
    return jax.tree.map(lambda x: np.asarray(x, np.float64), tree)


def _small_batch(key, obs_size: int = 3, action_size: int = 2, n: int = 6) -> Transition:
    k = jax.random.split(key, 4)
    return Transition(obs=jax.random.normal(k[0], (n, obs_size)),
                      action=jax.random.uniform(k[1], (n, action_size), minval=-1, maxval=1),
                      reward=jax.random.normal(k[2], (n,)), discount=jnp.array([1.0, 1.0, 0.0, 1.0, 0.5, 1.0]),
                      next_obs=jax.random.normal(k[3], (n, obs_size)))


def test_td3_critic_target_and_gradient_match_a_hand_computation():
    # SGD at learning rate 1: the update moves the critic by exactly minus its gradient.
    config = dataclasses.replace(td3.TD3Config(), actor_hidden=(4,), critic_hidden=(5,), gamma=0.9, target_noise=0.3,
                                 target_noise_clip=0.4, optimizer="sgd", critic_lr=1.0, critic_loss="mse")
    shift = lambda tree, by: jax.tree.map(lambda x: x + by, tree)  # noqa: E731  (targets apart from the networks)

    @jax.jit  # one program, not one per operation
    def start(key):
        state = td3.init(key, config, 3, 2)
        return state.replace(target_actor=shift(state.target_actor, 0.1), target_critic=shift(state.target_critic, -0.05))

    state = start(jax.random.PRNGKey(0))
    batch, key = jax.jit(_small_batch)(jax.random.PRNGKey(1)), jax.random.PRNGKey(2)

    b = _numpy(batch)
    eps = np.asarray(jax.random.normal(key, (6, 2)), np.float64)  # the smoothing draw update makes from its key
    next_pi = np.tanh(_mlp(_numpy(state.target_actor)["params"]["MLP_0"], b.next_obs))
    next_action = np.clip(next_pi + np.clip(0.3 * eps, -0.4, 0.4), -1.0, 1.0)
    next_q = np.min(_critics(_numpy(state.target_critic), b.next_obs, next_action), axis=0)
    target = b.reward + 0.9 * b.discount * next_q
    np.testing.assert_allclose(jax.jit(td3.critic_target)(state, batch, key), target, rtol=1e-5, atol=1e-5)

    q = _critics(_numpy(state.critic), b.obs, b.action)
    new, metrics, td_error = jax.jit(td3.update)(state, batch, key)
    np.testing.assert_allclose(td_error, target - q[0], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(metrics["critic_loss"], np.sum(np.mean(0.5 * (q - target) ** 2, axis=1)), rtol=1e-5)
    np.testing.assert_allclose(metrics["q"], np.mean(q[0]), rtol=1e-5, atol=1e-6)
    # d loss / d (last bias of critic i) = mean_j (Q_i(s_j, a_j) - target_j)
    bias = lambda s: np.asarray(s.critic["params"]["VmapMLP_0"]["Dense_1"]["bias"])[:, 0]  # noqa: E731
    np.testing.assert_allclose(bias(state) - bias(new), np.mean(q - target, axis=1), rtol=1e-4, atol=1e-6)
    (_, _), grads = jax.jit(td3.critic_gradient)(state, batch, key)  # the same gradient, read directly
    np.testing.assert_allclose(np.asarray(grads["params"]["VmapMLP_0"]["Dense_1"]["bias"])[:, 0],
                               np.mean(q - target, axis=1), rtol=1e-4, atol=1e-6)


def _sac_soft_value(state, next_obs: np.ndarray, key) -> np.ndarray:
    """min_i Q'_i(s', a') - alpha log pi(a'|s') in numpy, a' drawn from the actor with `key`."""
    out = _mlp(_numpy(state.actor)["params"]["MLP_0"], next_obs)
    mean, raw = out[:, :2], out[:, 2:]
    log_std = -5.0 + 0.5 * (2.0 + 5.0) * (np.tanh(raw) + 1.0)  # the actor's bounds, LOG_STD_MIN/MAX
    u = mean + np.exp(log_std) * np.asarray(jax.random.normal(key, mean.shape), np.float64)
    gaussian = np.sum(-0.5 * ((u - mean) / np.exp(log_std)) ** 2 - log_std - 0.5 * np.log(2 * np.pi), axis=1)
    logp = gaussian - np.sum(np.log(1.0 - np.tanh(u) ** 2), axis=1)
    next_q = np.min(_critics(_numpy(state.target_critic), next_obs, np.tanh(u)), axis=0)
    return next_q - float(np.exp(state.log_alpha)) * logp


def _small_sac(**overrides):
    config = dataclasses.replace(sac.SACConfig(), actor_hidden=(4,), critic_hidden=(5,), gamma=0.8, init_alpha=0.3,
                                 critic_loss="mse", **overrides)
    @jax.jit  # one program, not one per operation
    def start(key):
        state = sac.init(key, config, 3, 2)
        return state.replace(target_critic=jax.tree.map(lambda x: x * 1.5, state.target_critic))

    return start(jax.random.PRNGKey(3))


def test_sac_critic_target_matches_a_hand_computation():
    state = _small_sac()
    batch, key = jax.jit(_small_batch)(jax.random.PRNGKey(4)), jax.random.PRNGKey(5)
    b = _numpy(batch)

    def target_from(k):
        return b.reward + 0.8 * b.discount * _sac_soft_value(state, b.next_obs, k)

    np.testing.assert_allclose(jax.jit(sac.critic_target)(state, batch, key), target_from(key), rtol=1e-4, atol=1e-4)
    # update draws the next action with the first half of its key
    q = _critics(_numpy(state.critic), b.obs, b.action)
    _, metrics, td_error = jax.jit(sac.update)(state, batch, key)
    target = target_from(jax.random.split(key)[0])
    np.testing.assert_allclose(td_error, target - q[0], rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(metrics["critic_loss"], np.sum(np.mean(0.5 * (q - target) ** 2, axis=1)), rtol=1e-4)


def test_sac_n_step_target_has_the_entropy_bonus_at_the_bootstrap_step_only():
    """SAC's n-step target (docs/training.md): r0 + g r1 + g^2 r2 + g^3 (min Q'(s3, a') - alpha log pi(a'|s3)),
    with no entropy terms for the intermediate steps; after a termination, the rewards up to it alone."""
    from navjax.agents.offpolicy import Step, nstep_transition

    state = _small_sac(n_step=3)
    rng = np.random.default_rng(7)
    reward = rng.normal(size=(4, 3))
    ended = terminated = np.array([[0, 0, 0], [0, 1, 0], [0, 0, 0], [1, 0, 0]], np.float32)
    next_obs = rng.normal(size=(4, 3, 3)).astype(np.float32)
    zeros = np.zeros((4, 3), np.float32)
    window = Step(obs=jnp.asarray(rng.normal(size=(4, 3, 3)), jnp.float32), action=jnp.zeros((4, 3, 2)),
                  reward=jnp.asarray(reward, jnp.float32), terminated=jnp.asarray(terminated), ended=jnp.asarray(ended),
                  next_obs=jnp.asarray(next_obs), dropped=jnp.asarray(zeros))
    transition, valid = nstep_transition(window, 0.8)
    assert np.all(valid)
    key = jax.random.PRNGKey(11)
    bonus = _sac_soft_value(state, np.asarray(next_obs[:, 2], np.float64), key)
    g = 0.8
    hand = [reward[0, 0] + g * reward[0, 1] + g ** 2 * reward[0, 2] + g ** 3 * bonus[0],
            reward[1, 0] + g * reward[1, 1],  # terminated at its second step: no bootstrap
            reward[2, 0] + g * reward[2, 1] + g ** 2 * reward[2, 2] + g ** 3 * bonus[2],
            reward[3, 0]]
    np.testing.assert_allclose(jax.jit(sac.critic_target)(state, transition, key), hand, rtol=1e-4, atol=1e-4)
