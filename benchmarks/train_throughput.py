"""Training throughput of the compiled off-policy chunk: env steps/s, gradient updates/s, learner FLOP rate.

For each algorithm (TD3, DDPG) and world count it builds the real `Trainer` (default networks
256x256, batch 256, one update per env step, warm-up 0 so every timed iteration trains) and
compiles `run_chunk` for `--iterations` iterations. All configs are initialised and compiled first,
`--compile-workers` at a time in threads (compile is excluded from the rates; `compile_s` is each
one's wall time with others compiling beside it); then, one config at a time and nothing else
running, the chunk is run once to warm up and `--repeats` calls are timed; the median is reported.

Learner FLOPs per update are counted analytically from the MLP sizes (matmul FLOPs, 2 per
multiply-add; forward + backward = 3x forward): target actor + target critics forward, the
critics' forward + backward, and the actor step (actor and critic forward + backward) once every
`policy_delay` updates; optimiser, Polyak and elementwise work are ignored. XLA's own count for one
compiled `learner.update` (`compile().cost_analysis()['flops']`) is printed beside it as a check.
The learner FLOP rate is analytic FLOPs/update x updates/s of the *whole* chunk (env stepping
included), given as a fraction of the FLOP rate a plain jitted `lax.scan` of (batch x 256) @
(256 x 256) matmuls reaches in the same process, timed the same way (median of repeats, compile
excluded) right after each config, so that a shared machine's changing load hits both alike; with N
devices its rows are split over them like the training batch (the one-device figure is recorded too).

Device counts other than this process's run in a child process of this script with
XLA_FLAGS=--xla_force_host_platform_device_count=N (the worlds and replay split over N CPU
devices, parameters replicated, as `Trainer` does). CPU "devices" share the same cores, so on a
small CPU expect no speed-up from 2 of them: it measures the data-parallel overhead, not a gain.

    python benchmarks/train_throughput.py [--algos td3 ddpg] [--envs 128 512 2048] [--iterations 20]
        [--repeats 3] [--devices 1 2] [--scenario arena] [--compile-workers 2] [--json PATH]

`--seeds 1 4 8` measures something else instead: every learner (TD3, DDPG, SAC, PPO) with its own
default config (warm-up 0), K seeds trained side by side in one program (`vmap` over the agent
state, as `train/*.py --seeds K` runs them), reported as env steps/s per seed and in total, each
the median of `--repeats` timed chunks of `--iterations` iterations (PPO: iterations of
`unroll_length` steps) after one warm-up chunk; compile is excluded and reported.

    python benchmarks/train_throughput.py --seeds 1 4 8 [--learners td3 ddpg sac ppo] [--json PATH]

`--cnn` measures one gradient update of each off-policy learner (`--cnn-algos`, TD3 DDPG SAC DQN)
with `--encoder cnn` on the `grid40` observation (4804 entries), batch `--batch-size`, its own
default config otherwise: `learner.update` compiled once per variant in one process and timed
alternately (`--repeats` calls of two updates each, so TD3's delayed actor step is averaged; the
median per update), with the 256 x 256 matmul reference timed between rounds to show the
machine's speed during the run. The variants: the encoder's convolutions as XLA convolutions
(`networks.CONV_IMPLEMENTATION="lax"`) or as navjax runs them (`"auto"`, which on the CPU is
`"patches"`: channels-first patches @ kernel, the fixed channels once per batch), and for TD3 and
SAC each `--critic-encoders` value (`separate`: a CNN per critic, the default; `shared`: one). With
`--torch PYTHON` (an interpreter with torch) the same TD3 update in PyTorch runs right after
(`benchmarks/torch_cnn_update.py`), for each critic encoder, with and without the fixed channels
convolved once per batch. It also prints the replay bytes per transition of the grid
observation, stored as float32 and compactly (`GridCodec`).

    python benchmarks/train_throughput.py --cnn [--encoder-channels 8 16 16] [--encoder-features 64]
        [--batch-size 256] [--repeats 7] [--critic-encoders separate shared]
        [--torch /work/venv-bench/bin/python] [--json PATH]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from host_devices import child_env

HIDDEN = 256


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algos", nargs="+", default=["td3", "ddpg"], choices=["td3", "ddpg"])
    parser.add_argument("--envs", nargs="+", type=int, default=[128, 512, 2048], help="num_envs values")
    parser.add_argument("--iterations", type=int, default=20, help="iterations (vectorised env steps) per timed chunk")
    parser.add_argument("--repeats", type=int, default=3, help="timed chunks per config; the median is reported")
    parser.add_argument("--devices", nargs="+", type=int, default=[1, 2],
                        help="device counts to compare; counts other than this process's run in a subprocess "
                             "with --xla_force_host_platform_device_count")
    parser.add_argument("--scenario", default="arena")
    parser.add_argument("--matmul-steps", type=int, default=400, help="matmuls per timed reference scan")
    parser.add_argument("--compile-workers", type=int, default=min(4, os.cpu_count() or 1),
                        help="configs initialised and compiled in parallel before any is timed")
    parser.add_argument("--json", default="", help="write all results to this file")
    parser.add_argument("--seeds", nargs="+", type=int, default=[],
                        help="seed counts K: measure each learner's K-seed program instead of the table above")
    parser.add_argument("--learners", nargs="+", default=["td3", "ddpg", "sac", "ppo"],
                        choices=["td3", "ddpg", "sac", "ppo"], help="learners of the --seeds measurement")
    parser.add_argument("--cnn", action="store_true", help="measure one CNN update per learner on grid40 instead")
    parser.add_argument("--cnn-algos", nargs="+", default=["td3", "ddpg", "sac", "dqn"],
                        choices=["td3", "ddpg", "sac", "dqn"])
    parser.add_argument("--encoder-channels", nargs="+", type=int, default=[8, 16, 16])
    parser.add_argument("--encoder-features", type=int, default=64)
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--implementations", nargs="+", default=["lax", "auto"], choices=["lax", "patches", "auto"],
                        help="networks.CONV_IMPLEMENTATION values to compare (--cnn)")
    parser.add_argument("--critic-encoders", nargs="+", default=["separate", "shared"], choices=["separate", "shared"],
                        help="critic_encoder values to compare for TD3 and SAC (--cnn)")
    parser.add_argument("--torch", default="", help="python with torch for the PyTorch TD3 baseline (--cnn)")
    parser.add_argument("--compile-cache", default="", help=argparse.SUPPRESS)
    parser.add_argument("--no-xla-flops", dest="xla_flops", action="store_false", help=argparse.SUPPRESS)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    return parser


# -- FLOP counting ----------------------------------------------------------------------------------


def mlp_forward_flops(batch: int, sizes: list[int]) -> int:
    """Matmul FLOPs of one forward pass of Dense layers `sizes[0] -> sizes[1] -> ...` over `batch` rows."""
    return 2 * batch * sum(a * b for a, b in zip(sizes[:-1], sizes[1:]))


def learner_flops_per_update(config, obs_size: int, action_size: int) -> dict[str, float]:
    b = config.batch_size
    actor = mlp_forward_flops(b, [obs_size, *config.actor_hidden, action_size])
    critic = mlp_forward_flops(b, [obs_size + action_size, *config.critic_hidden, 1])  # one head
    k = config.num_critics
    target = actor + k * critic  # target actor + all target heads, forward only
    critics = 3 * k * critic  # online heads, forward + backward
    # actor loss: the actor, and the QEnsemble (all k heads are evaluated, head 0 is used)
    actor_step = 3 * (actor + k * critic) / config.policy_delay
    return {"target": target, "critics": critics, "actor": actor_step, "total": target + critics + actor_step}


def xla_update_flops(update, state, batch, key) -> float | None:
    import jax

    try:
        cost = jax.jit(update).lower(state, batch, key).compile().cost_analysis()
        cost = cost[0] if isinstance(cost, (list, tuple)) else cost
        return float(cost["flops"]) if cost and "flops" in cost else None
    except Exception:  # noqa: BLE001 - cost analysis is optional and backend-dependent
        return None


# -- timing --------------------------------------------------------------------------------------------


def _time_calls(fn, state, repeats: int):
    """Call `fn(state) -> (state, out)` once to warm up, then `repeats` timed times; (median s, all, state)."""
    import jax

    state, out = fn(state)
    jax.block_until_ready((state, out))
    times = []
    for _ in range(repeats):
        tick = time.perf_counter()
        state, out = fn(state)
        jax.block_until_ready((state, out))
        times.append(time.perf_counter() - tick)
    return statistics.median(times), times, state


class MatmulReference:
    """A jitted lax.scan of `steps` (batch x 256) @ (256 x 256) matmuls (orthogonal W: no blow-up), compiled once.

    `sharded`: the rows split over all devices (W replicated), as the training batch is; else on one device.
    """

    def __init__(self, batch: int, steps: int, sharded: bool):
        import jax
        import jax.numpy as jnp
        import numpy as np
        from jax.sharding import Mesh, NamedSharding, PartitionSpec

        w = jnp.linalg.qr(jax.random.normal(jax.random.PRNGKey(0), (HIDDEN, HIDDEN)))[0]
        x = jax.random.normal(jax.random.PRNGKey(1), (batch, HIDDEN)) / HIDDEN**0.5
        if sharded:
            mesh = Mesh(np.asarray(jax.devices()), ("data",))
            w = jax.device_put(w, NamedSharding(mesh, PartitionSpec()))
            x = jax.device_put(x, NamedSharding(mesh, PartitionSpec("data")))

        def loop(x):
            x, _ = jax.lax.scan(lambda c, _: (c @ w, None), x, None, length=steps)
            return x, jnp.sum(x)

        self.x, self.compiled = x, jax.jit(loop).lower(x).compile()
        self.flops = 2.0 * batch * HIDDEN * HIDDEN * steps

    def measure(self, repeats: int) -> dict:
        median, times, _ = _time_calls(self.compiled, self.x, repeats)
        return {"seconds": median, "times": times, "flops_per_s": self.flops / median}


def _config(algo: str, num_envs: int, iterations: int):
    from navjax.agents import ddpg, td3

    base = ddpg.DDPGConfig() if algo == "ddpg" else td3.TD3Config()
    return dataclasses.replace(base, num_envs=num_envs, warmup_steps=0, chunk_iterations=iterations)


def prepare_config(algo: str, num_envs: int, args) -> dict:
    """Build, initialise and compile one config's training chunk (run in a thread pool: XLA compiles release the GIL)."""
    import jax

    import navjax
    from navjax.agents import td3
    from navjax.training.program import Program

    config = _config(algo, num_envs, args.iterations)
    tick = time.perf_counter()
    agent = td3.make_agent(navjax.make_env(args.scenario), config, name=algo)
    vec = agent.env
    program = Program(agent)
    state = program.init(0)
    jax.block_until_ready(state)
    init_s = time.perf_counter() - tick
    tick = time.perf_counter()
    compiled = program.train_chunk.lower(state).compile()
    compile_s = time.perf_counter() - tick
    return {"algo": algo, "num_envs": num_envs, "config": config, "state": state, "compiled": compiled,
            "obs_size": vec.observation_size, "action_size": vec.action_size, "init_s": init_s,
            "compile_s": compile_s}


