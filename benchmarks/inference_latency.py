"""Policy inference latency: the jitted JAX policy next to the same MLP in eager PyTorch (CPU).

    python benchmarks/inference_latency.py [RUN_DIR] [--hidden 256 256] [--batch 1024]
                                           [--repeats 3000] [--async-dispatch] [--json PATH]

Measures, in one run on this machine, the median latency (µs) of one observation and the
throughput (observations/s) of a batch through
  * `navjax.inference.load_policy(RUN_DIR)`: the jitted policy (normaliser + MLP + tanh);
  * the same policy exported with `jax.export` and loaded back (`load_exported`);
  * the same layers in eager PyTorch (`torch.no_grad`), weights copied from the JAX parameters
    (outputs checked equal to 1e-5), with torch's default thread count and with one thread; the
    speed-ups compare JAX with the faster of the two.
JAX runs with `navjax.inference.low_latency_cpu()` (synchronous CPU dispatch) unless
`--async-dispatch` keeps JAX's default, which adds a thread hand-off to every call. Without
RUN_DIR it benchmarks a freshly initialised TD3 actor of `--hidden` widths (the main job's
256 x 256 by default) with a non-trivial normaliser. Implementations are timed in interleaved
rounds, so a load change on a shared machine hits all of them alike. Each call starts from a NumPy
observation and waits for the action (`block_until_ready`). Targets: <= 50 µs per observation
(paper 000 reports 5.2 ms per step) and >= 2x faster than PyTorch. Needs `pip install -e .[bench]`.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TARGET_US = 50.0
TARGET_SPEEDUP = 2.0


def interleaved_medians(fns: dict, x: np.ndarray, repeats: int, rounds: int = 10) -> dict[str, float]:
    """Median seconds per call of each function on `x`, measured in `rounds` interleaved rounds
    (every function timed in every round), so a load change on a shared machine hits all alike.
    A value may be `(fn, setup)`: `setup()` runs before each of fn's rounds (e.g. thread count)."""
    fns = {name: f if isinstance(f, tuple) else (f, None) for name, f in fns.items()}
    for fn, setup in fns.values():  # compile and warm up
        if setup:
            setup()
        for _ in range(min(100, repeats)):
            fn(x)
    samples: dict[str, list[float]] = {name: [] for name in fns}
    per_round = max(1, repeats // rounds)
    for _ in range(rounds):
        for name, (fn, setup) in fns.items():
            if setup:
                setup()
            for _ in range(per_round):
                tick = time.perf_counter()
                fn(x)
                samples[name].append(time.perf_counter() - tick)
    return {name: float(np.median(times)) for name, times in samples.items()}


def fresh_policy(hidden: list[int], obs_size: int = 44, action_size: int = 2, seed: int = 0):
    """A TD3 actor with random weights and a random normaliser, as `load_policy` would return it."""
    import jax
    import jax.numpy as jnp

    from navjax.agents.normalizer import Normalizer
    from navjax.agents.policy import NetworkSpec, build_module, template
    from navjax.inference import LoadedPolicy

    spec = NetworkSpec(kind="deterministic_tanh_mlp", hidden=tuple(hidden), observation_size=obs_size,
                       action_size=action_size, normalize_obs=True)
    params = build_module(spec).init(jax.random.PRNGKey(seed), jnp.zeros((1, obs_size)))
    rng = np.random.default_rng(seed)
    norm = Normalizer(mean=jnp.asarray(rng.uniform(0, 1, obs_size), jnp.float32),
                      var=jnp.asarray(rng.uniform(0.05, 0.5, obs_size), jnp.float32), count=jnp.array(1e6))
    return LoadedPolicy(template(spec).replace(params=params, normalizer=norm), {"algorithm": "td3"}, source="fresh init")


def torch_model(policy):
    """Eager PyTorch module computing exactly `policy`'s function, weights copied from JAX."""
    import torch

    if policy.network.kind != "deterministic_tanh_mlp":
        raise SystemExit(f"error: PyTorch twin implemented for deterministic_tanh_mlp, not {policy.network.kind}")
    params = policy.bundle.params["params"]
    mlp = params["MLP_0"]
    layers: list[torch.nn.Module] = []
    count = len(mlp)
    for i in range(count):
        dense = mlp[f"Dense_{i}"]
        kernel, bias = np.asarray(dense["kernel"]), np.asarray(dense["bias"])
        linear = torch.nn.Linear(kernel.shape[0], kernel.shape[1])
        with torch.no_grad():
            linear.weight.copy_(torch.from_numpy(kernel.T.copy()))
            linear.bias.copy_(torch.from_numpy(bias.copy()))
        layers.append(linear)
        if i < count - 1:
            layers.append(torch.nn.ReLU())
    layers.append(torch.nn.Tanh())
    norm = policy.bundle.normalizer
    use_norm = policy.network.normalize_obs
    mean = torch.from_numpy(np.asarray(norm.mean, np.float32).copy())
    std = torch.from_numpy(np.sqrt(np.asarray(norm.var, np.float32) + 1e-8).astype(np.float32))

    class Actor(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.net = torch.nn.Sequential(*layers)

        def forward(self, obs):
            if use_norm:
                obs = torch.clamp((obs - mean) / std, -10.0, 10.0)
            return self.net(obs)

    return Actor().eval()


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", nargs="?", default=None, help="trained run dir (default: a fresh actor)")
    parser.add_argument("--hidden", type=int, nargs="+", default=[256, 256], help="actor widths without RUN_DIR")
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--repeats", type=int, default=3000, help="single-observation calls timed")
    parser.add_argument("--batch-repeats", type=int, default=200)
    parser.add_argument("--async-dispatch", action="store_true",
                        help="keep JAX's default asynchronous CPU dispatch (default: navjax.inference.low_latency_cpu())")
    parser.add_argument("--json", default=None, metavar="PATH")
    args = parser.parse_args(argv)

    import jax

    from navjax.inference import export, load_exported, load_policy, low_latency_cpu

    if not args.async_dispatch:
        low_latency_cpu()  # before the first JAX computation of this process

    try:
        import torch
    except ImportError:
        print("error: PyTorch missing; pip install -e '.[bench]' (torch==2.13.0)", file=sys.stderr)
        raise SystemExit(2)

    policy = load_policy(args.run_dir) if args.run_dir else fresh_policy(list(args.hidden))
    with tempfile.TemporaryDirectory() as tmp:
        exported = load_exported(export(policy, Path(tmp) / "policy.jaxexport"))
    model = torch_model(policy)

    rng = np.random.default_rng(1)
    o = policy.observation_size
    one = rng.uniform(0, 1, o).astype(np.float32)
    batch = rng.uniform(0, 1, (args.batch, o)).astype(np.float32)

    with torch.no_grad():
        torch_out = model(torch.from_numpy(batch)).numpy()
    jax_out = np.asarray(policy(batch))
    max_diff = float(np.abs(torch_out - jax_out).max())
    if max_diff > 1e-5:
        raise SystemExit(f"error: PyTorch twin differs from the JAX policy by {max_diff:g}")
    if not np.array_equal(np.asarray(exported(batch)), jax_out):
        raise SystemExit("error: exported policy differs from the loaded one")

    def jax_call(f):
        return lambda x: f(x).block_until_ready()

    def torch_call(x):
        with torch.no_grad():
            return model(torch.from_numpy(x))

    # Two interleaved passes: torch at its default thread count, then at one thread (switching the
    # count between rounds upsets torch's pool); each pass times the JAX policy beside it.
    threads = torch.get_num_threads()
    passes = []
    for count in (threads, 1):
        torch.set_num_threads(count)
        name = f"PyTorch eager ({count} thread{'s' if count > 1 else ''})"
        fns = {"JAX jit (load_policy)": jax_call(policy), "JAX export (load_exported)": jax_call(exported),
               name: torch_call}
        single = interleaved_medians(fns, one, args.repeats)
        batched = interleaved_medians(fns, batch, args.batch_repeats)
        passes.append({n: {"name": n, "single_us": 1e6 * single[n], "batch": args.batch, "batch_ms": 1e3 * batched[n],
                           "throughput_obs_per_s": args.batch / batched[n]} for n in fns})
        if threads == 1:
            break
    torch.set_num_threads(threads)
    rows = list(passes[0].values()) + [r for p in passes[1:] for n, r in p.items() if n.startswith("PyTorch")]
    jax_name = "JAX jit (load_policy)"
    # Speed-up against PyTorch at its best thread count, each ratio taken within one pass.
    speedup = min(p[n]["single_us"] / p[jax_name]["single_us"] for p in passes for n in p if n.startswith("PyTorch"))
    batch_speedup = min(p[jax_name]["throughput_obs_per_s"] / p[n]["throughput_obs_per_s"]
                        for p in passes for n in p if n.startswith("PyTorch"))
    jax_row = rows[0]
    result = {
        "policy": repr(policy), "hidden": list(policy.network.hidden), "observation_size": o,
        "jax_cpu_dispatch": "async" if args.async_dispatch else "sync (low_latency_cpu)",
        "rows": rows, "passes": [list(p.values()) for p in passes], "single_speedup_vs_torch": speedup, "batch_speedup_vs_torch": batch_speedup,
        "max_abs_diff_vs_torch": max_diff, "target_single_us": TARGET_US, "target_speedup": TARGET_SPEEDUP,
        "meets_latency_target": jax_row["single_us"] <= TARGET_US, "meets_speedup_target": speedup >= TARGET_SPEEDUP,
        "load_average": os.getloadavg(),
        "machine": {"platform": platform.platform(), "processor": platform.processor(), "cpus": os.cpu_count(),
                    "jax": jax.__version__, "jax_backend": jax.default_backend(), "torch": torch.__version__,
                    "torch_default_threads": threads},
    }
    print(f"policy {policy!r}; JAX CPU dispatch: {result['jax_cpu_dispatch']}")
    print(f"{'implementation':<28} {'1 obs (µs)':>11} {f'batch {args.batch} (ms)':>16} {'obs/s':>14}")
    for r in rows:
        print(f"{r['name']:<28} {r['single_us']:>11.1f} {r['batch_ms']:>16.3f} {r['throughput_obs_per_s']:>14,.0f}")
    print(f"JAX vs PyTorch at its best thread count: {speedup:.1f}x faster for one observation, "
          f"{batch_speedup:.1f}x for a batch of {args.batch} (outputs agree to {max_diff:.1e})")
    print(f"targets: <= {TARGET_US:.0f} µs per observation: {'met' if result['meets_latency_target'] else 'MISSED'}; "
          f">= {TARGET_SPEEDUP:.0f}x PyTorch: {'met' if result['meets_speedup_target'] else 'MISSED'}")
    print(f"load average {os.getloadavg()[0]:.1f} on {result['machine']['cpus']} CPUs, jax {jax.__version__} ({jax.default_backend()}), "
          f"torch {torch.__version__}")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
