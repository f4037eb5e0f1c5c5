"""A fixed-capacity ring buffer of transitions that lives on the device as a pytree.

The capacity is fixed at creation (never sized to the whole run). Data is stored per device
shard, `(shards, capacity / shards, ...)`, so that with data parallelism each device inserts its
own worlds' transitions and samples from its own shard without moving data between devices.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class Transition:
    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    discount: jax.Array  # 0 at a real termination, 1 otherwise (time-outs bootstrap)
    next_obs: jax.Array  # the true next observation, also at a time-out


@struct.dataclass
class ReplayBuffer:
    data: Transition  # leaves of shape (shards, capacity_per_shard, ...)
    position: jax.Array  # next write index within a shard
    size: jax.Array  # filled entries per shard

    @property
    def capacity(self) -> int:
        return self.data.reward.shape[0] * self.data.reward.shape[1]


def init(example: Transition, capacity: int, shards: int = 1) -> ReplayBuffer:
    """An empty buffer for transitions shaped like `example` (one transition, no batch axis)."""
    if capacity % shards:
        raise ValueError(f"buffer capacity {capacity} must divide by the {shards} device shards")
    per_shard = capacity // shards
    data = jax.tree.map(lambda x: jnp.zeros((shards, per_shard) + jnp.shape(x), jnp.result_type(x)), example)
    return ReplayBuffer(data=data, position=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32))


def add(buffer: ReplayBuffer, batch: Transition) -> ReplayBuffer:
    """Insert a batch (leading axis N, N divisible by shards) at the ring position of every shard."""
    shards, per_shard = buffer.data.reward.shape[:2]
    n = batch.reward.shape[0] // shards
    index = (buffer.position + jnp.arange(n)) % per_shard
    data = jax.tree.map(
        lambda store, x: store.at[:, index].set(x.reshape((shards, n) + x.shape[1:])), buffer.data, batch)
    return buffer.replace(data=data, position=(buffer.position + n) % per_shard,
                          size=jnp.minimum(buffer.size + n, per_shard))


def sample(buffer: ReplayBuffer, key: jax.Array, batch_size: int) -> Transition:
    """Uniform sample of `batch_size` transitions, the same number from each shard; leading axis flat."""
    shards = buffer.data.reward.shape[0]
    per = batch_size // shards
    index = jax.random.randint(key, (shards, per), 0, jnp.maximum(buffer.size, 1))
    picked = jax.tree.map(lambda store: jax.vmap(lambda s, i: s[i])(store, index), buffer.data)
    return jax.tree.map(lambda x: x.reshape((shards * per,) + x.shape[2:]), picked)
