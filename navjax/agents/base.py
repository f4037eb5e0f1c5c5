"""The contract every learner implements, and the pieces of it the learners share.

A learner is a module of pure functions over `flax.struct` states (`td3`, `ddpg`, `sac`, `dqn`,
`ppo`). What the host driver (`navjax.training`) runs is an `Agent`: which of those functions,
on which batched env, with which config:

    state = agent.init(key)                      # networks, optimisers, worlds, replay, PRNG key
    state, metrics = agent.train_chunk(state)    # `steps_per_chunk` env steps and their updates
    bundle = agent.policy(state)                 # the deterministic policy (a PolicyBundle)

All three are traceable (no host side effects), so the driver can jit them, `vmap` them over K
seeds' states and shard the world axis over devices. An `Agent` is hashable by value (its
functions are module-level), so the driver's programs take it as a static argument and an equal
agent built again finds them compiled.

A state field whose leaves carry worlds (or replay shards) on their leading axis says so in its
metadata (`world_field`); `world_axis` reads that, so sharding needs no per-learner code. The
static parts of a state (config, network spec, env) are `static_field`s: part of its tree
structure, not arrays.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import jax
import jax.numpy as jnp
from flax import struct

from navjax.agents.policy import PolicyBundle

EPISODE_SUMS = ("episodes", "success", "return", "length")
"""Chunk metrics that are sums over the episodes that ended (divided by `episodes` on the host)."""

COUNTS = ("nan_resets",)
"""Chunk metrics that are plain counts: worlds reset because their state went non-finite."""


def world_field(**kwargs) -> Any:
    """A state field whose array leaves have the world (or replay shard) axis first: split over devices."""
    return struct.field(metadata={"axis": "world"}, **kwargs)


def optimiser_field(**kwargs) -> Any:
    """A state field that is optimiser progress rather than something learned: an optax state
    (its step count drives the learning-rate schedule) or an update counter (exploration and
    delay schedules). A run started from another (`--init-from`) takes these fresh unless told
    to keep them (`with_fresh_optimisers`)."""
    return struct.field(metadata={"optimiser": True}, **kwargs)


def static_field(**kwargs) -> Any:
    """A state field that is not an array (config, network spec, env): part of the tree structure."""
    return struct.field(pytree_node=False, **kwargs)


def _is_struct(node: Any) -> bool:
    return dataclasses.is_dataclass(node) and not isinstance(node, type) and hasattr(node, "replace")


def world_axis(tree: Any) -> Any:
    """A tree of bools shaped like `tree`, True where a leaf's leading axis is the world axis: the
    non-empty, non-scalar leaves under a `world_field`; every other leaf is replicated."""

    def mark(node: Any) -> Any:
        if not _is_struct(node):
            return False
        return node.replace(**{f.name: (leading_axis_is_worlds if f.metadata.get("axis") == "world" else world_axis)(
            getattr(node, f.name)) for f in dataclasses.fields(node) if f.metadata.get("pytree_node", True)})

    return jax.tree.map(mark, tree, is_leaf=_is_struct)


def leading_axis_is_worlds(tree: Any) -> Any:
    """`world_axis` for a subtree whose every array has worlds first (zero-size and scalar leaves
    excepted: those stay replicated, e.g. an empty scenario's (N, 0, 2) obstacles)."""
    return jax.tree.map(lambda x: len(jnp.shape(x)) > 0 and math.prod(jnp.shape(x)) > 0, tree)


def with_fresh_optimisers(state: Any, fresh: Any) -> Any:
    """`state` with every `optimiser_field` anywhere in it taken from `fresh` (a state of the same
    structure, e.g. a new run's initial one); networks, normaliser and the rest kept."""
    if not _is_struct(state):
        return state
    return state.replace(**{f.name: getattr(fresh, f.name) if f.metadata.get("optimiser")
                            else with_fresh_optimisers(getattr(state, f.name), getattr(fresh, f.name))
                            for f in dataclasses.fields(state) if f.metadata.get("pytree_node", True)})


def arrays_of(node: Any) -> dict:
    """A struct's array fields by name, without its static ones (what carries from one config to another)."""
    return {f.name: getattr(node, f.name) for f in dataclasses.fields(node) if f.metadata.get("pytree_node", True)}


@dataclasses.dataclass(frozen=True)
class Agent:
    """A learner on an env, as the host driver sees it. Every callable is a module-level function."""

    name: str
    config: Any
    env: Any
    """The batched env the agent trains on."""
    start: Callable[[Any, Any, jax.Array], Any]
    """(env, config, key) -> training state."""
    train_chunk: Callable[[Any], tuple[Any, dict]]
    """state -> (state, metrics): `steps_per_chunk` env steps; metrics are scalars, the
    `EPISODE_SUMS` summed over the chunk and the rest averaged (NaN where nothing happened)."""
    policy: Callable[[Any], PolicyBundle]
    """state -> the deterministic policy that state holds."""
    steps_per_chunk: int
    total_chunks: int
    learned: Callable[[Any], Any] | None = None
    """state -> what it has learned: networks, optimiser states, normaliser (arrays only). `--init-from`
    and a change of dynamics within a run (`finetune`) carry this into a fresh state on another env."""
    with_learned: Callable[[Any, Any], Any] | None = None
    """(state, learned) -> state holding that learned part."""
    with_policy: Callable[[Any, PolicyBundle], Any] | None = None
    """(state, bundle) -> state whose policy network (and its target) and normaliser are the
    bundle's: a child run starts from its parent's kept policy this way."""
    replay: Callable[[Any], Any] | None = None
    """state -> its replay buffer, which checkpoints store as an item of its own (None: on-policy)."""
    with_replay: Callable[[Any, Any], Any] | None = None
    """(state, buffer) -> state holding that buffer."""

    def init(self, key: jax.Array) -> Any:
        """key -> one seed's training state."""
        return self.start(self.env, self.config, key)

    def world_axis(self, state: Any) -> Any:
        return world_axis(state)

    @property
    def state_shape(self) -> Any:
        """Shapes and dtypes of one seed's `init` state, traced once per equal agent (an MJX env's
        reset takes seconds): jit's trace cache holds it."""
        return _state_shape(self, jax.random.PRNGKey(0))


def _init_one(agent: Agent, key: jax.Array) -> Any:
    return agent.init(key)


_state_shape = jax.jit(_init_one, static_argnums=0).eval_shape


def episode_metrics(info: dict) -> dict[str, jax.Array]:
    """Sums over worlds of the episodes that ended this step (see `navjax.wrappers`)."""
    zero = jnp.zeros(())
    if "episode" not in info:
        return {k: zero for k in EPISODE_SUMS + COUNTS}
    ep = info["episode"]
    done = ep["done"]
    return {"episodes": jnp.sum(done), "success": jnp.sum(done * ep["success"]),
            "return": jnp.sum(done * ep["return"]), "length": jnp.sum(done * ep["length"]),
            "nan_resets": jnp.sum(info.get("nan_reset", zero))}


def reduce_chunk(metrics: dict[str, jax.Array]) -> dict[str, jax.Array]:
    """Per-iteration metrics of a chunk -> one scalar each: episode sums add up, every other metric
    is the mean of its non-NaN entries (a loss is NaN in iterations that did not compute it)."""
    return {k: jnp.sum(v) if k in EPISODE_SUMS + COUNTS else jnp.nanmean(v) for k, v in metrics.items()}


def check_positive(config: Any, *names: str) -> None:
    """One-line ValueError naming the first of `names` that is below 1."""
    for name in names:
        value = getattr(config, name)
        if value < 1:
            raise ValueError(f"{name.replace('_', '-')}={value}; must be >= 1")


def check_divisible(config: Any, devices: int, *names: str) -> None:
    for name in names:
        value = getattr(config, name)
        if value % devices:
            raise ValueError(f"{name.replace('_', '-')}={value} does not divide by the {devices} devices")
