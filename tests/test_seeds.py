"""`--seeds K`: K independent learners in one program, per-seed logs, checkpoints, resume and the
held-out summary with its across-seed interval (PPO's K seeds from the CLI: tests/test_ppo.py)."""

from __future__ import annotations

import dataclasses
import json

import jax
import numpy as np
import optax
import pytest
from learner_checks import assert_same_rows, metrics_rows

import navjax
from navjax.agents import td3
from navjax.inference import load_policy
from navjax import checkpoint as ckpt
from navjax.evaluate import evaluate_policy
from navjax.training import RunError, train
from navjax.training.driver import load_parent, start_from_parent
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


OPTIONS = dict(seed=2, seeds=2, eval_episodes=40, validation_episodes=20, progress=False)


@pytest.fixture(scope="module")
def two_seeds(tmp_path_factory):
    """A 2-seed run of SMALL, validated after each of its 4 chunks: (run dir, summary)."""
    run_dir = tmp_path_factory.mktemp("two_seeds") / "full"
    return run_dir, train(td3.make_agent(navjax.make_env("empty"), SMALL), run_dir=run_dir, **OPTIONS)


def test_k_seed_run_logs_checkpoints_resumes_and_reports_every_seed(tmp_path, two_seeds):
    env = navjax.make_env("empty")
    options = OPTIONS
    run_dir, full = two_seeds
    rows = metrics_rows(run_dir)
    assert [int(r["seed"]) for r in rows] == [2, 3] * 4
    # eval.json: each seed's held-out result and their mean with a 95 % interval
    saved = json.loads((run_dir / "eval.json").read_text())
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
    a0, a1 = (np.asarray(load_policy(run_dir, seed=i)(obs)) for i in (0, 1))
    assert not np.allclose(a0, a1)
    with pytest.raises(ValueError, match="seed=2; this run holds 2 seed"):
        load_policy(run_dir, seed=2)
    # an interrupted K-seed run resumes to the same numbers
    part = tmp_path / "part"
    half = dataclasses.replace(SMALL, total_steps=SMALL.total_steps // 2)
    train(td3.make_agent(env, half), run_dir=part, **{**options, "eval_episodes": 0})
    resumed = train(td3.make_agent(env, SMALL), run_dir=part, resume=True, **options)
    assert_same_rows(rows, metrics_rows(part))
    untimed = lambda summary: json.dumps([{k: v for k, v in s.items()  # noqa: E731  (NaN-safe comparison)
                                           if not k.endswith(("_seconds", "_ms"))} for s in summary["per_seed"]])
    assert untimed(resumed) == untimed(full)


def parent_and_child(two_seeds, child_config=SMALL, seeds=2):
    run_dir, _ = two_seeds
    parent = load_parent(td3.make_agent(navjax.make_env("empty"), SMALL), run_dir, seeds=seeds)
    program = Program(td3.make_agent(navjax.make_env("empty"), child_config), seeds=seeds)
    return run_dir, parent, program, program.init(7)


def test_child_seed_k_starts_from_parent_seed_ks_kept_policy(two_seeds):
    run_dir, parent, program, fresh = parent_and_child(two_seeds)
    final, meta = ckpt.read_meta(run_dir)
    # In this (deterministic) run seed 0 kept an earlier policy than its last: kept and latest differ.
    assert min(meta["selected_env_steps"]) < final, meta["selected_env_steps"]
    child = program.place(start_from_parent(program.agent, fresh, parent, keep_optimiser=False))
    kept = [load_policy(run_dir, seed=k).bundle for k in (0, 1)]
    played = program.policies(child)
    for k in (0, 1):  # child seed k holds exactly parent seed k's kept policy, before any update
        for a, b in zip(jax.tree.leaves((played[k].params, played[k].normalizer)),
                        jax.tree.leaves((kept[k].params, kept[k].normalizer))):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    obs = np.random.default_rng(1).uniform(0, 1, (16, 44)).astype(np.float32)
    assert not np.allclose(played[0].act(obs), played[1].act(obs))
    # ... and scores what that policy scores on held-out worlds
    env = navjax.make_env("empty")
    options = dict(episodes=24, seed=0, spl=False, timing=False)
    scores = [evaluate_policy(env, bundle, **options)["success_rate"] for bundle in program.policies(child)]
    parent_scores = [evaluate_policy(env, load_policy(run_dir, seed=k), **options)["success_rate"] for k in (0, 1)]
    assert scores == parent_scores
    # The critics are the parent's latest (not the kept step's, which checkpoints do not hold).
    latest = load_parent(td3.make_agent(env, SMALL), run_dir, seeds=2).learned["learner"]["critic"]
    for a, b in zip(jax.tree.leaves(child.learner.critic), jax.tree.leaves(latest)):
        np.testing.assert_array_equal(np.asarray(a), b)


def schedule_counts(opt_state) -> list[int]:
    """The step counts in an optax state (Adam's and the learning-rate schedule's)."""
    return [int(np.max(c)) for _, c in optax.tree_utils.tree_get_all_with_path(opt_state, "count")]


def test_child_learning_rate_starts_at_its_schedules_start(two_seeds):
    decaying = dataclasses.replace(SMALL, lr_final_fraction=0.1)
    _, parent, program, fresh = parent_and_child(two_seeds, decaying, seeds=1)
    assert min(schedule_counts(parent.learned["learner"]["critic_opt"])) > 0  # the parent has updated
    child = start_from_parent(program.agent, fresh, parent, keep_optimiser=False)
    counts = schedule_counts(child.learner.critic_opt) + schedule_counts(child.learner.actor_opt)
    assert counts and set(counts) == {0} and int(child.learner.updates) == 0
    schedule = optax.linear_schedule(decaying.critic_lr, decaying.critic_lr * 0.1, decaying.total_updates)
    assert float(schedule(counts[-1])) == pytest.approx(decaying.critic_lr)
    # A parent whose constant-rate optimiser cannot continue this schedule is refused with --keep-optimiser,
    with pytest.raises(RunError, match="--keep-optimiser: its networks or optimiser states do not match") as error:
        start_from_parent(program.agent, fresh, parent, keep_optimiser=True)
    assert "\n" not in str(error.value)
    # and with a matching one it goes on from the parent's counts.
    _, parent, program, fresh = parent_and_child(two_seeds, SMALL, seeds=1)
    kept = start_from_parent(program.agent, fresh, parent, keep_optimiser=True)
    assert schedule_counts(kept.learner.critic_opt) == schedule_counts(parent.learned["learner"]["critic_opt"])
    assert int(kept.learner.updates) == int(parent.learned["learner"]["updates"]) > 0


def test_child_with_more_seeds_than_its_parent_is_refused(two_seeds):
    run_dir, _ = two_seeds
    with pytest.raises(RunError, match="trained 2 seed.*--seeds 3.*use --seeds <= 2") as error:
        load_parent(td3.make_agent(navjax.make_env("empty"), SMALL), run_dir, seeds=3)
    assert "\n" not in str(error.value)
