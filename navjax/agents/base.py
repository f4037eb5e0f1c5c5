"""The contract every learner implements, and the pieces of it the learners share.

An `Agent` is a learner as pure functions over its own training state:

    state = agent.init(key)                      # networks, optimisers, worlds, replay, PRNG key
    state, metrics = agent.train_chunk(state)    # `steps_per_chunk` env steps and their updates
    bundle = agent.policy(state)                 # the deterministic policy (a PolicyBundle)

All three are traceable (no host side effects), so the host driver (`navjax.training`) can jit
them, `vmap` them over K seeds' states, and shard the world axis over devices. `world_axis`
says which leaves of the state carry worlds (or replay shards) on their leading axis: those are
split across devices, the rest is replicated.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, Callable

import jax
import jax.numpy as jnp

from navjax.agents.policy import PolicyBundle

EPISODE_SUMS = ("episodes", "success", "return", "length")
"""Chunk metrics that are sums over the episodes that ended (divided by `episodes` on the host)."""

COUNTS = ("nan_resets",)
"""Chunk metrics that are plain counts: worlds reset because their state went non-finite."""


@dataclasses.dataclass(frozen=True)
class Agent:
    """A learner, as the host driver sees it."""

    name: str
    config: Any
    env: Any
    """The batched env the agent trains on."""
    init: Callable[[jax.Array], Any]
    """key -> training state."""
    train_chunk: Callable[[Any], tuple[Any, dict]]
    """state -> (state, metrics): `steps_per_chunk` env steps; metrics are scalars, the
    `EPISODE_SUMS` summed over the chunk and the rest averaged (NaN where nothing happened)."""
    policy: Callable[[Any], PolicyBundle]
    """state -> the deterministic policy that state holds."""
    steps_per_chunk: int
    total_chunks: int
    world_axis: Callable[[Any], Any]
    """state -> a tree of bools, True where a leaf's leading axis is the world (or replay shard) axis."""
    learned: Callable[[Any], Any] | None = None
    """state -> what it has learned: networks, optimiser states, normaliser. `--init-from` and a
    change of dynamics within a run (`finetune`) carry this into a fresh state on another env."""
    with_learned: Callable[[Any, Any], Any] | None = None
    """(state, learned) -> state holding that learned part."""
    replay: Callable[[Any], Any] | None = None
    """state -> its replay buffer, which checkpoints store as an item of its own (None: on-policy)."""
    with_replay: Callable[[Any, Any], Any] | None = None
    """(state, buffer) -> state holding that buffer."""

    @functools.cached_property
    def state_shape(self) -> Any:
        """Shapes and dtypes of one seed's `init` state, traced once (an MJX env's reset takes seconds)."""
        return jax.eval_shape(self.init, jax.random.PRNGKey(0))


def remember(cache: dict, key: Any, build: Callable[[], Any], limit: int) -> Any:
    """`cache[key]`, from `build()` on a miss (dropping the oldest entry past `limit`); an
    unhashable key builds afresh and caches nothing."""
    try:
        found = cache.get(key)
    except TypeError:
        return build()
    if found is None:
        if len(cache) >= limit:
            cache.pop(next(iter(cache)))
        found = cache[key] = build()
    return found


REUSED_AGENTS = 16
"""How many agents `reuse_agents` keeps per learner: enough for a run's two stages and a few configs."""


def reuse_agents(make: Callable[..., Agent]) -> Callable[..., Agent]:
    """`make` (a learner's `make_agent`) memoised on its arguments where they are hashable: building
    the agent again for an equal env and config (a resume, a second stage, the next run in a
    notebook or test) gives the same `Agent`, and `Program.of` then hands back its compiled
    programs instead of tracing and compiling them again. Unhashable arguments build afresh."""
    cache: dict = {}

    @functools.wraps(make)
    def reused(*args, **kwargs) -> Agent:
        key = (args, tuple(sorted(kwargs.items())), jax.device_count())
        return remember(cache, key, lambda: make(*args, **kwargs), REUSED_AGENTS)

    return reused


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


def leading_axis_is_worlds(tree: Any) -> Any:
    """`world_axis` for a subtree whose every array has worlds first (zero-size and scalar leaves
    excepted: those stay replicated, e.g. an empty scenario's (N, 0, 2) obstacles)."""
    return jax.tree.map(lambda x: len(jnp.shape(x)) > 0 and math.prod(jnp.shape(x)) > 0, tree)


def replicated(tree: Any) -> Any:
    return jax.tree.map(lambda _: False, tree)
