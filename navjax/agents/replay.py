"""A fixed-capacity ring buffer of transitions that lives on the device as a pytree.

The capacity is fixed at creation (never sized to the whole run). Data is stored per device
shard, `(shards, capacity / shards, ...)`, so that with data parallelism each device inserts its
own worlds' transitions and samples from its own shard without moving data between devices.

With `prioritized=True` (Schaul et al., 2016, proportional variant) each shard also keeps a
sum-tree (`navjax.agents.sumtree`) of priorities p_i = (|td_i| + eps)^alpha: new transitions
enter at the largest priority seen so far, `sample_prioritized` draws i with probability
p_i / sum p and returns the importance weights (N P(i))^-beta / max_batch, and
`set_priorities` writes the learner's new TD errors back.

With a `codec` (`navjax.sensors.occupancy.GridCodec`, for `grid40` observations) obs and next_obs
are stored compactly (uint8 occupancy levels and the few other entries; the fixed grid channels
are rebuilt when sampled): 3 248 bytes per transition instead of 38 448. `add` takes and `sample`
returns plain float observations either way, and the round trip is exact.
"""

from __future__ import annotations

from typing import Any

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


def init(example: Transition, capacity: int, shards: int = 1, prioritized: bool = False,
         codec: Any = None) -> ReplayBuffer:
    """An empty buffer for transitions shaped like `example` (one transition, no batch axis);
    with `codec` (a `GridCodec`) observations are stored in its compact form."""
    if codec is not None:
        example = example.replace(obs=codec.pack(example.obs), next_obs=codec.pack(example.next_obs))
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

    With `valid` (N,) bool, rows that are not valid (a world that went non-finite, an n-step window
    not yet full) never enter: each shard's valid rows move to the front, in order, and the ring
    advances by the number of them, so slots past it keep what they held and are overwritten next.
    Shards share one ring position, so with several shards it advances by the smallest count among
    them and a shard with more valid rows drops its last few: a row is dropped, never duplicated.
    Shapes stay static, and a batch with no valid row leaves the buffer as it was. (Not a `lax.cond`
    over the buffer: under `vmap` over seeds a cond becomes a select, which copied every seed's
    whole buffer at every step.)"""
    shards, per_shard = buffer.data.reward.shape[:2]
    n = batch.reward.shape[0] // shards
    batch = _pack_like(buffer.data, batch)
    index = (buffer.position + jnp.arange(n)) % per_shard
    rows = jax.tree.map(lambda x: x.reshape((shards, n) + x.shape[1:]), batch)
    if valid is None:
        advance = jnp.asarray(n, buffer.position.dtype)
    else:
        valid = valid.reshape(shards, n)
        order = jnp.argsort(~valid, axis=1, stable=True)  # each shard's valid rows first, in order
        rows = jax.tree.map(lambda x: jnp.take_along_axis(x, order.reshape(order.shape + (1,) * (x.ndim - 2)), axis=1),
                            rows)
        advance = jnp.min(jnp.sum(valid, axis=1)).astype(buffer.position.dtype)
    new = jnp.arange(n) < advance

    def write(store, x):
        held = store[:, index]
        return store.at[:, index].set(jnp.where(new.reshape((1, n) + (1,) * (x.ndim - 2)), x, held))

    buffer = buffer.replace(data=jax.tree.map(write, buffer.data, rows), position=(buffer.position + advance) % per_shard,
                            size=jnp.minimum(buffer.size + advance, per_shard))
    if buffer.priorities is not None:
        def set_new(tree):
            held = sumtree.priorities(tree, per_shard)[index]
            return sumtree.set_priorities(tree, index, jnp.where(new, buffer.max_priority, held))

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
    return _unpacked(jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), picked))


def _pack_like(data: Transition, batch: Transition) -> Transition:
    """`batch` in the storage form of `data`: packed by the codec its observations carry, if any."""
    codec = getattr(data.obs, "codec", None)
    if codec is None:
        return batch
    return batch.replace(obs=codec.pack(batch.obs), next_obs=codec.pack(batch.next_obs))


def _unpacked(batch: Transition) -> Transition:
    if getattr(batch.obs, "codec", None) is None:
        return batch
    return batch.replace(obs=batch.obs.unpack(), next_obs=batch.next_obs.unpack())


def bytes_per_transition(buffer: ReplayBuffer) -> int:
    """Bytes one stored transition takes (all leaves; sum-tree priorities not counted)."""
    leaves = jax.tree.leaves(buffer.data)
    per = buffer.data.reward.shape[0] * buffer.data.reward.shape[1]
    return sum(int(x.size) * x.dtype.itemsize for x in leaves) // per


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
