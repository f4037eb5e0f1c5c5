"""TD3 / DDPG: learning, determinism, checkpoint round trip, exact resume, CLI errors."""

import csv
import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import navjax
from navjax import checkpoint as ckpt
from navjax.agents import ddpg, offpolicy, td3
from navjax.controllers import run_episodes
from navjax.evaluate import evaluate_policy
from navjax.world.layout import eval_keys

ROOT = Path(__file__).resolve().parents[1]

SMALL = td3.TD3Config(num_envs=32, total_steps=32 * 40 * 4, warmup_steps=640, chunk_iterations=40,
                      batch_size=64, buffer_capacity=8192, actor_hidden=(32, 32), critic_hidden=(32, 32))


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
    env = navjax.make_env("empty")
    full, part = tmp_path / "full", tmp_path / "part"
    td3.train(env, SMALL, seed=3, run_dir=full, eval_episodes=0, progress=False)
    half = dataclasses.replace(SMALL, total_steps=SMALL.total_steps // 2)
    td3.train(env, half, seed=3, run_dir=part, eval_episodes=0, progress=False)
    _same_rows(_rows(full)[:2], _rows(part))  # same seed, same numbers
    td3.train(env, SMALL, seed=3, run_dir=part, resume=True, eval_episodes=0, progress=False)
    _same_rows(_rows(full), _rows(part))  # the resumed run continues exactly
    assert len(_rows(part)) == 4


def test_checkpoint_round_trip_gives_identical_actions(tmp_path):
    env = navjax.make_env("empty")
    algorithm, vec = offpolicy.make_algorithm("td3", env, SMALL, td3.make_learner)
    state = algorithm.init(jax.random.PRNGKey(0))
    state, _ = algorithm.run_chunk(state)
    mngr = ckpt.manager(tmp_path)
    policy = algorithm.policy(state)
    ckpt.save(mngr, 1, state, policy, {"algorithm": "td3"})
    step, restored, _ = ckpt.restore_training(mngr, algorithm.init(jax.random.PRNGKey(1)), None)
    assert step == 1
    for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(restored)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    obs = state.env_state.obs
    np.testing.assert_array_equal(algorithm.act(policy, obs), algorithm.act(algorithm.policy(restored), obs))
    again = ckpt.restore_policy(tmp_path, policy)
    np.testing.assert_array_equal(algorithm.act(policy, obs), algorithm.act(again, obs))


def _random_success(env, episodes=200):
    def policy(obs, key):
        return jax.random.uniform(key, (obs.shape[0], 2), minval=-1, maxval=1)

    final = run_episodes(env, policy, eval_keys(episodes, 0))
    return float(jnp.mean(final.info["outcome"] == navjax.Outcome.SUCCESS))


@pytest.mark.parametrize("module", [td3, ddpg])
def test_short_training_beats_random_policy(module):
    env = navjax.make_env("empty")
    base = module.DDPGConfig() if module is ddpg else module.TD3Config()
    config = dataclasses.replace(base, num_envs=64, total_steps=64 * 1600, warmup_steps=3200, chunk_iterations=400,
                                 updates_per_step=4, batch_size=128, buffer_capacity=65536, actor_hidden=(64, 64),
                                 critic_hidden=(128, 128), normalize_obs=True, actor_lr=1e-3, critic_lr=1e-3,
                                 exploration_noise=0.2)
    summary = module.train(env, config, seed=0, run_dir=None, eval_episodes=200, progress=False)
    random = _random_success(env)
    assert summary["success_rate"] >= random + 0.3, (summary["success_rate"], random)


def _cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "train/td3.py", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)


@pytest.mark.parametrize("args, needle", [
    (["--num-envs", "0"], "--num-envs=0"),
    (["--scenario", "moon"], "unknown scenario 'moon'"),
    (["--observation", "eyes"], "unknown observation preset 'eyes'"),
])
def test_bad_flags_fail_with_one_line(tmp_path, args, needle):
    result = _cli(*args, "--run-dir", str(tmp_path / "run"), "--total-steps", "1000")
    assert result.returncode == 2
    lines = [l for l in result.stderr.strip().splitlines() if not l.startswith("Failed to import")]
    assert len(lines) == 1 and needle in lines[0], result.stderr
    assert not (tmp_path / "run" / "checkpoints").exists()


def test_run_dir_of_another_algorithm_is_refused(tmp_path):
    env = navjax.make_env("empty")
    run = tmp_path / "run"
    shared = {f.name: getattr(SMALL, f.name) for f in dataclasses.fields(offpolicy.OffPolicyConfig)}
    ddpg.train(env, dataclasses.replace(ddpg.DDPGConfig(), **{**shared, "total_steps": 32 * 40}),
               run_dir=run, eval_episodes=0, progress=False)
    before = sorted(p.name for p in (run / "checkpoints").iterdir())
    for extra in ([], ["--resume"]):
        result = _cli("--run-dir", str(run), "--scenario", "empty", *extra)
        assert result.returncode == 2
        assert "holds a 'ddpg' run, not 'td3'" in result.stderr.strip().splitlines()[-1]
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == before


def test_trains_on_any_brax_env(tmp_path):
    """A brax env that is not navjax's: batched by BraxVecEnv, logged and checkpointed the same way."""
    from brax import envs as brax_envs

    from navjax.wrappers import BraxVecEnv

    env = BraxVecEnv(brax_envs.get_environment("fast"), SMALL.num_envs, episode_length=50)
    summary = td3.train(env, SMALL, seed=0, run_dir=tmp_path / "run", eval_episodes=10, progress=False)
    assert summary == {}  # no held-out worlds outside navjax
    rows = _rows(tmp_path / "run")
    assert len(rows) == 4 and all(np.isfinite(float(r["critic_loss"])) for r in rows[1:])
    assert any(float(r["episodes"]) > 0 for r in rows)  # episodes ended and were reset
    _, meta = ckpt.read_meta(tmp_path / "run")
    assert meta["algorithm"] == "td3" and meta["observation_size"] == env.observation_size