def xla_flops_of(algo: str, obs: int, act: int) -> float | None:
    import jax
    import jax.numpy as jnp

    from navjax.agents import td3
    from navjax.agents.replay import Transition

    config = _config(algo, 1, 1)
    b = config.batch_size
    batch = Transition(obs=jnp.zeros((b, obs)), action=jnp.zeros((b, act)), reward=jnp.zeros(b),
                       discount=jnp.ones(b), next_obs=jnp.zeros((b, obs)))
    state = jax.jit(lambda key: td3.init(key, config, obs, act))(jax.random.PRNGKey(0))
    return xla_update_flops(td3.update, state, batch, jax.random.PRNGKey(1))


def time_config(prepared: dict, args) -> dict:
    import jax

    config, num_envs = prepared["config"], prepared["num_envs"]
    median, times, state = _time_calls(prepared.pop("compiled"), prepared.pop("state"), args.repeats)
    # every timed iteration trains (warm-up 0); check it rather than trust it
    assert int(state.iteration) * num_envs > config.warmup_steps
    del state
    obs, act = prepared["obs_size"], prepared["action_size"]
    flops = learner_flops_per_update(config, obs, act)
    updates = args.iterations * config.updates_per_step
    return {
        "algo": prepared["algo"], "num_envs": num_envs, "devices": len(jax.devices()), "iterations": args.iterations,
        "batch_size": config.batch_size, "updates_per_step": config.updates_per_step,
        "init_s": round(prepared["init_s"], 2), "compile_s": round(prepared["compile_s"], 2),
        "chunk_s": median, "chunk_times": times,
        "env_steps_per_s": args.iterations * num_envs / median, "updates_per_s": updates / median,
        "learner_flops_per_update": flops["total"], "learner_flops_breakdown": flops,
        "act_flops_per_iteration": mlp_forward_flops(num_envs, [obs, *config.actor_hidden, act]),
        "learner_flops_per_s": flops["total"] * updates / median,
    }


