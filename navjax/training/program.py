"""An agent compiled for K seeds and the device mesh.

K = 1 runs the agent's functions as they are; K > 1 runs them under `vmap` over a leading seed
axis, so K independent learners (each with its own PRNG key, worlds and replay) train in one
jitted program. Either way the leaves the agent marks as world-batched are split over
`jax.devices()` (all processes' devices after `jax.distributed.initialize`) on their world axis
and the rest is replicated; the loss is a mean over the global batch, so XLA inserts the
all-reduce that averages gradients across devices.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from navjax.agents.base import Agent
from navjax.agents.policy import PolicyBundle


class Program:
    """`init(seed)`, `train_chunk(state)` and `policies(state)` of an agent for `seeds` seeds.

    Each is a jit of a module-level function with the agent as a static argument: an equal agent
    (built again for a resume, a second run, the next test) finds its programs traced and compiled
    in jit's own caches."""

    def __init__(self, agent: Agent, seeds: int = 1):
        if not isinstance(seeds, int) or seeds < 1:
            raise ValueError(f"seeds={seeds!r}; must be a positive integer")
        self.agent, self.seeds, self.stacked = agent, seeds, seeds > 1
        self.mesh = Mesh(np.asarray(jax.devices()), ("data",))
        single = agent.state_shape
        self.sharding = jax.tree.map(self._leaf_sharding, agent.world_axis(single), single)
        self.replicated = NamedSharding(self.mesh, PartitionSpec())
        self._init = jax.jit(_init, static_argnums=(0, 1), out_shardings=self.sharding)
        self._train_chunk = jax.jit(_train_chunk, static_argnums=(0, 1), in_shardings=(self.sharding,),
                                    out_shardings=(self.sharding, self.replicated), donate_argnums=2)
        self._policy = jax.jit(_policy, static_argnums=(0, 1), out_shardings=self.replicated)

    def train_chunk(self, state: Any) -> tuple[Any, dict]:
        """The next chunk of every seed (the input state's buffers are donated)."""
        return self._train_chunk(self.agent, self.stacked, state)

    def _leaf_sharding(self, worlds: bool, leaf: Any) -> NamedSharding:
        seed_axis = (None,) if self.stacked else ()
        split = worlds and len(leaf.shape) > 0 and math.prod(leaf.shape) > 0
        return NamedSharding(self.mesh, PartitionSpec(*seed_axis, "data") if split else PartitionSpec())

    def seed_values(self, seed: int) -> list[int]:
        """Seed i of a K-seed run trains from PRNGKey(seed + i): K = 1 is the plain single-seed run."""
        return [seed + i for i in range(self.seeds)]

    def init(self, seed: int, stream: int = 0) -> Any:
        """The seeds' initial states; `stream` > 0 draws them from another key stream of the same seeds
        (a run's second stage starts its worlds there)."""
        keys = [jax.random.PRNGKey(s) for s in self.seed_values(seed)]
        if stream:
            keys = [jax.random.fold_in(k, stream) for k in keys]
        return self._init(self.agent, self.stacked, jnp.stack(keys) if self.stacked else keys[0])

    def abstract_state(self) -> Any:
        """Shapes and dtypes of `init`'s state, without computing it."""
        return jax.eval_shape(lambda: self.init(0))

    def abstract_policy(self, state_like: Any) -> PolicyBundle:
        """Shapes and dtypes of `policies`' bundle (all seeds, stacked as checkpoints store it)."""
        return jax.eval_shape(lambda s: _policy(self.agent, self.stacked, s), state_like)

    def place(self, state: Any) -> Any:
        """A restored state, laid out like `init`'s."""
        return jax.device_put(state, self.sharding)

    def policies(self, state: Any) -> list[PolicyBundle]:
        """Each seed's current policy, copied to the host: jit may forward the state's own buffers as
        outputs and a CPU device_get may share them, but the next chunk donates (reuses) them."""
        bundles = jax.tree.map(np.array, jax.device_get(self._policy(self.agent, self.stacked, state)))
        if not self.stacked:
            return [bundles]
        return [jax.tree.map(lambda x: x[i], bundles) for i in range(self.seeds)]


def _lift(f, stacked: bool):
    return jax.vmap(f) if stacked else f


def _init(agent: Agent, stacked: bool, key: jax.Array) -> Any:
    return _strong(_lift(agent.init, stacked)(key))


def _train_chunk(agent: Agent, stacked: bool, state: Any) -> tuple[Any, dict]:
    return _lift(agent.train_chunk, stacked)(state)


def _policy(agent: Agent, stacked: bool, state: Any) -> PolicyBundle:
    return _lift(agent.policy, stacked)(state)


def _strong(tree: Any) -> Any:
    """`tree` without weak types: a restored checkpoint has none, and a weak-typed leaf in a fresh
    state would make the resumed run compile its chunk again (another program to XLA)."""
    return jax.tree.map(lambda x: jnp.asarray(x, x.dtype), tree)


def stack(bundles: list[PolicyBundle]) -> PolicyBundle:
    """K bundles of the same network as one with a leading seed axis (what checkpoints store)."""
    return jax.tree.map(lambda *xs: np.stack(xs), *bundles) if len(bundles) > 1 else bundles[0]


def unstack(bundle: PolicyBundle, seeds: int) -> list[PolicyBundle]:
    if seeds == 1:
        return [bundle]
    return [jax.tree.map(lambda x: x[i], bundle) for i in range(seeds)]
