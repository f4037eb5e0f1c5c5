"""Exploration noise for deterministic policies: Gaussian or Ornstein-Uhlenbeck.

`gaussian`: a + N(0, std). `ou`: a + x, x <- x - theta x + sigma N(0, 1), x = 0 at each episode start
(paper 000: theta 0.15, sigma 0.2). The noise state is per world for `ou` and a dummy scalar
otherwise (also for learners that explore without it, kind `none`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

KINDS = ("gaussian", "ou")


def check(kind: str) -> None:
    if kind not in KINDS:
        raise ValueError(f"exploration={kind!r}; allowed: 'gaussian', 'ou'")


def init(kind: str, num_envs: int, action_size: int) -> jax.Array:
    return jnp.zeros((num_envs, action_size)) if kind == "ou" else jnp.zeros(())


def reset(kind: str, state: jax.Array, done: jax.Array) -> jax.Array:
    """Zero the noise of the worlds whose episode ended (`done` (N,))."""
    return jnp.where(done[:, None] > 0, 0.0, state) if kind == "ou" else state


def perturb(kind: str, action: jax.Array, key: jax.Array, state: jax.Array, std: float, theta: float = 0.15,
            sigma: float = 0.2, scale: float | jax.Array = 1.0) -> tuple[jax.Array, jax.Array]:
    """(action + scale * noise clipped to [-1, 1], noise state); `scale` lets a learner anneal the noise."""
    check(kind)
    if kind == "gaussian":
        return jnp.clip(action + scale * std * jax.random.normal(key, action.shape), -1.0, 1.0), state
    state = state - theta * state + sigma * jax.random.normal(key, state.shape)
    return jnp.clip(action + scale * state, -1.0, 1.0), state
