"""`--seeds K`: K independent learners in one program, per-seed logs, checkpoints, resume and the
held-out summary with its across-seed interval (PPO's K seeds from the CLI: tests/test_ppo.py)."""

from __future__ import annotations

import dataclasses
import json

import jax
import numpy as np
import pytest
from learner_checks import assert_same_rows, metrics_rows

import navjax
from navjax.agents import td3
from navjax.inference import load_policy
from navjax.training import train
from navjax.training.program import Program
from navjax.training.summary import mean_interval

# Compiled without most of XLA's optimisations (conftest), as in test_td3.py and test_offpolicy.py,
# whose programs of SMALL these tests share.
pytestmark = pytest.mark.usefixtures("fast_compiles")

SMALL = td3.TD3Config(num_envs=32, total_steps=32 * 40 * 4, warmup_steps=640, chunk_iterations=40,
                      batch_size=64, buffer_capacity=8192, actor_hidden=(32, 32), critic_hidden=(32, 32))


def test_seeds_are_independent_learners_with_their_own_worlds():
    # (2 seeds and SMALL, as the K-seed run below: one compiled program serves both tests)
    program = Program(td3.make_agent(navjax.make_env("empty"), SMALL), seeds=2)
    state = program.init(5)
    goals = np.asarray(state.env_state.pipeline_state.goal)  # (2 seeds, 32 worlds, 2)
    assert goals.shape == (2, 32, 2)
    assert not np.allclose(goals[0], goals[1])
    state, metrics = program.train_chunk(state)
    losses = np.asarray(metrics["critic_loss"])
    assert losses.shape == (2,) and len(set(np.round(losses, 6))) == 2
    params = [np.concatenate([np.ravel(x) for x in jax.tree.leaves(b.params)]) for b in program.policies(state)]
    assert not np.allclose(params[0], params[1])
    # Seed i of a K-seed run starts exactly where a single run with seed 5 + i starts.
    single = Program(td3.make_agent(navjax.make_env("empty"), SMALL)).init(6)
    np.testing.assert_array_equal(np.asarray(single.env_state.pipeline_state.goal), goals[1])


def test_mean_interval_is_the_student_t_interval():
    mean, low, high = mean_interval([0.9, 0.95, 0.97, 0.92])
    x = np.array([0.9, 0.95, 0.97, 0.92])
    half = 3.182446305284263 * x.std(ddof=1) / 2  # t(0.975, 3 dof)
    assert mean == pytest.approx(x.mean()) and low == pytest.approx(x.mean() - half)
    assert high == pytest.approx(x.mean() + half)
    assert np.isnan(mean_interval([0.9])[1])


def test_k_seed_run_logs_checkpoints_resumes_and_reports_every_seed(tmp_path):
    env = navjax.make_env("empty")
    options = dict(seed=2, seeds=2, eval_episodes=40, validation_episodes=20, progress=False)
    full = train(td3.make_agent(env, SMALL), run_dir=tmp_path / "full", **options)
    rows = metrics_rows(tmp_path / "full")
    assert [int(r["seed"]) for r in rows] == [2, 3] * 4
    # eval.json: each seed's held-out result and their mean with a 95 % interval
    saved = json.loads((tmp_path / "full" / "eval.json").read_text())
    assert saved["seeds"] == [2, 3] and len(saved["per_seed"]) == 2
    rates = [s["success_rate"] for s in saved["per_seed"]]
    assert saved["success_rate"] == pytest.approx(np.mean(rates))
    low, high = saved["success_rate_ci95"]
    assert 0.0 <= low <= saved["success_rate"] <= high <= 1.0  # a rate's interval stays inside [0, 1]
    for s in saved["per_seed"]:  # each seed kept its own best validated policy
        seed_rows = [r for r in rows if int(r["seed"]) == s["seed"]]
        assert s["validation_success"] == max(float(r["validation_success"]) for r in seed_rows)
    # inference loads either seed's policy
    obs = np.random.default_rng(0).uniform(0, 1, (8, 44)).astype(np.float32)
    a0, a1 = (np.asarray(load_policy(tmp_path / "full", seed=i)(obs)) for i in (0, 1))
    assert not np.allclose(a0, a1)
    with pytest.raises(ValueError, match="seed=2; this run holds 2 seed"):
        load_policy(tmp_path / "full", seed=2)
    # an interrupted K-seed run resumes to the same numbers
    part = tmp_path / "part"
    half = dataclasses.replace(SMALL, total_steps=SMALL.total_steps // 2)
    train(td3.make_agent(env, half), run_dir=part, **{**options, "eval_episodes": 0})
    resumed = train(td3.make_agent(env, SMALL), run_dir=part, resume=True, **options)
    assert_same_rows(rows, metrics_rows(part))
    untimed = lambda summary: json.dumps([{k: v for k, v in s.items()  # noqa: E731  (NaN-safe comparison)
                                           if not k.endswith(("_seconds", "_ms"))} for s in summary["per_seed"]])
    assert untimed(resumed) == untimed(full)
