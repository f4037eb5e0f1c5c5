"""Exploration noise for deterministic policies: Gaussian or Ornstein-Uhlenbeck."""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp


class Exploration(NamedTuple):
    init: Callable[[int], jax.Array]
    perturb: Callable[..., tuple[jax.Array, jax.Array]]
    reset: Callable[[jax.Array, jax.Array], jax.Array]


def make(kind: str, action_size: int, std: float, theta: float = 0.15, sigma: float = 0.2) -> Exploration:
    """`gaussian`: a + N(0, std). `ou`: a + x, x <- x - theta x + sigma N(0, 1), x = 0 at each episode start
    (paper 000: theta 0.15, sigma 0.2). `perturb(action, key, state, scale=1)` multiplies the noise by
    `scale`, which lets a learner anneal it."""
    if kind == "gaussian":
        def perturb(action, key, state, scale=1.0):
            return jnp.clip(action + scale * std * jax.random.normal(key, action.shape), -1.0, 1.0), state

        return Exploration(init=lambda n: jnp.zeros(()), perturb=perturb, reset=lambda s, done: s)
    if kind == "ou":
        def perturb(action, key, state, scale=1.0):
            state = state - theta * state + sigma * jax.random.normal(key, state.shape)
            return jnp.clip(action + scale * state, -1.0, 1.0), state

        def reset(state, done):
            return jnp.where(done[:, None] > 0, 0.0, state)

        return Exploration(init=lambda n: jnp.zeros((n, action_size)), perturb=perturb, reset=reset)
    raise ValueError(f"exploration={kind!r}; allowed: 'gaussian', 'ou'")
