"""Flax MLPs for actors and critics."""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp


class MLP(nn.Module):
    """Dense layers with ReLU between them (LayerNorm before each ReLU with `layer_norm`); no
    activation after the last."""

    features: Sequence[int]
    layer_norm: bool = False

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for i, width in enumerate(self.features):
            x = nn.Dense(width)(x)
            if i < len(self.features) - 1:
                x = nn.relu(nn.LayerNorm()(x) if self.layer_norm else x)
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
    layer_norm: bool = False

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        q = nn.vmap(
            MLP, variable_axes={"params": 0}, split_rngs={"params": True}, in_axes=None,
            out_axes=0, axis_size=self.num_critics,
        )((*self.hidden, 1), self.layer_norm)
        return q(jnp.concatenate([obs, action], axis=-1))[..., 0]


LOG_STD_MIN = -5.0
LOG_STD_MAX = 2.0


class TanhGaussianActor(nn.Module):
    """obs -> (mean, log_std) of a diagonal Gaussian over pre-squash actions u; action = tanh(u).

    Used by SAC and PPO. Its only submodule is `MLP((*hidden, 2 * action_size))` (so its params
    are `{'params': {'MLP_0': <that MLP's params>}}`); the first `action_size` outputs are the
    mean, the last `action_size` are squashed into `[log_std_min, log_std_max]` with a tanh
    (bounded log-std, smooth gradients). The deterministic action is `tanh(mean)`, which is what
    inference runs (policy meta `{'kind': 'tanh_gaussian_mlp', 'hidden': [...], ...}`).
    """

    hidden: Sequence[int]
    action_size: int
    log_std_min: float = LOG_STD_MIN
    log_std_max: float = LOG_STD_MAX

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        out = MLP((*self.hidden, 2 * self.action_size))(obs)
        mean, raw = jnp.split(out, 2, axis=-1)
        log_std = self.log_std_min + 0.5 * (self.log_std_max - self.log_std_min) * (jnp.tanh(raw) + 1.0)
        return mean, log_std

    def deterministic(self, params, obs: jax.Array) -> jax.Array:
        """tanh(mean): the action inference uses."""
        return jnp.tanh(self.apply(params, obs)[0])


class ValueMLP(nn.Module):
    """obs -> V(obs), a scalar per observation (PPO's critic)."""

    hidden: Sequence[int]

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return MLP((*self.hidden, 1))(obs)[..., 0]


class QNetwork(nn.Module):
    """obs -> Q(obs, a) for each of `num_actions` discrete actions (DQN).

    `dueling` (Wang et al., 2016) splits the last layer into a value V(obs) and advantages
    A(obs, a): Q = V + A - mean_a A. With `cells` > 0 the observation is one number, a cell index
    in [0, cells), and the first layer is a `cells`-row embedding: a Dense layer on the cell's
    one-hot code, without building the one-hot vector. `actions` (K rows of env actions, as
    policies carry it) is what `greedy` plays."""

    hidden: Sequence[int]
    num_actions: int
    dueling: bool = False
    actions: tuple[tuple[float, ...], ...] = ()
    cells: int = 0

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        hidden = tuple(self.hidden)
        if self.cells:
            index = jnp.clip(obs[..., 0].astype(jnp.int32), 0, self.cells - 1)
            if not hidden:  # a linear Q-function of the one-hot code: one row per cell, starting at 0
                return nn.Embed(self.cells, self.num_actions, embedding_init=nn.initializers.zeros)(index)
            obs = nn.relu(nn.Embed(self.cells, hidden[0])(index))
            hidden = hidden[1:]
        if not self.dueling:
            return MLP((*hidden, self.num_actions))(obs)
        features = nn.relu(MLP(hidden)(obs)) if hidden else obs
        value = nn.Dense(1)(features)
        advantage = nn.Dense(self.num_actions)(features)
        return value + advantage - jnp.mean(advantage, axis=-1, keepdims=True)

    def greedy(self, params, obs: jax.Array) -> jax.Array:
        """The env action of the largest Q-value: actions[argmax_a Q(obs, a)]."""
        return jnp.asarray(self.actions, jnp.float32)[jnp.argmax(self.apply(params, obs), axis=-1)]
