"""Functions written once for NumPy and JAX arrays pick their array module with `array_namespace`."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def array_namespace(*arrays):
    """`jax.numpy` if any of `arrays` is a JAX array (a tracer included), else `numpy`."""
    return jnp if any(isinstance(a, jax.Array) for a in arrays) else np


def first_accepted(attempt, key: jax.Array, max_attempts: int):
    """Rejection sampling with static shapes: `attempt(key) -> (value, ok)` is drawn from `key`,
    then from fresh keys, until `ok` or `max_attempts` draws; returns (value, ok) of the last draw."""
    first, ok = attempt(key)

    def redraw(carry):
        attempt_key, _, _, count = carry
        attempt_key, sub = jax.random.split(attempt_key)
        value, ok = attempt(sub)
        return attempt_key, value, ok, count + 1

    _, value, ok, _ = jax.lax.while_loop(lambda c: ~c[2] & (c[3] < max_attempts), redraw,
                                         (jax.random.fold_in(key, 1), first, ok, jnp.ones((), jnp.int32)))
    return value, ok
