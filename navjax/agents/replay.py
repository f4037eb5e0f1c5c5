"""A fixed-capacity ring buffer of transitions that lives on the device as a pytree.

The capacity is fixed at creation (never sized to the whole run). Data is stored per device
shard, `(shards, capacity / shards, ...)`, so that with data parallelism each device inserts its
own worlds' transitions and samples from its own shard without moving data between devices.

With `prioritized=True` (Schaul et al., 2016, proportional variant) each shard also keeps a
sum-tree (`navjax.agents.sumtree`) of priorities p_i = (|td_i| + eps)^alpha: new transitions
enter at the largest priority seen so far, `sample_prioritized` draws i with probability
p_i / sum p and returns the importance weights (N P(i))^-beta / max_batch, and
`set_priorities` writes the learner's new TD errors back.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from navjax.agents import sumtree


@struct.dataclass
class Transition:
    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    discount: jax.Array  # 0 at a real termination, 1 otherwise (time-outs bootstrap)
    next_obs: jax.Array  # the true next observation, also at a time-out


@struct.dataclass
class ReplayBuffer:
    data: Transition = struct.field(metadata={"axis": "world"})  # leaves (shards, capacity_per_shard, ...)
    position: jax.Array  # next write index within a shard
    size: jax.Array  # filled entries per shard
    # (shards, 2 * leaves) sum-trees, prioritized buffers only
    priorities: jax.Array | None = struct.field(default=None, metadata={"axis": "world"})
    max_priority: jax.Array | None = None

    @property
    def capacity(self) -> int:
        return self.data.reward.shape[0] * self.data.reward.shape[1]


def init(example: Transition, capacity: int, shards: int = 1, prioritized: bool = False) -> ReplayBuffer:
    """An empty buffer for transitions shaped like `example` (one transition, no batch axis)."""
    if capacity % shards:
        raise ValueError(f"buffer capacity {capacity} must divide by the {shards} device shards")
    per_shard = capacity // shards
    data = jax.tree.map(lambda x: jnp.zeros((shards, per_shard) + jnp.shape(x), jnp.result_type(x)), example)
    buffer = ReplayBuffer(data=data, position=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32))
    if prioritized:
        trees = jnp.broadcast_to(sumtree.init(per_shard), (shards, 2 * sumtree.leaves_for(per_shard)))
        buffer = buffer.replace(priorities=trees, max_priority=jnp.ones((), jnp.float32))
    return buffer


def add(buffer: ReplayBuffer, batch: Transition, valid: jax.Array | None = None) -> ReplayBuffer:
    """Insert a batch (leading axis N, N divisible by shards) at the ring position of every shard.

    With `valid` (N,) bool, rows that are not valid (a world that went non-finite) never enter:
    each takes the place of a copy of the first valid row, so shapes stay static, and a batch
    with no valid row leaves the buffer as it was: its N slots are written back with what they
    held and the ring does not advance. (Not a `lax.cond` over the buffer: under `vmap` over seeds
    a cond becomes a select, which copied every seed's whole buffer at every step.)"""
    shards, per_shard = buffer.data.reward.shape[:2]
    n = batch.reward.shape[0] // shards
    index = (buffer.position + jnp.arange(n)) % per_shard
    keep = jnp.ones((), bool)
    if valid is not None:
        first = jnp.argmax(valid)
        batch = jax.tree.map(lambda x: jnp.where(valid.reshape((-1,) + (1,) * (x.ndim - 1)), x, x[first]), batch)
        keep = jnp.any(valid)

    def write(store, x):
        rows = x.reshape((shards, n) + x.shape[1:])
        return store.at[:, index].set(jnp.where(keep, rows, store[:, index]))

    advance = jnp.where(keep, n, 0)
    buffer = buffer.replace(data=jax.tree.map(write, buffer.data, batch), position=(buffer.position + advance) % per_shard,
                            size=jnp.minimum(buffer.size + advance, per_shard))
    if buffer.priorities is not None:
        def set_new(tree):
            held = sumtree.priorities(tree, per_shard)[index]
            return sumtree.set_priorities(tree, index, jnp.where(keep, buffer.max_priority, held))

        buffer = buffer.replace(priorities=jax.vmap(set_new)(buffer.priorities))
    return buffer


def sample(buffer: ReplayBuffer, key: jax.Array, batch_size: int) -> Transition:
    """Uniform sample of `batch_size` transitions, the same number from each shard; leading axis flat."""
    shards = buffer.data.reward.shape[0]
    per = batch_size // shards
    index = jax.random.randint(key, (shards, per), 0, jnp.maximum(buffer.size, 1))
    return _gather(buffer, index)


def _gather(buffer: ReplayBuffer, index: jax.Array) -> Transition:
    """Transitions at `index` (shards, per) of each shard, flattened to one leading axis."""
    picked = jax.tree.map(lambda store: jax.vmap(lambda s, i: s[i])(store, index), buffer.data)
    return jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), picked)


def sample_prioritized(buffer: ReplayBuffer, key: jax.Array, batch_size: int, beta: jax.Array | float
                       ) -> tuple[Transition, jax.Array, jax.Array]:
    """(batch, index (shards, per), importance weights (batch,)): each shard draws batch / shards
    transitions in proportion to its priorities; weights are (size P(i))^-beta over their batch max."""
    shards = buffer.data.reward.shape[0]
    per = batch_size // shards
    index = jax.vmap(lambda tree, k: sumtree.sample(tree, k, per))(buffer.priorities, jax.random.split(key, shards))
    index = jnp.minimum(index, jnp.maximum(buffer.size, 1) - 1)
    leaf = jax.vmap(lambda tree, i: tree[tree.shape[0] // 2 + i])(buffer.priorities, index)
    probability = leaf / jnp.maximum(buffer.priorities[:, 1:2], 1e-12)
    weights = (jnp.maximum(buffer.size, 1) * jnp.maximum(probability, 1e-12)) ** -beta
    weights = (weights / jnp.max(weights)).reshape(-1)
    return _gather(buffer, index), index, weights


def set_priorities(buffer: ReplayBuffer, index: jax.Array, td_error: jax.Array, alpha: float,
                   eps: float = 1e-6) -> ReplayBuffer:
    """Priorities (|td| + eps)^alpha for the transitions at `index` (shards, per); td_error flat (batch,)."""
    value = (jnp.abs(td_error).reshape(index.shape) + eps) ** alpha
    trees = jax.vmap(sumtree.set_priorities)(buffer.priorities, index, value)
    return buffer.replace(priorities=trees, max_priority=jnp.maximum(buffer.max_priority, jnp.max(value)))
