"""Data parallelism over 2 devices: sharded gradients equal one-device ones, a 2-device TD3 run
learns with its worlds and replay really split, a 2-device PPO run keeps its worlds split and its
learner replicated, and a num_envs the devices do not divide fails with one line.

JAX fixes the device count when it starts and this pytest process has one CPU device, so every
check runs in a child Python under XLA_FLAGS=--xla_force_host_platform_device_count=2: this file
doubles as the child (`python tests/test_multidevice.py quick|training td3`), which prints one
`RESULT {json}` line that the tests below judge. Two children, each paying one interpreter start
and jax import: the TD3 learning run (optimised XLA, started first by a module fixture, killed if
still running at the end) and one for the rest (the gradients, the one-line errors of the library
and of the CLI, run as `python train/td3.py` would run, and PPO's short sharded run).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from learner_checks import error_lines, random_actions

ROOT = Path(__file__).resolve().parents[1]
DEVICES = 2
FLAG = f"--xla_force_host_platform_device_count={DEVICES}"
TRAINING_TESTS = {"td3": "test_two_device_td3_learns_with_worlds_and_replay_sharded"}

# tests/test_td3.py's learning config with 4 updates per step: 25.6k env steps, ~1.6k updates (held-out
# success 1.0 and 0.965 on one device for seeds 0 and 1, random 0.075), in two chunks.
TRAIN = dict(num_envs=64, total_steps=64 * 400, warmup_steps=3200, chunk_iterations=200, updates_per_step=4,
             batch_size=128, buffer_capacity=65536, actor_hidden=(64, 64), critic_hidden=(128, 128),
             normalize_obs=True, actor_lr=1e-3, critic_lr=1e-3, exploration_noise=0.2)
# PPO's layout check: two short chunks (PPO's learning is tests/test_ppo.py's; its sharded gradient
# is tests/test_multiprocess.py's).
TRAIN_PPO = dict(num_envs=32, unroll_length=8, total_steps=32 * 8 * 4 * 2, chunk_iterations=4, num_minibatches=4,
                 update_epochs=2, policy_hidden=(16, 16), value_hidden=(16, 16))


def _env(optimized: bool = False) -> dict:
    """The children's environment: 2 devices; XLA without most optimisations (about a third less
    compile time) except for the long TD3 learning run."""
    flags = [f for f in os.environ.get("XLA_FLAGS", "").split() if "force_host_platform_device_count" not in f]
    return {**os.environ, "XLA_FLAGS": " ".join(flags + [FLAG]), "JAX_PLATFORMS": "cpu",
            "JAX_DISABLE_MOST_OPTIMIZATIONS": "0" if optimized else "1"}


def _spawn(*check: str) -> subprocess.Popen:
    optimized = check == ("training", "td3")
    return subprocess.Popen([sys.executable, __file__, *check], cwd=ROOT, env=_env(optimized), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _result(proc: subprocess.Popen, timeout: float = 300) -> dict:
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise
    assert proc.returncode == 0, err[-4000:]
    lines = [line for line in out.splitlines() if line.startswith("RESULT ")]
    assert lines, out[-2000:] + err[-2000:]
    return json.loads(lines[-1][len("RESULT "):])


@pytest.fixture(scope="module", autouse=True)
def training_children(request):
    """The 2-device training children, started before the other tests for the training tests selected."""
    selected = {item.name for item in request.session.items}
    procs = {algo: _spawn("training", algo) for algo, test in TRAINING_TESTS.items() if test in selected}
    yield procs
    for proc in procs.values():
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


@pytest.fixture(scope="module")
def quick():
    """The gradients, the one-line errors and PPO's 2-device run, from one child."""
    return _result(_spawn("quick"), timeout=600)


@pytest.fixture(scope="module")
def gradients(quick):
    return quick


def test_sharded_batch_gives_the_one_device_td3_gradients(gradients):
    r = gradients["td3"]
    assert r["devices"] == DEVICES
    assert r["batch_shards"] == [[128, 44], [128, 44]]  # the batch really is split in two
    assert r["all_reduce"], "the sharded update compiled without an all-reduce"
    assert r["grads_replicated"]
    for name in ("critic", "actor"):
        assert r[f"{name}_grad_max"] > 1e-4, (name, r)  # a gradient that is not ~0 ...
        assert r[f"{name}_grad_diff"] <= 1e-6 * max(1.0, r[f"{name}_grad_max"]), (name, r)  # ... matches
    for name in ("critic_loss", "actor_loss"):
        assert abs(r[name][0] - r[name][1]) <= 1e-6 * max(1.0, abs(r[name][0])), (name, r)