def measure_here(args) -> dict:
    """Every config with this process's devices: compiled first (in parallel), then timed one by one,
    each followed at once by a matmul reference."""
    import jax

    batch = 256
    sharded = len(jax.devices()) > 1
    reference = MatmulReference(batch, args.matmul_steps, sharded)
    todo = [(algo, n) for algo in args.algos for n in args.envs]
    with ThreadPoolExecutor(max(1, args.compile_workers)) as pool:
        prepared = list(pool.map(lambda item: prepare_config(*item, args), todo))
    obs, act = prepared[0]["obs_size"], prepared[0]["action_size"]
    xla = {algo: xla_flops_of(algo, obs, act) if args.xla_flops else None for algo in args.algos}
    one_device = MatmulReference(batch, args.matmul_steps, False).measure(args.repeats) if sharded else None
    references = [reference.measure(args.repeats)]
    configs = []
    for item in prepared:
        r = time_config(item, args)
        r["xla_flops_per_update"] = xla[r["algo"]]
        # the machine may be shared: the ratio uses a reference taken right after this config
        near = reference.measure(args.repeats)
        references.append(near)
        r["matmul_flops_per_s"] = near["flops_per_s"]
        r["learner_flops_ratio"] = r["learner_flops_per_s"] / near["flops_per_s"]
        configs.append(r)
        print(f"  [{r['devices']} dev] {r['algo']} {r['num_envs']:>5} envs: {r['env_steps_per_s']:>10,.0f} "
              f"env steps/s, {r['updates_per_s']:>7,.0f} updates/s (compile {r['compile_s']:.0f} s)",
              file=sys.stderr, flush=True)
    rates = [ref["flops_per_s"] for ref in references]
    return {"devices": len(jax.devices()), "platform": jax.devices()[0].platform,
            "matmul_reference": {"shape": f"{batch}x{HIDDEN} @ {HIDDEN}x{HIDDEN}", "steps": args.matmul_steps,
                                 "rows_split_over_devices": sharded, "flops_per_s_median": statistics.median(rates),
                                 "flops_per_s_min": min(rates), "flops_per_s_max": max(rates),
                                 "one_device_flops_per_s": one_device["flops_per_s"] if one_device else None,
                                 "measurements": references},
            "configs": configs}


