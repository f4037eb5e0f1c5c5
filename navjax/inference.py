"""Deterministic, jit-compiled policy inference from a training run's checkpoint.

    policy = load_policy("runs/td3-arena-...")        # a run dir or its checkpoints/ folder
    action = policy(obs)                              # obs (44,) -> (2,), or (N, 44) -> (N, 2)
    export("runs/td3-arena-...", "td3.jaxexport")     # serialized jax.export artifact
    policy = load_exported("td3.jaxexport")           # runs without navjax's network code

`load_policy` reads the checkpoint's `meta` item (algorithm, the policy's `NetworkSpec`,
observation and action layouts, env config), restores its `policy` item into a
`navjax.agents.policy.PolicyBundle` and returns a `LoadedPolicy`: a callable that runs `bundle.act`
(normalise when the run did, apply the registered network kind, return the deterministic action
in [-1, 1]^A), with the checkpoint's meta, step and source beside it. Loaded and exported policies
are plain `obs -> action` callables, so every consumer of a `navjax.policies.Policy` takes them
(jitted rollouts play a loaded one through its bundle). A run trained with `--seeds K` holds K
policies: `load_policy(run, seed=i)` picks one. A wrong-shaped observation raises
`ObservationError` with one line naming the expected shapes; a missing or corrupt checkpoint
raises `navjax.checkpoint.CheckpointError`. For the lowest single-observation latency on the CPU
call `low_latency_cpu()` first (see there).

New network kinds are registered in one place, `navjax.agents.policy.register_policy_kind`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from navjax import checkpoint as ckpt
from navjax.agents import policy as policy_lib
from navjax.agents.policy import NetworkSpec, PolicyBundle
from navjax.policies import Policy, act_of


class ObservationError(ValueError):
    """An observation whose shape does not match the policy's layout (one-line message)."""


def check_observation(obs: Any, size: int) -> Any:
    """`obs` as float32 (size,) or (N, size); anything else raises a one-line ObservationError.

    numpy input stays numpy: the jitted call transfers it, faster than `jnp.asarray` would."""
    if not isinstance(obs, (np.ndarray, jax.Array)):
        obs = np.asarray(obs, np.float32)
    shape = obs.shape
    if not (len(shape) in (1, 2) and shape[-1] == size and (len(shape) == 1 or shape[0] >= 1)):
        raise ObservationError(f"observation of shape {tuple(shape)}: expected ({size},) or (N, {size})")
    if obs.dtype != np.float32:
        obs = obs.astype(np.float32) if isinstance(obs, np.ndarray) else obs.astype(jnp.float32)
    return obs


def _as_batch(fn: Callable, obs_size: int, action_size: int) -> Callable:
    """fn on (N, O) batches, applied to (O,) or (N, O): one obs runs as a batch of one, so both
    paths (and the exported artifact) compute with the same (N, O) x (O, H) products."""

    def call(obs):
        return fn(obs.reshape(-1, obs_size)).reshape(obs.shape[:-1] + (action_size,))

    return call


# -- the policy -----------------------------------------------------------------------------------


def read_bundle_template(path: str | Path, step: int | None = None) -> tuple[int, dict, PolicyBundle]:
    """(step, meta, zero bundle shaped like the stored one, seed axis included) of a checkpoint."""
    step, meta = ckpt.read_meta(path, step)
    folder = ckpt.checkpoint_dir(path) / str(step)
    try:
        network = NetworkSpec.from_json(meta["network"])
        policy_lib.policy_kind(network.kind)
    except (KeyError, TypeError) as error:
        raise ckpt.CheckpointError(f"checkpoint {folder} has no policy network description ({error})") from None
    except ValueError as error:
        raise ckpt.CheckpointError(f"checkpoint {folder} has {error}") from None
    observation, action = policy_lib.layouts_from_json(meta.get("observation_layout"), meta.get("action_layout"),
                                                       network)
    bundle = policy_lib.template(network, observation, action)
    seeds = int(meta.get("seeds") or 1)
    if seeds > 1:
        bundle = jax.tree.map(lambda x: jnp.zeros((seeds,) + x.shape, x.dtype), bundle)
    return step, meta, bundle


class LoadedPolicy:
    """A deterministic policy restored from a checkpoint: `policy(obs) -> action`.

    Takes one observation (O,) or a batch (N, O) (numpy or jax, cast to float32) and returns the
    action (A,) or (N, A) as a jax array, from one jit-compiled function (compiled once per input
    shape). `bundle` is the `PolicyBundle`; `observation_layout` / `action_layout` name the
    vector entries.
    """

    def __init__(self, bundle: PolicyBundle, meta: dict | None = None, step: int = 0, source: str = "",
                 seed: int = 0):
        self.bundle, self.meta, self.step, self.source, self.seed = bundle, meta or {}, step, source, seed
        # The parameters are closed over (compile-time constants), as in the exported artifact:
        # the same program, so the same actions, and a cheaper call than passing the pytree.
        self._jitted = jax.jit(_as_batch(bundle.act, self.observation_size, self.action_size))

    observation_size = property(lambda self: self.bundle.network.observation_size)
    action_size = property(lambda self: self.bundle.network.action_size)
    network = property(lambda self: self.bundle.network)
    algorithm = property(lambda self: str(self.meta.get("algorithm", "policy")))
    observation_layout = property(lambda self: self.bundle.observation.to_json())
    action_layout = property(lambda self: self.bundle.action.to_json())

    def __call__(self, obs: Any) -> jax.Array:
        return self._jitted(check_observation(obs, self.observation_size))

    def __repr__(self) -> str:
        encoder = " after a cnn encoder" if self.network.option("encoder") == "cnn" else ""
        return (f"LoadedPolicy({self.algorithm}, {self.network.kind} {list(self.network.hidden)}{encoder}, "
                f"obs {self.observation_size} -> action {self.action_size}, step {self.step}, {self.source})")


