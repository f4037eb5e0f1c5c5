"""Policy timing: the median wall time of one batched policy call and of one observation."""

from __future__ import annotations

import time

import jax
import numpy as np

from navjax.policies import Policy, act_of


def time_policy(policy: Policy, obs: np.ndarray, repeats: int = 20, single_repeats: int = 300) -> dict[str, float]:
    """Median wall time (ms) of one batched call over all rows of `obs` and of one observation (a
    batch of one), through `jax.jit` of the policy: a bundle's parameters are baked in as
    constants, as in `navjax.inference`'s loaded and exported policies."""
    fn = jax.jit(act_of(policy))
    obs = np.asarray(obs, np.float32)

    def median_ms(x, n):
        jax.block_until_ready(fn(x))
        times = []
        for _ in range(n):
            tick = time.perf_counter()
            jax.block_until_ready(fn(x))
            times.append(time.perf_counter() - tick)
        return 1e3 * float(np.median(times))

    return {"policy_step_ms": median_ms(obs, repeats), "policy_step_batch": int(len(obs)),
            "policy_latency_ms": median_ms(obs[:1], single_repeats)}
