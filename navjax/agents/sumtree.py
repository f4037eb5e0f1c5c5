"""A sum-tree in JAX: proportional sampling over a fixed number of priorities in O(log n).

The tree is one array of `2 * leaves` nodes (`leaves` a power of two): node 1 is the root, the
children of node i are 2i and 2i + 1, and the leaves (the priorities) sit at `leaves .. 2 leaves - 1`.
Every inner node holds the sum of its children, so the root holds the total. Setting a batch of
priorities rewrites their leaves and then each level of their ancestors (log2(leaves) scatters);
sampling walks a batch of points down from the root. Shapes are static, so both jit and vmap.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp


def leaves_for(capacity: int) -> int:
    """The tree's leaf count for `capacity` priorities: the next power of two."""
    return 1 << max(0, math.ceil(math.log2(max(1, capacity))))


def init(capacity: int) -> jax.Array:
    """All-zero nodes for `capacity` priorities."""
    return jnp.zeros(2 * leaves_for(capacity), jnp.float32)


def depth(nodes: jax.Array) -> int:
    return int(math.log2(nodes.shape[-1] // 2))


def total(nodes: jax.Array) -> jax.Array:
    return nodes[1]


def priorities(nodes: jax.Array, capacity: int) -> jax.Array:
    """The first `capacity` leaves."""
    leaves = nodes.shape[-1] // 2
    return nodes[leaves:leaves + capacity]


def set_priorities(nodes: jax.Array, index: jax.Array, values: jax.Array) -> jax.Array:
    """Leaves `index` (B,) set to `values` (B,), and every sum above them recomputed. Where `index`
    repeats, one of its values wins and the sums agree with it."""
    leaves = nodes.shape[-1] // 2
    node = leaves + index
    nodes = nodes.at[node].set(values.astype(nodes.dtype))
    for _ in range(depth(nodes)):
        node = node // 2
        nodes = nodes.at[node].set(nodes[2 * node] + nodes[2 * node + 1])
    return nodes


def find(nodes: jax.Array, mass: jax.Array) -> jax.Array:
    """The leaf whose prefix-sum interval holds each of `mass` (B,), 0 <= mass < total."""
    node = jnp.ones(mass.shape, jnp.int32)
    for _ in range(depth(nodes)):
        left = nodes[2 * node]
        right = (mass >= left) & (nodes[2 * node + 1] > 0)  # never step into an empty subtree
        mass = jnp.where(right, mass - left, mass)
        node = 2 * node + right
    return node - nodes.shape[-1] // 2


def sample(nodes: jax.Array, key: jax.Array, batch: int) -> jax.Array:
    """`batch` leaf indices drawn with probability priority / total, stratified: one point
    uniformly in each of `batch` equal slices of the total mass (lower variance than i.i.d.)."""
    points = (jnp.arange(batch) + jax.random.uniform(key, (batch,))) / batch
    return find(nodes, points * total(nodes))
