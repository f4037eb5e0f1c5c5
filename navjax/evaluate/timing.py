"""Policy timing: the median wall time of one batched policy call and of one observation."""

from __future__ import annotations

import time
from typing import Any, Callable

import jax
import numpy as np


def time_policy(act: Callable[[Any], Any], obs: np.ndarray, repeats: int = 20,
                single_repeats: int = 300) -> dict[str, float]:
    """Median wall time (ms) of one batched call over all rows of `obs` and of one observation.

    `act` takes a batch; a `navjax.inference.Policy` (or a `PolicyBundle`, as the Policy that
    `load_policy` would give) is timed through its public call (shape check included); any
    other callable is jitted first."""
    from navjax.agents.policy import PolicyBundle
    from navjax.inference import Policy

    if isinstance(act, PolicyBundle):
        act = Policy(act)
    fn = act if isinstance(act, Policy) else jax.jit(act)
    obs = np.asarray(obs, np.float32)
    single = obs[:1] if not isinstance(act, Policy) else obs[0]

    def median_ms(x, n):
        jax.block_until_ready(fn(x))
        times = []
        for _ in range(n):
            tick = time.perf_counter()
            jax.block_until_ready(fn(x))
            times.append(time.perf_counter() - tick)
        return 1e3 * float(np.median(times))

    return {"policy_step_ms": median_ms(obs, repeats), "policy_step_batch": int(len(obs)),
            "policy_latency_ms": median_ms(single, single_repeats)}