def run_child(args, devices: int) -> dict:
    """This script under XLA_FLAGS=--xla_force_host_platform_device_count=`devices`."""
    env = child_env(devices, JAX_PLATFORMS="cpu")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "result.json"
        cmd = [sys.executable, __file__, "--child", "--devices", str(devices), "--algos", *args.algos,
               "--envs", *map(str, args.envs), "--iterations", str(args.iterations), "--repeats", str(args.repeats),
               "--scenario", args.scenario, "--matmul-steps", str(args.matmul_steps), "--json", str(out),
               "--compile-workers", str(args.compile_workers),
               "--compile-cache", args.compile_cache, *([] if args.xla_flops else ["--no-xla-flops"])]
        result = subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL)
        if result.returncode != 0:
            raise SystemExit(f"error: the {devices}-device child failed (exit {result.returncode})")
        return json.loads(out.read_text())


def print_table(runs: list[dict]) -> None:
    print(f"{'algo':<5} {'envs':>5} {'dev':>3} {'env steps/s':>12} {'updates/s':>10} {'MFLOP/upd':>10} "
          f"{'XLA MFLOP':>10} {'learner GFLOP/s':>16} {'matmul GFLOP/s':>15} {'ratio':>7} {'compile s':>10}")
    rows = sorted((c for run in runs for c in run["configs"]), key=lambda c: (c["algo"], c["num_envs"], c["devices"]))
    for c in rows:
        xla = f"{c['xla_flops_per_update'] / 1e6:>10.1f}" if c["xla_flops_per_update"] else f"{'n/a':>10}"
        print(f"{c['algo']:<5} {c['num_envs']:>5} {c['devices']:>3} {c['env_steps_per_s']:>12,.0f} "
              f"{c['updates_per_s']:>10,.1f} {c['learner_flops_per_update'] / 1e6:>10.1f} {xla} "
              f"{c['learner_flops_per_s'] / 1e9:>16.2f} {c['matmul_flops_per_s'] / 1e9:>15.1f} "
              f"{c['learner_flops_ratio']:>7.1%} {c['compile_s']:>10.1f}")
    for run in runs:
        ref = run["matmul_reference"]
        extra = (f"; rows split over the {run['devices']} devices, one device alone "
                 f"{ref['one_device_flops_per_s'] / 1e9:.1f}") if ref["one_device_flops_per_s"] else ""
        print(f"matmul reference, {run['devices']} device(s): median {ref['flops_per_s_median'] / 1e9:.1f} GFLOP/s "
              f"(range {ref['flops_per_s_min'] / 1e9:.1f}-{ref['flops_per_s_max'] / 1e9:.1f}){extra}")
    by_key = {(c["algo"], c["num_envs"], c["devices"]): c for c in rows}
    counts = sorted({c["devices"] for c in rows})
    if len(counts) > 1:
        base = counts[0]
        print(f"\nspeed-up of env steps/s over {base} device(s):")
        for algo, n in sorted({(c["algo"], c["num_envs"]) for c in rows}):
            parts = [f"{d} dev x{by_key[algo, n, d]['env_steps_per_s'] / by_key[algo, n, base]['env_steps_per_s']:.2f}"
                     for d in counts[1:] if (algo, n, d) in by_key and (algo, n, base) in by_key]
            print(f"  {algo:<5} {n:>5} envs: " + ", ".join(parts))


