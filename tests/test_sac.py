"""SAC: the squashed log-density against samples, learning, exact resume, checkpoints, CLI, brax envs."""

import dataclasses
import json
import math
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from learner_checks import (assert_same_rows, check_beats_random, check_checkpoint_round_trip,
                            check_trains_on_brax_env, metrics_rows, run_cli, trainer)

import navjax
from navjax import checkpoint as ckpt
from navjax.agents import distributions as dist
from navjax.agents import sac
from navjax.agents.networks import TanhGaussianActor

# Compiled without most of XLA's optimisations (conftest); the learning test turns them back on.
pytestmark = pytest.mark.usefixtures("fast_compiles")

SMALL = sac.SACConfig(num_envs=32, total_steps=32 * 40 * 4, warmup_steps=640, chunk_iterations=40, batch_size=64,
                      buffer_capacity=8192, actor_hidden=(32, 32), critic_hidden=(32, 32))


def test_log_prob_matches_a_finite_sample_estimate_of_the_squashed_density():
    # 1-D: the fraction of samples tanh(u) falling in a small bin, over its width, is the density.
    mean, log_std = jnp.array([0.4]), jnp.array([math.log(0.8)])
    n, half = 4_000_000, 0.01
    actions, logp, u = dist.sample(jax.random.PRNGKey(0), jnp.broadcast_to(mean, (n, 1)),
                                   jnp.broadcast_to(log_std, (n, 1)))
    # The sample's log-density against the closed form in float64: Gaussian at u minus log(1 - tanh(u)^2).
    u64 = np.asarray(u[:1000, 0], np.float64)
    closed = (-0.5 * ((u64 - 0.4) / 0.8) ** 2 - math.log(0.8) - 0.5 * math.log(2 * math.pi)
              - np.log1p(-np.tanh(u64) ** 2))
    np.testing.assert_allclose(np.asarray(logp[:1000]), closed, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(np.asarray(actions[:1000, 0]), np.tanh(u64), atol=1e-6)
    a = np.asarray(actions[:, 0])
    for centre in (-0.9, -0.5, 0.0, 0.3, 0.7, 0.95):
        estimate = np.mean(np.abs(a - centre) < half) / (2 * half)
        exact = float(jnp.exp(dist.log_prob(jnp.arctanh(jnp.array([centre])), mean, log_std)))
        assert abs(estimate - exact) < 0.03 * exact + 0.01, (centre, estimate, exact)
    # 2-D: the log-density sums over action dimensions (a box around a point of the square).
    mean2, log_std2 = jnp.array([0.2, -0.6]), jnp.array([math.log(0.5), math.log(1.2)])
    actions2, _, _ = dist.sample(jax.random.PRNGKey(1), jnp.broadcast_to(mean2, (n, 2)),
                                 jnp.broadcast_to(log_std2, (n, 2)))
    a2 = np.asarray(actions2)
    for centre in ((0.1, -0.4), (0.5, -0.8), (-0.3, 0.2)):
        inside = np.all(np.abs(a2 - np.array(centre)) < 0.03, axis=1)
        estimate = inside.mean() / 0.06**2
        exact = float(jnp.exp(dist.log_prob(jnp.arctanh(jnp.array(centre)), mean2, log_std2)))
        assert abs(estimate - exact) < 0.06 * exact, (centre, estimate, exact)


def test_log_prob_is_stable_where_tanh_saturates():
    u = jnp.array([[-40.0, 25.0], [12.0, -9.5], [0.0, 1e-3]])
    mean, log_std = jnp.zeros(2), jnp.zeros(2)
    logp = np.asarray(dist.log_prob(u, mean, log_std))
    assert np.all(np.isfinite(logp))
    u64 = np.asarray(u, np.float64)
    # log(1 - tanh^2 u) = log(4) - 2|u| - 2 log(1 + exp(-2|u|)), exact in float64.
    log_det = np.sum(math.log(4.0) - 2 * np.abs(u64) - 2 * np.log1p(np.exp(-2 * np.abs(u64))), axis=1)
    gauss = np.sum(-0.5 * u64**2 - 0.5 * math.log(2 * math.pi), axis=1)
    np.testing.assert_allclose(logp, gauss - log_det, rtol=1e-5)
    grads = jax.grad(lambda x: jnp.sum(dist.log_prob(x, mean, log_std)))(u)
    assert np.all(np.isfinite(np.asarray(grads)))


def test_actor_log_std_is_bounded_and_params_are_an_mlp():
    actor = TanhGaussianActor(hidden=(8,), action_size=2)
    params = actor.init(jax.random.PRNGKey(0), jnp.zeros((1, 5)))
    assert list(params["params"]) == ["MLP_0"]
    assert params["params"]["MLP_0"]["Dense_1"]["kernel"].shape == (8, 4)
    big = jax.tree.map(lambda x: x * 1e4, params)
    mean, log_std = actor.apply(big, jax.random.normal(jax.random.PRNGKey(1), (64, 5)))
    assert mean.shape == log_std.shape == (64, 2)
    assert float(log_std.min()) >= actor.log_std_min and float(log_std.max()) <= actor.log_std_max


def test_resume_reproduces_uninterrupted_run_and_seed_is_deterministic(tmp_path):
    # Interrupted = the same full-length run cut back to its mid-run checkpoint: the learning-rate
    # schedule depends on total_steps, so a shorter run would not be the same run.
    env = navjax.make_env("empty")
    full, part = tmp_path / "full", tmp_path / "part"
    half = SMALL.total_steps // 2
    trainer(sac)(env, SMALL, seed=3, run_dir=full, eval_episodes=0, progress=False)
    trainer(sac)(env, SMALL, seed=3, run_dir=part, eval_episodes=0, progress=False, checkpoint_every=half)
    assert_same_rows(metrics_rows(full), metrics_rows(part))  # same seed, same numbers (checkpointing changes nothing)
    steps = sorted(int(p.name) for p in (part / "checkpoints").iterdir() if p.name.isdigit())
    assert steps == [half, SMALL.total_steps]
    shutil.rmtree(part / "checkpoints" / str(SMALL.total_steps))  # as if stopped at half-time
    trainer(sac)(env, SMALL, seed=3, run_dir=part, resume=True, eval_episodes=0, progress=False)
    # The resumed run continues exactly (replay buffer included).
    assert_same_rows(metrics_rows(full), metrics_rows(part))
    assert len(metrics_rows(part)) == 4
    assert {"alpha", "entropy", "critic_loss"} <= set(metrics_rows(part)[0])


def test_checkpoint_round_trip_gives_identical_actions(tmp_path):
    check_checkpoint_round_trip(sac.make_agent(navjax.make_env("empty"), SMALL), tmp_path)


def test_short_training_beats_random_policy():
    # SAC needs more gradient steps than TD3's test gives it (alpha starts at 0.1 and has to come
    # down first): two updates of 256 per step of 64 worlds. Held-out success after 800
    # iterations 1.0, 0.885 and 0.995 for seeds 0-2 (0.595, 0.285 and 0.44 after 400; random 0.075).
    config = dataclasses.replace(sac.SACConfig(), num_envs=64, total_steps=64 * 800, warmup_steps=3200,
                                 chunk_iterations=800, batch_size=256, updates_per_step=2, buffer_capacity=65536,
                                 actor_hidden=(64, 64), critic_hidden=(128, 128))
    check_beats_random(trainer(sac), config, margin=0.4)


def test_trains_on_any_brax_env(tmp_path):
    check_trains_on_brax_env(trainer(sac), SMALL, tmp_path / "run", "sac", "critic_loss")


def test_cli_writes_run_dir(tmp_path):
    # (SMALL's settings: the chunk compiled for the tests above serves the CLI run too)
    run = tmp_path / "run"
    result = run_cli(
        "sac", "--run-dir", str(run), "--scenario", "empty", "--num-envs", "32", "--total-steps", str(32 * 40 * 2),
        "--warmup-steps", "640", "--chunk-iterations", "40", "--batch-size", "64", "--buffer-capacity", "8192",
        "--actor-hidden", "32", "32", "--critic-hidden", "32", "32", "--eval-episodes", "20",
        "--validation-episodes", "20", "--eval-dynamics", "kinematic", "--no-progress")
    assert result.returncode == 0, result.stderr[-2000:]
    assert len(metrics_rows(run)) == 2
    assert json.loads((run / "eval.json").read_text())["episodes"] == 20
    assert (run / "tensorboard").is_dir() and any((run / "tensorboard").iterdir())
    _, meta = ckpt.read_meta(run)
    assert meta["algorithm"] == "sac" and meta["network"]["kind"] == "tanh_gaussian_mlp"
