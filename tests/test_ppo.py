"""PPO: GAE by hand, time-outs in the rollout, learning, exact resume, checkpoints, CLI, brax envs."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from learner_checks import (check_beats_random, check_checkpoint_round_trip, check_resume_is_exact,
                            check_trains_on_brax_env, error_lines, metrics_rows, run_cli, trainer)

import navjax
from navjax import checkpoint as ckpt
from navjax.agents import ppo
from navjax.inference import load_policy

# Compiled without most of XLA's optimisations (conftest); the learning test turns them back on.
pytestmark = pytest.mark.usefixtures("fast_compiles")

SMALL = ppo.PPOConfig(num_envs=32, unroll_length=8, total_steps=32 * 8 * 4 * 4, chunk_iterations=4,
                      num_minibatches=4, update_epochs=2, policy_hidden=(16, 16), value_hidden=(16, 16))


def test_gae_matches_hand_computed_example_with_termination_and_truncation():
    gamma, lam = 0.9, 0.5
    rewards = jnp.array([1.0, 2.0, 3.0, 4.0, 5.0])
    values = jnp.array([0.5, 1.0, 1.5, 2.0, 2.5])
    # V of the true next observation; at step 3 (a time-out) that is V(last_obs) = 7, not V(obs_4).
    next_values = jnp.array([1.0, 9.0, 2.0, 7.0, 3.0])
    terminations = jnp.array([0.0, 1.0, 0.0, 0.0, 0.0])  # step 1 ends its episode for real
    truncations = jnp.array([0.0, 0.0, 0.0, 1.0, 0.0])  # step 3 ends its episode by a time-out
    # By hand: deltas r + gamma (1 - term) V' - V
    d0 = 1 + 0.9 * 1.0 - 0.5  # 1.4
    d1 = 2 + 0.0 - 1.0  # 1.0: no bootstrap at the termination (the 9.0 is ignored)
    d2 = 3 + 0.9 * 2.0 - 1.5  # 3.3
    d3 = 4 + 0.9 * 7.0 - 2.0  # 8.3: bootstrap from V(last_obs) at the time-out
    d4 = 5 + 0.9 * 3.0 - 2.5  # 5.2: the rollout's end bootstraps from V(obs_5)
    a4 = d4
    a3 = d3  # the trace stops at the time-out: step 4 is another episode
    a2 = d2 + gamma * lam * a3  # 7.035
    a1 = d1  # and at the termination
    a0 = d0 + gamma * lam * a1  # 1.85
    expected = np.array([a0, a1, a2, a3, a4])
    advantages, returns = ppo.gae(rewards, values, next_values, terminations, truncations, gamma, lam)
    np.testing.assert_allclose(advantages, expected, rtol=1e-6)
    np.testing.assert_allclose(returns, expected + np.asarray(values), rtol=1e-6)
    np.testing.assert_allclose(expected, [1.85, 1.0, 7.035, 8.3, 5.2], rtol=1e-9)
    # Batched over worlds on the trailing axis: two identical columns give the same answer.
    stack = lambda x: jnp.stack([x, x], axis=1)  # noqa: E731
    batched, _ = ppo.gae(stack(rewards), stack(values), stack(next_values), stack(terminations),
                         stack(truncations), gamma, lam)
    np.testing.assert_allclose(batched[:, 1], expected, rtol=1e-6)


def test_rollout_marks_timeouts_and_keeps_the_true_last_observation():
    env = navjax.make_env("empty", time_limit=1.0)  # 5 steps per episode
    config = dataclasses.replace(SMALL, num_envs=8, unroll_length=12)
    agent = ppo.make_agent(env, config)
    state = jax.jit(agent.init)(jax.random.PRNGKey(0))
    rollout = jax.jit(ppo.rollout)
    _, data, episodes = rollout(state, jax.random.PRNGKey(1))
    ended = np.asarray(data.truncation + data.termination) > 0
    assert np.asarray(data.truncation).sum() > 0
    assert np.all(np.asarray(data.truncation) * np.asarray(data.termination) == 0)
    obs, next_obs = np.asarray(data.obs), np.asarray(data.next_obs)
    # Within an episode next_obs is the following observation; where one ended it is the final
    # observation of that episode, not the first one of the next.
    np.testing.assert_array_equal(next_obs[:-1][~ended[:-1]], obs[1:][~ended[:-1]])
    assert np.all(np.any(next_obs[:-1][ended[:-1]] != obs[1:][ended[:-1]], axis=-1))
    assert float(episodes["episodes"]) == ended.sum()


def test_resume_reproduces_uninterrupted_run_and_seed_is_deterministic(tmp_path):
    rows = check_resume_is_exact(trainer(ppo), SMALL, tmp_path)
    assert len(rows) == 4
    assert "policy_loss" in rows[0] and "approx_kl" in rows[0]


def test_checkpoint_round_trip_gives_identical_actions(tmp_path):
    agent = ppo.make_agent(navjax.make_env("empty"), SMALL)
    assert agent.replay is None
    check_checkpoint_round_trip(agent, tmp_path)


def test_short_training_beats_random_policy():
    config = dataclasses.replace(ppo.PPOConfig(), num_envs=256, total_steps=256 * 32 * 24, chunk_iterations=24)
    check_beats_random(trainer(ppo), config, margin=0.4)


def test_trains_on_any_brax_env(tmp_path):
    check_trains_on_brax_env(trainer(ppo), SMALL, tmp_path / "run", "ppo", "value_loss")


def test_cli_trains_several_seeds_writes_run_dir_and_refuses_bad_input(tmp_path):
    run = tmp_path / "run"
    # (SMALL's settings, as two seeds vmapped in one program)
    flags = ["--scenario", "empty", "--num-envs", "32", "--unroll-length", "8", "--num-minibatches", "4",
             "--update-epochs", "2", "--total-steps", str(32 * 8 * 4 * 2), "--chunk-iterations", "4",
             "--policy-hidden", "16", "16", "--value-hidden", "16", "16", "--eval-episodes", "20",
             "--validation-episodes", "20", "--eval-dynamics", "kinematic", "--no-progress"]
    result = run_cli("ppo", "--run-dir", str(run), "--seeds", "2", *flags)
    assert result.returncode == 0, result.stderr[-2000:]
    assert [int(r["seed"]) for r in metrics_rows(run)] == [0, 1] * 2
    summary = json.loads((run / "eval.json").read_text())
    assert summary["seeds"] == [0, 1] and summary["mean"]["success_rate"] == summary["success_rate"]
    assert [s["episodes"] for s in summary["per_seed"]] == [20, 20]
    per_seed = [s["success_rate"] for s in summary["per_seed"]]
    assert summary["success_rate"] == pytest.approx(np.mean(per_seed))
    assert all(abs(20 * rate - round(20 * rate)) < 1e-9 for rate in per_seed)  # successes out of 20 episodes
    obs = np.random.default_rng(0).uniform(0, 1, (8, 44)).astype(np.float32)
    a0, a1 = (np.asarray(load_policy(run, seed=i)(obs)) for i in (0, 1))
    assert not np.allclose(a0, a1)  # the vmapped seeds learned different policies
    assert (run / "tensorboard").is_dir() and any((run / "tensorboard").iterdir())
    assert json.loads((run / "config.json").read_text())["algorithm"] == "ppo"
    _, meta = ckpt.read_meta(run)
    assert meta["network"]["kind"] == "tanh_gaussian_mlp"
    again = run_cli("ppo", "--run-dir", str(run), *flags)  # a fresh run into a used dir is refused
    assert again.returncode == 2 and "already holds checkpoints" in again.stderr.strip().splitlines()[-1]
    for args, needle in ((["--num-envs", "24", "--unroll-length", "5", "--num-minibatches", "7"], "num-minibatches=7"),
                         (["--seeds", "0"], "--seeds=0")):
        bad = run_cli("ppo", "--run-dir", str(tmp_path / "bad"), *args, "--total-steps", "1000")
        lines = error_lines(bad.stderr)
        assert bad.returncode == 2 and len(lines) == 1 and needle in lines[0], bad.stderr
        assert not (tmp_path / "bad").exists()