def _use_compile_cache(path: str) -> None:
    # A run-private persistent cache: configs that differ only in the algorithm compile the same
    # env reset and learner init; they are compiled once. The timed chunks never repeat, so
    # compile_s is unaffected.
    import jax

    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)


def measure_seeds(args) -> dict:
    """Env steps/s of each learner's default config with K seeds in one program."""
    import jax

    import navjax
    from navjax.agents import ddpg, ppo, sac, td3
    from navjax.training.program import Program

    modules = {"td3": (td3, td3.TD3Config), "ddpg": (ddpg, ddpg.DDPGConfig), "sac": (sac, sac.SACConfig),
               "ppo": (ppo, ppo.PPOConfig)}
    rows = []
    for name in args.learners:
        module, config_cls = modules[name]
        overrides = {"chunk_iterations": args.iterations} if name == "ppo" else {
            "chunk_iterations": args.iterations, "warmup_steps": 0}
        config = dataclasses.replace(config_cls(), **overrides)
        agent = module.make_agent(navjax.make_env(args.scenario), config)
        for k in args.seeds:
            tick = time.perf_counter()
            program = Program(agent, k)
            state = program.init(0)
            compiled = program.train_chunk.lower(state).compile()
            compile_s = time.perf_counter() - tick
            median, times, state = _time_calls(compiled, state, args.repeats)
            del state
            per_seed = agent.steps_per_chunk / median
            rows.append({"learner": name, "seeds": k, "num_envs": config.num_envs, "chunk_s": median,
                         "chunk_times": times, "compile_s": round(compile_s, 1), "steps_per_s_per_seed": per_seed,
                         "steps_per_s_total": per_seed * k})
            print(f"  {name:<5} K={k}: {per_seed:>10,.0f} env steps/s per seed, {per_seed * k:>10,.0f} in total "
                  f"(compile {compile_s:.0f} s)", file=sys.stderr, flush=True)
    print(f"\n{'learner':<8}{'K':>3}{'worlds/seed':>12}{'steps/s per seed':>18}{'steps/s total':>15}{'vs K=1':>8}")
    for r in rows:
        base = next(b for b in rows if b["learner"] == r["learner"] and b["seeds"] == min(args.seeds))
        print(f"{r['learner']:<8}{r['seeds']:>3}{r['num_envs']:>12}{r['steps_per_s_per_seed']:>18,.0f}"
              f"{r['steps_per_s_total']:>15,.0f}{r['steps_per_s_total'] / base['steps_per_s_total']:>8.2f}")
    return {"devices": len(jax.devices()), "scenario": args.scenario, "iterations": args.iterations,
            "repeats": args.repeats, "seeds": rows}