def load_policy(run_dir_or_checkpoint: str | Path, step: int | None = None, seed: int = 0) -> LoadedPolicy:
    """The deterministic policy of a run dir (or its `checkpoints/` folder), latest step by default;
    `seed` picks one of a `--seeds K` run's policies (0 .. K-1)."""
    path = Path(run_dir_or_checkpoint)
    if not path.exists():
        raise ckpt.CheckpointError(f"no run directory or checkpoint at {path}")
    step, meta, template = read_bundle_template(path, step)
    seeds = int(meta.get("seeds") or 1)
    if not 0 <= seed < seeds:
        raise ValueError(f"seed={seed}; this run holds {seeds} seed(s): 0..{seeds - 1}")
    bundle = jax.device_get(ckpt.restore_policy(path, template, step))
    if seeds > 1:
        bundle = jax.tree.map(lambda x: x[seed], bundle)
    return LoadedPolicy(bundle, meta, step, str(path), seed)


def low_latency_cpu() -> None:
    """Run JAX's CPU computations synchronously in the calling thread instead of handing each one
    to a worker thread (`jax_cpu_enable_async_dispatch=False`). For one observation at a time this
    removes a thread hand-off per call (about 12 µs instead of 15-45 µs for a 256 x 256 actor on a
    busy 2-core machine); batched, jitted training code loses its host/device overlap, so call it
    only in inference processes, before their first JAX computation."""
    jax.config.update("jax_cpu_enable_async_dispatch", False)


# -- jax.export -----------------------------------------------------------------------------------

EXPORT_PLATFORMS = ("cpu", "cuda")


def export(policy: str | Path | Policy, path: str | Path, platforms: Sequence[str] = EXPORT_PLATFORMS,
           observation_size: int | None = None) -> Path:
    """Write a run dir's policy, or any `navjax.policies.Policy`, as a serialized `jax.export`
    artifact: obs (b, O) -> action (b, A) float32, with a symbolic batch size b and the parameters
    baked in as constants. It runs on `platforms` (CPU and CUDA by default) with plain JAX, without
    navjax. A plain callable without an `observation_size` attribute needs `observation_size`.
    Returns the artifact's path."""
    if isinstance(policy, (str, Path)):
        policy = load_policy(policy).bundle
    size = observation_size or _observation_size(policy)
    fn = jax.jit(act_of(policy))
    (batch,) = jax.export.symbolic_shape("b")
    arg = jax.ShapeDtypeStruct((batch, size), jnp.float32)
    try:
        exported = jax.export.export(fn, platforms=tuple(platforms))(arg)
    except Exception:  # a platform whose lowering is unavailable here: fall back to this backend
        exported = jax.export.export(fn)(arg)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(exported.serialize())
    return path


def _observation_size(policy: Policy) -> int:
    if isinstance(policy, PolicyBundle):
        return policy.network.observation_size
    size = getattr(policy, "observation_size", None)
    if size is None:
        raise ValueError(f"export of {policy!r}: a plain callable needs observation_size=")
    return int(size)


class ExportedPolicy:
    """A deserialized `export` artifact: `policy(obs)` for obs (O,) or (N, O), like `LoadedPolicy`."""

    def __init__(self, exported: jax.export.Exported, source: str = ""):
        self.exported, self.source = exported, source
        self.observation_size = int(exported.in_avals[0].shape[-1])
        self.action_size = int(exported.out_avals[0].shape[-1])
        self._call = jax.jit(_as_batch(exported.call, self.observation_size, self.action_size))

    def __call__(self, obs: Any) -> jax.Array:
        return self._call(check_observation(obs, self.observation_size))

    def __repr__(self) -> str:
        return (f"ExportedPolicy(obs {self.observation_size} -> action {self.action_size}, "
                f"platforms {self.exported.platforms}, {self.source})")


def load_exported(path: str | Path) -> ExportedPolicy:
    """Load an artifact written by `export`; one-line CheckpointError if missing or unreadable."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as error:
        raise ckpt.CheckpointError(f"no exported policy at {path} ({error.__class__.__name__})") from None
    try:
        exported = jax.export.deserialize(bytearray(data))
    except Exception as error:
        raise ckpt.CheckpointError(f"{path} is not a readable jax.export artifact "
                                   f"({error.__class__.__name__})") from None
    if len(exported.in_avals) != 1 or len(exported.out_avals) != 1 or len(exported.in_avals[0].shape) != 2:
        raise ckpt.CheckpointError(f"{path} is a jax.export artifact but not an obs (b, O) -> action policy")
    return ExportedPolicy(exported, str(path))
