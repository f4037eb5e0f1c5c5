"""Loss and optimiser pieces shared by the actor-critic learners."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax


def regression(prediction: jax.Array, target: jax.Array, kind: str, weights: jax.Array | None = None) -> jax.Array:
    """Mean critic regression loss: `mse` (half squared error) or `huber` (smooth-L1, delta 1),
    each sample scaled by `weights` (prioritized replay's importance weights) where given."""
    if kind == "mse":
        per_sample = 0.5 * (prediction - target) ** 2
    elif kind == "huber":
        per_sample = optax.huber_loss(prediction, target, delta=1.0)
    else:
        raise ValueError(f"critic_loss={kind!r}; allowed: 'mse', 'huber'")
    return jnp.mean(per_sample if weights is None else weights * per_sample)


def make_optimizer(name: str, learning_rate: float, weight_decay: float = 0.0, max_grad_norm: float = 0.0,
                   final_fraction: float = 1.0, decay_steps: int = 1) -> optax.GradientTransformation:
    """Adam, AdamW or plain SGD; the learning rate falls linearly to `final_fraction` of itself over `decay_steps`."""
    schedule = learning_rate
    if final_fraction != 1.0:
        schedule = optax.linear_schedule(learning_rate, learning_rate * final_fraction, max(1, decay_steps))
    if name == "adam":
        opt = optax.adam(schedule)
    elif name == "adamw":
        opt = optax.adamw(schedule, weight_decay=weight_decay)
    elif name == "sgd":
        opt = optax.sgd(schedule)
    else:
        raise ValueError(f"optimizer={name!r}; allowed: 'adam', 'adamw', 'sgd'")
    return optax.chain(optax.clip_by_global_norm(max_grad_norm), opt) if max_grad_norm > 0 else opt


def polyak(target, online, tau: float):
    """target <- (1 - tau) target + tau online."""
    return optax.incremental_update(online, target, tau)
