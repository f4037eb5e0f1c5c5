"""Flax MLPs for actors and critics."""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp


class MLP(nn.Module):
    """Dense layers with ReLU between them; no activation after the last."""

    features: Sequence[int]

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for i, width in enumerate(self.features):
            x = nn.Dense(width)(x)
            if i < len(self.features) - 1:
                x = nn.relu(x)
        return x


class DeterministicActor(nn.Module):
    """obs -> action in [-1, 1]^A (TD3, DDPG)."""

    hidden: Sequence[int]
    action_size: int

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return jnp.tanh(MLP((*self.hidden, self.action_size))(obs))


class QEnsemble(nn.Module):
    """`num_critics` independent Q(obs, action) heads, stacked on the first axis."""

    hidden: Sequence[int]
    num_critics: int = 2

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        q = nn.vmap(
            MLP, variable_axes={"params": 0}, split_rngs={"params": True}, in_axes=None,
            out_axes=0, axis_size=self.num_critics,
        )((*self.hidden, 1))
        return q(jnp.concatenate([obs, action], axis=-1))[..., 0]
