"""Starting from another run (`--init-from`) and a second stage on MJX wheels (`finetune`).

- The parent is TD3's learning check: after 400 iterations on `empty` its held-out success beats
  random actions and an untrained start by more than 0.3.
- A run started from a trained parent's networks and normaliser scores what the parent scored on
  the same held-out worlds before it has updated once, far above a random start.
- The parent's networks must match: a run with other network sizes is refused in one line.
- A two-stage run (kinematic, then MJX `wheels`) continues the learner across the switch, keeps
  a policy validated on `wheels`, and reports held-out success on both dynamics.
"""

import dataclasses
import json

import numpy as np
import pytest
from learner_checks import metrics_rows, most_optimizations_disabled, random_success

import navjax
from navjax.agents import td3
from navjax.inference import load_policy
from navjax.training import RunError, train
from navjax.training.driver import load_parent

# TD3's learning run (tests/test_td3.py checks DDPG's with the same settings), held-out success about 1.0.
PARENT = td3.TD3Config(num_envs=64, total_steps=64 * 400, warmup_steps=3200, chunk_iterations=400,
                       updates_per_step=4, batch_size=128, buffer_capacity=65536, actor_hidden=(64, 64),
                       critic_hidden=(128, 128), normalize_obs=True, exploration_noise=0.2)
# A child on other worlds of the same task whose first chunk is all warm-up: no update yet. Its 320
# random-action steps move the carried observation statistics by about 1 % (1600 moved them 6 %:
# 0.905 held-out against the parent's 0.965).
CHILD = dataclasses.replace(PARENT, num_envs=32, total_steps=32 * 10, chunk_iterations=10, warmup_steps=320)


@pytest.fixture
def unoptimized():
    """The tests' own short runs compile without most of XLA's optimisations (about a third less
    compile time, the MJX chunk's most of all); the parent's long run keeps them."""
    with most_optimizations_disabled():
        yield


@pytest.fixture(scope="module")
def parent(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("parent")
    env = navjax.make_env("empty")
    summary = train(td3.make_agent(env, PARENT), seed=0, run_dir=run_dir, eval_episodes=200, progress=False)
    return run_dir, summary, env


def test_init_from_starts_at_the_parents_level(parent, unoptimized):
    run_dir, parent_summary, env = parent
    learned = load_parent(td3.make_agent(env, PARENT), run_dir)
    child = CHILD  # one chunk, all warm-up
    summary = train(td3.make_agent(env, child), seed=5, init_from=learned, eval_episodes=200, progress=False)
    # (Not exactly equal: the running observation statistics go on updating during warm-up.)
    assert summary["success_rate"] == pytest.approx(parent_summary["success_rate"], abs=0.05)
    fresh = train(td3.make_agent(env, child), seed=5, eval_episodes=200, progress=False)
    assert parent_summary["success_rate"] > max(fresh["success_rate"], random_success(env)) + 0.3


def test_init_from_other_network_sizes_is_refused(parent, unoptimized):
    run_dir, _, env = parent
    learned = load_parent(td3.make_agent(env, PARENT), run_dir)
    other = dataclasses.replace(PARENT, critic_hidden=(64, 64), total_steps=64 * 10, chunk_iterations=10)
    with pytest.raises(RunError, match="--init-from: its networks do not match") as error:
        train(td3.make_agent(env, other), init_from=learned, eval_episodes=0, progress=False)
    assert "\n" not in str(error.value)


def test_kinematic_then_wheels_stage(tmp_path, parent, unoptimized):
    _, _, kinematic = parent
    # CHILD's chunk (compiled for the test above): two kinematic chunks, the first all warm-up, then one on wheels
    config = dataclasses.replace(CHILD, total_steps=CHILD.total_steps * 2)
    wheels = navjax.make_env("empty", dynamics="wheels")
    second = td3.make_agent(wheels, CHILD)
    summary = train(td3.make_agent(kinematic, config), seed=1, run_dir=tmp_path, eval_episodes=16,
                    validation_episodes=16, finetune=second, eval_dynamics=("kinematic", "wheels"), progress=False)
    rows = metrics_rows(tmp_path)
    assert [int(float(r["env_steps"])) for r in rows] == [320, 640, 960]
    # The learner went on updating across the switch: the replay had passed warm-up already.
    assert all(np.isfinite(float(r["critic_loss"])) for r in rows[1:]), rows
    assert summary["dynamics"] == "wheels"
    assert set(summary["by_dynamics"]) == {"wheels", "kinematic"}
    assert summary["policy_env_steps"] == 960  # the one validation of the wheels stage
    saved = json.loads((tmp_path / "eval.json").read_text())
    assert saved["by_dynamics"]["kinematic"]["dynamics"] == "kinematic"
    assert load_policy(tmp_path).meta["stage"] == "wheels"
    # timeline.json: the run's phases in order, one `train` span per chunk, tagged with their stage.
    timeline = json.loads((tmp_path / "timeline.json").read_text())
    spans = timeline["spans"]
    assert [(s["phase"], s["stage"]) for s in spans if s["phase"] != "validate"] == [
        ("setup", "kinematic"), ("train", "kinematic"), ("train", "kinematic"), ("switch", "wheels"),
        ("train", "wheels"), ("checkpoint", "wheels"), ("evaluate", "wheels")]
    assert all(a["end"] <= b["start"] + 1e-3 for a, b in zip(spans, spans[1:]))  # one after the other
    assert all(s["end"] >= s["start"] for s in spans)
    assert timeline["seconds"]["wheels/evaluate"] == pytest.approx(spans[-1]["end"] - spans[-1]["start"], abs=2e-3)