# -- one CNN update (--cnn) ---------------------------------------------------------------------------


def cnn_learner(algo: str, args, critic_encoder: str = "separate"):
    """(the learner's module, a fresh learner state, a batch of random grid40 transitions, the env)
    of `algo` with the CNN encoder (and, for TD3 and SAC, `critic_encoder`)."""
    import jax
    import jax.numpy as jnp

    import navjax
    from navjax.agents import ddpg, dqn, sac, td3
    from navjax.agents.policy import layouts_of
    from navjax.agents.replay import Transition

    vec = navjax.make_vec_env(args.scenario, num_envs=2, observation_kind="grid40")
    layout, _ = layouts_of(vec)
    obs_size, action_size = vec.observation_size, vec.action_size
    configs = {"td3": td3.TD3Config, "ddpg": ddpg.DDPGConfig, "sac": sac.SACConfig, "dqn": dqn.DQNConfig}
    config = dataclasses.replace(configs[algo](), encoder="cnn", encoder_channels=tuple(args.encoder_channels),
                                 encoder_features=args.encoder_features, batch_size=args.batch_size)
    if algo in ("td3", "sac"):
        config = dataclasses.replace(config, critic_encoder=critic_encoder)
    b = args.batch_size
    module = {"td3": td3, "ddpg": ddpg, "sac": sac, "dqn": dqn}[algo]
    init_key = jax.random.PRNGKey(2)
    if algo == "dqn":
        table = dqn.action_table(dqn.discrete_actions_of(vec), action_size)
        state = jax.jit(lambda k: dqn.init(k, config, obs_size, action_size, table, observation=layout))(init_key)
        action = jnp.zeros(b, jnp.int32)
    else:
        state = jax.jit(lambda k: module.init(k, config, obs_size, action_size, observation=layout))(init_key)
        action = jnp.zeros((b, action_size))
    key = jax.random.PRNGKey(0)
    batch = Transition(obs=jax.random.uniform(key, (b, obs_size)), action=action, reward=jnp.zeros(b),
                       discount=jnp.ones(b), next_obs=jax.random.uniform(jax.random.PRNGKey(1), (b, obs_size)))
    return module, state, batch, vec


def replay_bytes(vec) -> dict:
    import jax.numpy as jnp

    from navjax.agents import replay
    from navjax.sensors import occupancy

    o, a = vec.observation_size, vec.action_size
    example = replay.Transition(obs=jnp.zeros(o), action=jnp.zeros(a), reward=jnp.zeros(()), discount=jnp.zeros(()),
                                next_obs=jnp.zeros(o))
    return {"float32": replay.bytes_per_transition(replay.init(example, 8)),
            "compact": replay.bytes_per_transition(replay.init(example, 8, codec=occupancy.replay_codec(vec)))}


def cnn_variants(algo: str, args) -> list[tuple[str, str]]:
    """(convolution implementation, critic encoder) pairs to time for `algo`; only TD3 and SAC have
    two critics to share an encoder."""
    sharing = args.critic_encoders if algo in ("td3", "sac") else ["separate"]
    return [(impl, c) for c in sharing for impl in args.implementations]


def torch_baseline(args) -> list[dict]:
    """The PyTorch TD3 update (`torch_cnn_update.py`) with each critic encoder, with and without the
    fixed channels convolved once per batch."""
    rows = []
    for sharing in args.critic_encoders:
        for fixed in (True, False):
            cmd = [args.torch, str(Path(__file__).with_name("torch_cnn_update.py")), "--channels",
                   *map(str, args.encoder_channels), "--features", str(args.encoder_features), "--batch-size",
                   str(args.batch_size), "--repeats", str(args.repeats)]
            cmd += ["--shared-critic-encoder"] if sharing == "shared" else []
            cmd += [] if fixed else ["--no-fixed-channels"]
            result = subprocess.run(cmd, capture_output=True, text=True)
            if result.returncode != 0:
                print(f"  the PyTorch baseline failed: {result.stderr.strip().splitlines()[-1:]}", file=sys.stderr)
                continue
            rows.append(json.loads(result.stdout.strip().splitlines()[-1]) | {"critic_encoder": sharing})
            print(f"  td3   torch {sharing:<8} fixed={fixed!s:<5} {rows[-1]['ms_per_update']:>7.1f} ms/update",
                  file=sys.stderr, flush=True)
    return rows


