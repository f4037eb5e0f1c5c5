"""SAC: the squashed log-density against samples, learning, exact resume, checkpoints, CLI, brax envs."""

import csv
import dataclasses
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from brax import envs as brax_envs

import navjax
from navjax import checkpoint as ckpt
from navjax.agents import distributions as dist
from navjax.agents import offpolicy, sac
from navjax.agents.networks import TanhGaussianActor
from navjax.controllers import run_episodes
from navjax.wrappers import BraxVecEnv
from navjax.world.layout import eval_keys

ROOT = Path(__file__).resolve().parents[1]

SMALL = sac.SACConfig(num_envs=32, total_steps=32 * 40 * 4, warmup_steps=640, chunk_iterations=40, batch_size=64,
                      buffer_capacity=8192, actor_hidden=(32, 32), critic_hidden=(32, 32))


def test_log_prob_matches_a_finite_sample_estimate_of_the_squashed_density():
    # 1-D: the fraction of samples tanh(u) falling in a small bin, over its width, is the density.
    mean, log_std = jnp.array([0.4]), jnp.array([math.log(0.8)])
    n, half = 4_000_000, 0.01
    actions, logp, u = dist.sample(jax.random.PRNGKey(0), jnp.broadcast_to(mean, (n, 1)),
                                   jnp.broadcast_to(log_std, (n, 1)))
    np.testing.assert_allclose(logp, dist.log_prob(u, mean, log_std), rtol=1e-5, atol=1e-5)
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


def _rows(run_dir: Path) -> list[dict]:
    with (run_dir / "metrics.csv").open() as f:
        return list(csv.DictReader(f))


def _same_rows(a: list[dict], b: list[dict]) -> None:
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        for key in ra:
            if key not in ("wall_time", "steps_per_second"):
                assert ra[key] == rb[key], (key, ra[key], rb[key])


def test_resume_reproduces_uninterrupted_run_and_seed_is_deterministic(tmp_path):
    # Interrupted = the same full-length run cut back to its mid-run checkpoint: the learning-rate
    # schedule depends on total_steps, so a shorter run would not be the same run.
    env = navjax.make_env("empty")
    full, part = tmp_path / "full", tmp_path / "part"
    half = SMALL.total_steps // 2
    sac.train(env, SMALL, seed=3, run_dir=full, eval_episodes=0, progress=False)
    sac.train(env, SMALL, seed=3, run_dir=part, eval_episodes=0, progress=False, checkpoint_every=half)
    _same_rows(_rows(full), _rows(part))  # same seed, same numbers (checkpointing changes nothing)
    steps = sorted(int(p.name) for p in (part / "checkpoints").iterdir() if p.name.isdigit())
    assert steps == [half, SMALL.total_steps]
    shutil.rmtree(part / "checkpoints" / str(SMALL.total_steps))  # as if stopped at half-time
    sac.train(env, SMALL, seed=3, run_dir=part, resume=True, eval_episodes=0, progress=False)
    _same_rows(_rows(full), _rows(part))  # the resumed run continues exactly (replay buffer included)
    assert len(_rows(part)) == 4
    assert {"alpha", "entropy", "critic_loss"} <= set(_rows(part)[0])


def test_checkpoint_round_trip_gives_identical_actions(tmp_path):
    env = navjax.make_env("empty")
    algorithm, vec = offpolicy.make_algorithm("sac", env, SMALL, sac.make_learner)
    assert algorithm.network == {"kind": "tanh_gaussian_mlp", "hidden": [32, 32], "normalize_obs": True}
    state = algorithm.init(jax.random.PRNGKey(0))
    state, _ = algorithm.run_chunk(state)
    mngr = ckpt.manager(tmp_path)
    policy = algorithm.policy(state)
    ckpt.save(mngr, 1, state, policy, {"algorithm": "sac", "network": algorithm.network,
                                        "observation_size": env.observation_size, "action_size": env.action_size})
    step, restored, _ = ckpt.restore_training(mngr, algorithm.init(jax.random.PRNGKey(1)), None)
    assert step == 1
    for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(restored)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    obs = state.env_state.obs
    actions = algorithm.act(policy, obs)
    np.testing.assert_array_equal(actions, algorithm.act(algorithm.policy(restored), obs))
    again = ckpt.restore_policy(tmp_path, policy)
    np.testing.assert_array_equal(actions, algorithm.act(again, obs))
    from navjax.inference import load_policy

    # The evaluator's loader rebuilds the same deterministic policy, tanh(mean), from the meta.
    np.testing.assert_allclose(load_policy(tmp_path)(obs), actions, atol=1e-6)


def _random_success(env, episodes=200):
    def policy(obs, key):
        return jax.random.uniform(key, (obs.shape[0], 2), minval=-1, maxval=1)

    final = run_episodes(env, policy, eval_keys(episodes, 0))
    return float(jnp.mean(final.info["outcome"] == navjax.Outcome.SUCCESS))


def test_short_training_beats_random_policy():
    env = navjax.make_env("empty")
    # SAC needs more gradient steps than TD3's test gives it (alpha starts at 0.1 and takes ~2k
    # updates to come down): two updates of 256 per step of 64 worlds.
    config = dataclasses.replace(sac.SACConfig(), num_envs=64, total_steps=64 * 2400, warmup_steps=3200,
                                 chunk_iterations=800, batch_size=256, updates_per_step=2, buffer_capacity=65536,
                                 actor_hidden=(64, 64), critic_hidden=(128, 128))
    summary = sac.train(env, config, seed=0, run_dir=None, eval_episodes=200, progress=False)
    random = _random_success(env)
    assert summary["success_rate"] >= random + 0.4, (summary["success_rate"], random)


def test_trains_on_any_brax_env(tmp_path):
    """A brax env that is not navjax's: batched by BraxVecEnv, logged and checkpointed the same way."""
    env = BraxVecEnv(brax_envs.get_environment("fast"), SMALL.num_envs, episode_length=50)
    summary = sac.train(env, SMALL, seed=0, run_dir=tmp_path / "run", eval_episodes=10, progress=False)
    assert summary == {}  # no held-out worlds outside navjax
    rows = _rows(tmp_path / "run")
    assert len(rows) == 4 and all(np.isfinite(float(r["critic_loss"])) for r in rows[1:])
    assert any(float(r["episodes"]) > 0 for r in rows)  # episodes ended (time-outs) and were reset
    _, meta = ckpt.read_meta(tmp_path / "run")
    assert meta["algorithm"] == "sac" and meta["observation_size"] == env.observation_size


def test_cli_writes_run_dir(tmp_path):
    run = tmp_path / "run"
    result = subprocess.run(
        [sys.executable, "train/sac.py", "--run-dir", str(run), "--scenario", "empty", "--num-envs", "32",
         "--total-steps", str(32 * 40 * 2), "--warmup-steps", "640", "--chunk-iterations", "40",
         "--batch-size", "64", "--buffer-capacity", "8192", "--actor-hidden", "16", "16", "--critic-hidden",
         "16", "16", "--eval-episodes", "20", "--no-progress"],
        cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    assert len(_rows(run)) == 2
    assert json.loads((run / "eval.json").read_text())["episodes"] == 20
    assert (run / "tensorboard").is_dir() and any((run / "tensorboard").iterdir())
    _, meta = ckpt.read_meta(run)
    assert meta["algorithm"] == "sac" and meta["network"]["kind"] == "tanh_gaussian_mlp"
