"""The tanh-squashed diagonal Gaussian that SAC and PPO act with.

u ~ N(mean, exp(log_std)^2), a = tanh(u). The density of a is the Gaussian's at u divided by
|d tanh / du| = 1 - tanh(u)^2, and the log of that Jacobian is computed as
2 (log 2 - u - softplus(-2u)), which is exact and finite for every u: the naive
log(1 - tanh(u)^2 + eps) is biased and, for |u| > ~9 in float32, log(0).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

_LOG_2PI = math.log(2 * math.pi)


def gaussian_log_prob(u: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """log N(u; mean, exp(log_std)^2), summed over the last (action) axis."""
    z = (u - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z * z - log_std - 0.5 * _LOG_2PI, axis=-1)


def tanh_log_det_jacobian(u: jax.Array) -> jax.Array:
    """sum_i log(1 - tanh(u_i)^2), numerically stable."""
    return jnp.sum(2.0 * (math.log(2.0) - u - jax.nn.softplus(-2.0 * u)), axis=-1)


def log_prob(u: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """log density of the squashed action tanh(u), given the pre-squash sample u."""
    return gaussian_log_prob(u, mean, log_std) - tanh_log_det_jacobian(u)


def sample(key: jax.Array, mean: jax.Array, log_std: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(action tanh(u), its log-density, u) for a reparameterised sample u = mean + std * eps."""
    u = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape, mean.dtype)
    return jnp.tanh(u), log_prob(u, mean, log_std), u


def gaussian_entropy(log_std: jax.Array) -> jax.Array:
    """Entropy of the pre-squash Gaussian, summed over the action axis."""
    return jnp.sum(log_std + 0.5 * (_LOG_2PI + 1.0), axis=-1)