def measure_cnn(args) -> dict:
    import jax
    import jax.numpy as jnp

    from navjax.agents import networks

    if args.torch and not Path(args.torch).is_file():
        raise SystemExit(f"--torch {args.torch!r}: no such interpreter; give a python with torch installed")
    reference = MatmulReference(256, args.matmul_steps, False)
    rows, rates = [], []
    for algo in args.cnn_algos:
        compiled, mine = {}, []
        for impl, sharing in cnn_variants(algo, args):
            learner, state, batch, vec = cnn_learner(algo, args, sharing)
            weights, key = jnp.ones(args.batch_size), jax.random.PRNGKey(3)
            networks.CONV_IMPLEMENTATION = impl  # read while tracing; a fresh function per implementation
            tick = time.perf_counter()
            fn = jax.jit(lambda *a, learner=learner: learner.update(*a)).lower(state, batch, key, weights).compile()
            compile_s = time.perf_counter() - tick
            cost = fn.cost_analysis()
            cost = cost[0] if isinstance(cost, (list, tuple)) else cost
            row = {"algo": algo, "conv": impl, "critic_encoder": sharing, "compile_s": round(compile_s, 1),
                   "xla_flops_per_update": float(cost["flops"]) if cost and "flops" in cost else None, "times": []}
            compiled[impl, sharing] = (fn, state, batch, key, weights)
            rows.append(row)
            mine.append(row)
        networks.CONV_IMPLEMENTATION = "auto"

        def two_updates(variant):
            fn, _, batch, key, weights = compiled[variant]

            def run(s):
                s, metrics, _ = fn(s, batch, key, weights)
                s, metrics, _ = fn(s, batch, key, weights)
                return s, metrics
            return run

        for row in mine:  # warm-up
            variant = (row["conv"], row["critic_encoder"])
            jax.block_until_ready(two_updates(variant)(compiled[variant][1]))
        for _ in range(args.repeats):  # the variants alternate, so the machine's drifts hit all of them
            for row in mine:
                variant = (row["conv"], row["critic_encoder"])
                _, times, _ = _time_calls(two_updates(variant), compiled[variant][1], 1)
                row["times"].append(times[0] / 2)
            rates.append(reference.measure(1)["flops_per_s"])
        for row in mine:
            row["ms_per_update"] = 1e3 * statistics.median(row["times"])
            row["ms_per_update_min"] = 1e3 * min(row["times"])
            print(f"  {algo:<5} {row['conv']:<8} {row['critic_encoder']:<9}{row['ms_per_update']:>9.1f} ms/update (min "
                  f"{row['ms_per_update_min']:.1f}, compile {row['compile_s']:.0f} s)", file=sys.stderr, flush=True)
    torch_rows = torch_baseline(args) if args.torch else []
    return {"channels": list(args.encoder_channels), "features": args.encoder_features,
            "batch_size": args.batch_size, "repeats": args.repeats, "updates": rows, "torch_td3": torch_rows,
            "matmul_flops_per_s_median": statistics.median(rates), "matmul_flops_per_s": rates,
            "replay_bytes_per_transition": replay_bytes(vec)}