def test_indivisible_num_envs_is_one_line_value_error(gradients):
    message = gradients["indivisible"]
    assert message["type"] == "ValueError", message
    assert "\n" not in message["text"] and "num-envs=3" in message["text"] and "2 devices" in message["text"], message


def test_cli_indivisible_num_envs_exits_2_with_one_line(quick):
    result = quick["cli"]  # `train/td3.py --num-envs 3 ...` run in the 2-device child (learner_checks.run_cli)
    lines = error_lines(result["stderr"])
    assert result["returncode"] == 2, result["stderr"]
    assert len(lines) == 1 and "num-envs=3" in lines[0] and "2 devices" in lines[0], result["stderr"]
    assert not result["run_dir_exists"]


def test_two_device_td3_learns_with_worlds_and_replay_sharded(training_children):
    r = _result(training_children["td3"], timeout=600)
    assert r["devices"] == DEVICES
    assert r["env_steps"] == 64 * 400  # every iteration ran (the state's own counter)
    assert r["learned_success"] >= r["random_success"] + 0.4, r
    # every non-empty world / replay leaf is split in two along its leading axis ...
    assert r["split_env_leaves"] > 10 and r["unsplit_env_leaves"] == [], r
    assert r["buffer_shards"] == [[1, TRAIN["buffer_capacity"] // DEVICES, 44]] * DEVICES, r
    assert r["unsplit_buffer_leaves"] == [], r
    # ... the learner is replicated, and the layout survives the compiled chunks (no recompiles)
    assert r["learner_replicated"] and r["layout_unchanged"] == [], r


def test_two_device_ppo_keeps_its_worlds_sharded(quick):
    r = quick["ppo"]
    assert r["devices"] == DEVICES
    assert r["env_steps"] == TRAIN_PPO["total_steps"]
    assert r["split_env_leaves"] > 10 and r["unsplit_env_leaves"] == [], r
    assert r["learner_replicated"] and r["layout_unchanged"] == [], r


# -- the children ----------------------------------------------------------------------------------


def _shard_shapes(x) -> list[list[int]]:
    return [list(s.data.shape) for s in sorted(x.addressable_shards, key=lambda s: s.device.id)]


def child_gradients() -> dict:
    """One TD3 update on one batch: on one device, and split over the 2-device mesh."""
    import jax
    import jax.numpy as jnp
    import numpy as np
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    import navjax
    from navjax.agents import td3
    from navjax.agents.replay import Transition

    mesh = Mesh(np.asarray(jax.devices()), ("data",))
    split, replicated = NamedSharding(mesh, PartitionSpec("data")), NamedSharding(mesh, PartitionSpec())
    obs_size, action_size, batch = 44, 2, 256
    k = jax.random.split(jax.random.PRNGKey(0), 7)
    data = Transition(obs=jax.random.normal(k[0], (batch, obs_size)),
                      action=jax.random.uniform(k[1], (batch, action_size), minval=-1, maxval=1),
                      reward=jax.random.normal(k[2], (batch,)),
                      discount=(jax.random.uniform(k[3], (batch,)) > 0.1).astype(jnp.float32),
                      next_obs=jax.random.normal(k[4], (batch, obs_size)))
    results = {}
    nets = dict(actor_hidden=(64, 64), critic_hidden=(64, 64))
    for name, config in (("td3", td3.TD3Config(**nets)),):
        state = jax.jit(lambda key, config=config: td3.init(key, config, obs_size, action_size))(k[5])

        def update(state, batch, key):  # TD3's first update, and the critic and actor gradients it steps on
            return (td3.update(state, batch, key)[1], td3.critic_gradient(state, batch, key)[1],
                    td3.actor_gradient(state, batch.obs)[1])

        update = jax.jit(update)
        one = update(*jax.device_put((state, data, k[6]), jax.devices()[0]))
        args = (jax.device_put(state, replicated), jax.device_put(data, split), jax.device_put(k[6], replicated))
        compiled = update.lower(*args).compile()
        two = compiled(*args)
        one, two = (one[1:], one[0]), (two[1:], two[0])  # ((critic grads, actor grads), metrics)
        grads = {"critic": (one[0][0], two[0][0]), "actor": (one[0][1], two[0][1])}
        r = {"devices": len(jax.devices()), "batch_shards": _shard_shapes(args[1].obs),
             "all_reduce": "all-reduce" in compiled.as_text(),
             "grads_replicated": all(x.sharding.is_fully_replicated for x in jax.tree.leaves(two[0][0]))}
        for part, (a, b) in grads.items():
            a, b = [[np.asarray(x) for x in jax.tree.leaves(t)] for t in (a, b)]
            r[f"{part}_grad_max"] = max(float(np.max(np.abs(x))) for x in a)
            r[f"{part}_grad_diff"] = max(float(np.max(np.abs(x - y))) for x, y in zip(a, b))
        for metric in ("critic_loss", "actor_loss"):
            r[metric] = [float(one[1][metric]), float(two[1][metric])]
        results[name] = r

    try:
        td3.make_agent(navjax.make_env("empty"), td3.TD3Config(num_envs=3))
        results["indivisible"] = {"type": None, "text": ""}
    except Exception as error:  # noqa: BLE001 - the test judges the type
        results["indivisible"] = {"type": type(error).__name__, "text": str(error)}
    return results


def child_training(algo: str) -> dict:
    """A short 2-device TD3 or PPO run on `empty`; held-out success of it and of a random policy; layouts."""
    import jax
    import jax.numpy as jnp

    import navjax
    from navjax.agents import ppo, td3
    from navjax.controllers import run_episodes
    from navjax.training.program import Program
    from navjax.world.layout import eval_keys

    env = navjax.make_env("empty")
    if algo == "td3":
        agent = td3.make_agent(env, td3.TD3Config(**TRAIN))
    else:
        agent = ppo.make_agent(env, ppo.PPOConfig(**TRAIN_PPO))
    program = Program(agent)
    state = program.init(0)
    layout = jax.tree.map(lambda x: x.sharding, state)
    for _ in range(agent.total_chunks):
        state, metrics = program.train_chunk(state)
    jax.block_until_ready(state)

    path = lambda p: jax.tree_util.keystr(p)  # noqa: E731
    env_leaves = [(path(p), x) for p, x in jax.tree_util.tree_leaves_with_path(state.env_state)
                  if x.ndim and x.size]
    split = lambda x: _shard_shapes(x) == [[x.shape[0] // 2, *x.shape[1:]]] * 2  # noqa: E731
    buffer = getattr(state, "buffer", None)
    buffer_leaves = [(path(p), x) for p, x in jax.tree_util.tree_leaves_with_path(buffer.data)] if buffer else []
    learner = state.learner if algo == "td3" else (state.params, state.opt_state)
    changed = [path(p) for (p, before), after in zip(jax.tree_util.tree_leaves_with_path(layout),
                                                     jax.tree.leaves(jax.tree.map(lambda x: x.sharding, state)))
               if before != after]

    @jax.jit
    def success(bundle, random, keys):
        # held-out worlds; one compile serves the learned and the uniformly random policy
        def policy(obs):
            return jnp.where(random, random_actions(obs), bundle.act(obs))

        return jnp.mean(run_episodes(env, policy, keys).info["outcome"] == navjax.Outcome.SUCCESS)

    keys = eval_keys(200, 0)
    item = program.policies(state)[0]
    per_iteration = agent.config.num_envs * getattr(agent.config, "unroll_length", 1)
    scores = {"learned_success": float(success(item, False, keys)),
              "random_success": float(success(item, True, keys))} if algo == "td3" else {}
    return {
        "devices": len(jax.devices()),
        "env_steps": int(state.iteration) * per_iteration,  # counted by the trained state itself
        "train_success_last_chunk": float(metrics["success"] / jnp.maximum(metrics["episodes"], 1)),
        **scores,
        "split_env_leaves": sum(split(x) for _, x in env_leaves),
        "unsplit_env_leaves": [name for name, x in env_leaves if not split(x)],
        "buffer_shards": _shard_shapes(buffer.data.obs) if buffer else [],
        "unsplit_buffer_leaves": [name for name, x in buffer_leaves
                                  if _shard_shapes(x) != [[1, *x.shape[1:]]] * 2],
        "learner_replicated": all(x.sharding.is_fully_replicated and len(x.sharding.device_set) == 2
                                  for x in jax.tree.leaves(learner)),
        "layout_unchanged": changed,
    }


def child_cli() -> dict:
    """`python train/td3.py --num-envs 3 ...` as the interpreter would run it, on the 2 devices."""
    import tempfile

    from learner_checks import run_cli

    run = Path(tempfile.mkdtemp(prefix="navjax-multidevice-")) / "run"
    result = run_cli("td3", "--num-envs", "3", "--run-dir", str(run), "--total-steps", "1000")
    return {"returncode": result.returncode, "stderr": result.stderr, "run_dir_exists": run.exists()}


def child_quick() -> dict:
    return {**child_gradients(), "ppo": child_training("ppo"), "cli": child_cli()}


if __name__ == "__main__":
    result = {"quick": child_quick, "training": child_training}[sys.argv[1]](*sys.argv[2:])
    print("RESULT " + json.dumps(result))
