"""Multi-process data parallelism on JAX's own distributed runtime: 2 processes on localhost, one CPU
device each, joined by `jax.distributed.initialize` and gloo CPU collectives, train TD3 with its
worlds and replay split across the processes (PPO's gradients are checked across them too; its
sharded training is tested on two devices in tests/test_multidevice.py).

Checked: the gradients of a TD3 update and of a PPO minibatch with the batch split across the two
processes equal the single-device gradients of the whole batch; the two processes end with
identical parameters; and those equal a single process running the same 2-device layout (one
process with two forced host devices), so the learner cannot tell the processes apart.

This file doubles as the child (`python tests/test_multiprocess.py worker ID PORT OUT` or
`... reference OUT`): each writes `OUT/<name>.npz`, which the test judges.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PROCESSES = 2
TD3 = dict(num_envs=8, total_steps=8 * 10 * 2, warmup_steps=32, chunk_iterations=10, batch_size=16,
           buffer_capacity=512, actor_hidden=(16,), critic_hidden=(16,), normalize_obs=True)
PPO = dict(num_envs=8, unroll_length=4, total_steps=8 * 4 * 2 * 2, chunk_iterations=2, num_minibatches=2,
           update_epochs=1, policy_hidden=(16,), value_hidden=(16,))


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _child_env(devices: int) -> dict:
    env = {k: v for k, v in os.environ.items() if k.lower() not in ("http_proxy", "https_proxy", "all_proxy")}
    flags = [f for f in env.get("XLA_FLAGS", "").split() if "force_host_platform_device_count" not in f]
    # XLA without most optimisations: the children compile small programs and run them briefly
    env.update(XLA_FLAGS=" ".join(flags + [f"--xla_force_host_platform_device_count={devices}"]),
               JAX_PLATFORMS="cpu", PYTHONUNBUFFERED="1", JAX_DISABLE_MOST_OPTIMIZATIONS="1")
    return env


def _wait(procs: list[subprocess.Popen], timeout: float) -> list[str]:
    logs = []
    try:
        for proc in procs:
            out, _ = proc.communicate(timeout=timeout)
            logs.append(out)
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    for proc, log in zip(procs, logs):
        assert proc.returncode == 0, log[-4000:]
    return logs


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("multiprocess")
    port = str(_free_port())
    workers = [subprocess.Popen([sys.executable, __file__, "worker", str(i), port, str(out)], cwd=ROOT,
                                env=_child_env(1), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
               for i in range(PROCESSES)]
    _wait(workers, timeout=400)
    reference = subprocess.Popen([sys.executable, __file__, "reference", str(out)], cwd=ROOT, env=_child_env(2),
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    _wait([reference], timeout=400)
    return {name: dict(np.load(out / f"{name}.npz")) for name in ("worker0", "worker1", "reference")}


def test_two_processes_form_one_mesh(results):
    for i in range(PROCESSES):
        r = results[f"worker{i}"]
        assert int(r["process_count"]) == PROCESSES and int(r["global_devices"]) == PROCESSES
        assert int(r["local_devices"]) == 1 and int(r["process_index"]) == i
        # each process holds half of the worlds: its own rows of the batched env state
        assert int(r["local_worlds"]) == TD3["num_envs"] // PROCESSES


@pytest.mark.parametrize("algo", ["td3", "ppo"])
def test_split_batch_gradients_equal_single_device_ones(results, algo):
    for i in range(PROCESSES):
        r = results[f"worker{i}"]
        local, split = r[f"{algo}_grads_local"], r[f"{algo}_grads_split"]
        assert np.max(np.abs(local)) > 1e-4  # a gradient that is not ~0 ...
        np.testing.assert_allclose(split, local, rtol=1e-5, atol=1e-6)  # ... computed across processes


@pytest.mark.parametrize("algo", ["td3"])  # PPO's sharded training: tests/test_multidevice.py
def test_training_across_processes_equals_one_process_with_two_devices(results, algo):
    a, b, ref = (results[name][f"{algo}_params"] for name in ("worker0", "worker1", "reference"))
    np.testing.assert_array_equal(a, b)  # replicated parameters agree on both processes
    assert not np.allclose(a, results["worker0"][f"{algo}_initial_params"])  # they did train
    np.testing.assert_allclose(a, ref, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(results["worker0"][f"{algo}_episodes"], results["reference"][f"{algo}_episodes"])


# -- the children ----------------------------------------------------------------------------------


def _flat(tree) -> np.ndarray:
    import jax

    return np.concatenate([np.asarray(x, np.float64).ravel() for x in jax.tree.leaves(jax.device_get(tree))])


def _gradients(split, local) -> dict:
    """TD3 critic/actor and PPO gradients of one batch: split over the mesh, and whole on one device."""
    import jax
    import jax.numpy as jnp

    from navjax.agents import normalizer, ppo, td3
    from navjax.agents.replay import Transition

    local = jax.sharding.SingleDeviceSharding(local)

    k = jax.random.split(jax.random.PRNGKey(0), 8)
    n, obs, act = 64, 44, 2
    batch = Transition(obs=jax.random.normal(k[0], (n, obs)), action=jax.random.uniform(k[1], (n, act), minval=-1),
                       reward=jax.random.normal(k[2], (n,)), discount=jnp.ones(n),
                       next_obs=jax.random.normal(k[3], (n, obs)))
    config = td3.TD3Config(actor_hidden=(16,), critic_hidden=(16,))
    init = lambda key: td3.init(key, config, obs, act)  # noqa: E731

    def td3_grads(state, batch, key):  # the gradients TD3's first update steps on
        return td3.critic_gradient(state, batch, key)[1], td3.actor_gradient(state, batch.obs)[1]

    whole = jax.jit(td3_grads)(jax.jit(init, out_shardings=local)(k[4]), jax.device_put(batch, local),
                               jax.device_put(k[5], local))
    shared = jax.jit(td3_grads, out_shardings=split["replicated"])(
        jax.jit(init, out_shardings=split["replicated"])(k[4]), jax.jit(lambda: batch, out_shardings=split["data"])(),
        k[5])
    out = {"td3_grads_local": _flat(whole), "td3_grads_split": _flat(shared)}

    config = ppo.PPOConfig(**PPO)
    network = ppo.policy_network(config, obs, act)
    actor, critic = ppo.build_module(network), ppo.ValueMLP(hidden=config.value_hidden)
    params = {"policy": actor.init(k[6], jnp.zeros((1, obs))), "value": critic.init(k[7], jnp.zeros((1, obs)))}
    rollout = ppo.Rollout(obs=batch.obs, raw_action=batch.action, log_prob=batch.reward, reward=batch.reward,
                          termination=jnp.zeros(n), truncation=jnp.zeros(n), next_obs=batch.next_obs, valid=jnp.ones(n))
    state = ppo.PPOState(params=params, opt_state=None, env_state=None, normalizer=normalizer.init(obs), key=None,
                         iteration=None, env=None, config=config, network=network)
    advantages, returns = batch.reward * 0.5, batch.reward

    def grad(params, data, adv, ret):
        return jax.grad(ppo.loss, has_aux=True)(params, state, data, adv, ret)[0]

    out["ppo_grads_local"] = _flat(jax.jit(grad)(*jax.device_put((params, rollout, advantages, returns), local)))
    put = jax.jit(lambda: (params, rollout, advantages, returns),
                  out_shardings=(split["replicated"], split["data"], split["data"], split["data"]))
    out["ppo_grads_split"] = _flat(jax.jit(grad, out_shardings=split["replicated"])(*put()))
    return out


def _training() -> dict:
    import jax

    import navjax
    from navjax.agents import td3
    from navjax.training.program import Program

    env = navjax.make_env("empty")
    out = {}
    for algo, agent in (("td3", td3.make_agent(env, td3.TD3Config(**TD3))),):
        program = Program(agent)
        state = program.init(0)
        out[f"{algo}_initial_params"] = _flat(program.policies(state)[0].params)
        out["local_worlds"] = state.env_state.obs.addressable_shards[0].data.shape[0]
        episodes = []
        for _ in range(agent.total_chunks):
            state, metrics = program.train_chunk(state)
            episodes.append(float(jax.device_get(metrics)["episodes"]))
        out[f"{algo}_params"] = _flat(program.policies(state)[0].params)
        out[f"{algo}_episodes"] = np.asarray(episodes)
    return out


def child(role: str, *args: str) -> None:
    import jax

    if role == "worker":
        process, port, out = int(args[0]), args[1], Path(args[2])
        jax.distributed.initialize(coordinator_address=f"127.0.0.1:{port}", num_processes=PROCESSES,
                                   process_id=process, initialization_timeout=60, heartbeat_timeout_seconds=20)
        name = f"worker{process}"
    else:
        out, name = Path(args[0]), "reference"
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    mesh = Mesh(np.asarray(jax.devices()), ("data",))
    split = {"replicated": NamedSharding(mesh, PartitionSpec()), "data": NamedSharding(mesh, PartitionSpec("data"))}
    result = {"process_count": jax.process_count(), "process_index": jax.process_index(),
              "global_devices": len(jax.devices()), "local_devices": len(jax.local_devices())}
    if role == "worker":
        result.update(_gradients(split, jax.local_devices()[0]))
    result.update(_training())
    np.savez(out / f"{name}.npz", **result)


if __name__ == "__main__":
    child(*sys.argv[1:])