def print_cnn(result: dict) -> None:
    print(f"\none update, batch {result['batch_size']}, grid40 + CNN (channels {result['channels']}, features "
          f"{result['features']}); median of {result['repeats']} (min); matmul reference "
          f"{result['matmul_flops_per_s_median'] / 1e9:.1f} GFLOP/s in JAX during the run")
    print(f"{'algo':<6}{'convolutions':<22}{'critic CNN':<12}{'ms/update':>11}{'min':>9}{'XLA GFLOP':>11}"
          f"{'vs XLA conv':>13}")
    by = {(r["algo"], r["conv"], r["critic_encoder"]): r for r in result["updates"]}
    names = {"lax": "XLA conv", "patches": "patches @ kernel", "auto": "auto"}
    for r in result["updates"]:
        before = by.get((r["algo"], "lax", r["critic_encoder"]))
        speedup = f"{before['ms_per_update'] / r['ms_per_update']:>12.1f}x" if before else f"{'':>13}"
        flops = f"{r['xla_flops_per_update'] / 1e9:>11.2f}" if r["xla_flops_per_update"] else f"{'n/a':>11}"
        print(f"{r['algo']:<6}{names[r['conv']]:<22}{r['critic_encoder']:<12}{r['ms_per_update']:>11.1f}"
              f"{r['ms_per_update_min']:>9.1f}{flops}{speedup}")
    for t in result["torch_td3"]:
        fixed = "fixed once" if t["fixed_channels"] else "all channels"
        print(f"{'td3':<6}{'PyTorch, ' + fixed:<22}{t['critic_encoder']:<12}{t['ms_per_update']:>11.1f}"
              f"{t['ms_per_update_min']:>9.1f}{'':>11}{'':>13}   (torch {t['torch']}, {t['threads']} threads, "
              f"matmul {t['matmul_flops_per_s'] / 1e9:.1f} GFLOP/s)")
    b = result["replay_bytes_per_transition"]
    print(f"replay bytes per transition (grid40): float32 {b['float32']:,}, compact {b['compact']:,} "
          f"({b['float32'] / b['compact']:.1f}x less)")


def main() -> None:
    args = _parser().parse_args()
    if args.cnn:
        import jax
        import platform

        tick = time.perf_counter()
        result = measure_cnn(args)
        result.update(scenario=args.scenario, cpu_count=os.cpu_count(), machine=platform.processor() or platform.machine(),
                      jax=jax.__version__, seconds=round(time.perf_counter() - tick, 1),
                      load_average=list(os.getloadavg()))
        print_cnn(result)
        print(f"load average at the end: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
        if args.json:
            Path(args.json).write_text(json.dumps(result, indent=2))
            print(f"wrote {args.json}")
        return
    if args.seeds:
        result = measure_seeds(args)
        if args.json:
            Path(args.json).write_text(json.dumps(result, indent=2))
        return
    if args.child:
        _use_compile_cache(args.compile_cache)
        result = measure_here(args)
        Path(args.json).write_text(json.dumps(result))
        return
    with tempfile.TemporaryDirectory(prefix="navjax-bench-cache-") as cache:
        args.compile_cache = cache
        _use_compile_cache(cache)
        _main(args)


def _main(args) -> None:
    import jax

    here = len(jax.devices())
    start = time.perf_counter()
    runs = []
    for devices in dict.fromkeys(args.devices):
        print(f"measuring with {devices} device(s)...", file=sys.stderr, flush=True)
        runs.append(measure_here(args) if devices == here else run_child(args, devices))
        args.xla_flops = False  # one compiled learner.update per algorithm is enough
    xla = {c["algo"]: c["xla_flops_per_update"] for run in runs for c in run["configs"] if c["xla_flops_per_update"]}
    for c in (c for run in runs for c in run["configs"]):
        c["xla_flops_per_update"] = xla.get(c["algo"])
    import platform

    summary = {"scenario": args.scenario, "iterations": args.iterations, "repeats": args.repeats,
               "cpu_count": os.cpu_count(), "machine": platform.processor() or platform.machine(),
               "jax": jax.__version__, "seconds": round(time.perf_counter() - start, 1),
               "flops": "analytic (MLP matmul FLOPs, backward = 2x forward); xla_flops_per_update from "
                        "jax.jit(learner.update).lower(...).compile().cost_analysis() for comparison",
               "runs": runs}
    print(f"\nscenario {args.scenario}, {args.iterations} iterations per chunk, median of {args.repeats}, "
          f"{os.cpu_count()} CPU cores, jax {jax.__version__}; learner FLOP rate = analytic FLOPs/update x "
          f"updates/s of the whole chunk (env included), ratio to the jitted matmul scan")
    print_table(runs)
    print(f"\ntotal {summary['seconds']:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(summary, indent=2))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
