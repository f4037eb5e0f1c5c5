"""Deterministic, jit-compiled policy inference from a training run's checkpoint.

    policy = load_policy("runs/td3-arena-...")        # a run dir or its checkpoints/ folder
    action = policy(obs)                              # obs (44,) -> (2,), or (N, 44) -> (N, 2)
    export("runs/td3-arena-...", "td3.jaxexport")     # serialized jax.export artifact
    policy = load_exported("td3.jaxexport")           # runs without navjax's network code

`load_policy` reads the checkpoint's `meta` item (algorithm, `network` description, observation
and action sizes, env config), rebuilds the network named by `network['kind']` from the registry
`POLICY_KINDS`, restores the `policy` item ({'params': ..., 'normalizer': Normalizer}) and returns
a `Policy`: a callable that normalises the observation (when the run did), applies the network and
returns the deterministic action in [-1, 1]^A. A wrong-shaped observation raises
`ObservationError` with one line naming the expected shapes; a missing or corrupt checkpoint raises
`navjax.checkpoint.CheckpointError`. For the lowest single-observation latency on the CPU call
`low_latency_cpu()` first (see there).

A learner whose policy network is new registers a kind once:

    register_policy_kind("my_kind", lambda network, action_size: MyFlaxModule(...))

The module's `apply(params, normalised_obs)` must return the deterministic action, and its
parameter tree must flatten (in `jax.tree.leaves` order) like the `params` the learner stores.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Callable, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from navjax import checkpoint as ckpt
from navjax.agents import normalizer as norm_lib
from navjax.agents.networks import MLP, DeterministicActor


class ObservationError(ValueError):
    """An observation whose shape does not match the policy's layout (one-line message)."""


# -- network kinds --------------------------------------------------------------------------------


class TanhGaussianMean(nn.Module):
    """The deterministic action of a tanh-squashed Gaussian policy: tanh(mean).

    The MLP outputs 2*A values, the mean first (then the log std, unused here); its parameters
    are {'params': {'MLP_0': {'Dense_0': ..., ...}}}, as a module holding one `MLP` creates.
    """

    hidden: Sequence[int]
    action_size: int

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        out = MLP((*self.hidden, 2 * self.action_size))(obs)
        return jnp.tanh(out[..., : self.action_size])


POLICY_KINDS: dict[str, Callable[[dict, int], nn.Module]] = {
    # TD3 / DDPG: tanh(MLP(obs)).
    "deterministic_tanh_mlp": lambda net, a: DeterministicActor(hidden=tuple(net["hidden"]), action_size=a),
    # SAC-style: tanh(mean) of an MLP with 2*A outputs, mean first.
    "tanh_gaussian_mlp": lambda net, a: TanhGaussianMean(hidden=tuple(net["hidden"]), action_size=a),
}
"""network['kind'] -> (network meta, action size) -> flax module mapping normalised obs to the action."""


def register_policy_kind(kind: str, make_module: Callable[[dict, int], nn.Module]) -> None:
    """Teach `load_policy` a new `network['kind']` (see the module docstring)."""
    POLICY_KINDS[kind] = make_module


# -- layouts --------------------------------------------------------------------------------------


def observation_layout(meta: dict) -> dict[str, Any]:
    """Named slices of the observation vector, from the checkpoint's meta (see `navjax.env`)."""
    size = int(meta["observation_size"])
    lidar = meta.get("env_config", {}).get("lidar", {})
    rays = int(lidar.get("num_rays", size - 4))
    if rays + 4 != size:
        return {"size": size}
    return {
        "size": size,
        "lidar": [0, rays],
        "lidar_fov": lidar.get("fov", 2 * math.pi),
        "lidar_range_max": lidar.get("range_max"),
        "goal_distance": rays,
        "heading_error": rays + 1,
        "previous_v": rays + 2,
        "previous_omega": rays + 3,
        "scaling": "lidar / range_max, goal distance / arena diagonal (clipped to 1), heading error / pi, "
                   "previous v / v_max, previous omega / omega_max",
    }


def action_layout(meta: dict) -> dict[str, Any]:
    robot = meta.get("env_config", {}).get("robot", {})
    return {
        "size": int(meta["action_size"]),
        "range": [-1.0, 1.0],
        "v": "action[0]: -1 -> v_min, +1 -> v_max" + (
            f" ({robot['v_min']}..{robot['v_max']} m/s)" if "v_max" in robot else ""),
        "omega": "action[1] * omega_max" + (f" ({robot['omega_max']} rad/s)" if "omega_max" in robot else ""),
    }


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


@dataclasses.dataclass(frozen=True)
class PolicySpec:
    """What a checkpoint says about its policy: enough to rebuild and describe it."""

    algorithm: str
    kind: str
    network: dict
    observation_size: int
    action_size: int
    normalize_obs: bool
    step: int
    meta: dict


def read_spec(path: str | Path, step: int | None = None) -> PolicySpec:
    """The policy description of a checkpoint (latest step by default); one-line errors."""
    step, meta = ckpt.read_meta(path, step)
    network = meta.get("network") or {}
    kind = network.get("kind")
    folder = ckpt.checkpoint_dir(path) / str(step)
    for field in ("observation_size", "action_size"):
        if not isinstance(meta.get(field), int):
            raise ckpt.CheckpointError(f"checkpoint {folder} has no {field} in its meta")
    if kind not in POLICY_KINDS:
        raise ckpt.CheckpointError(f"checkpoint {folder} has policy network kind {kind!r}; "
                                   f"known kinds: {', '.join(sorted(POLICY_KINDS))}")
    return PolicySpec(algorithm=str(meta.get("algorithm")), kind=kind, network=network,
                      observation_size=meta["observation_size"], action_size=meta["action_size"],
                      normalize_obs=bool(network.get("normalize_obs", False)), step=step, meta=meta)


def policy_module(spec: PolicySpec) -> nn.Module:
    return POLICY_KINDS[spec.kind](spec.network, spec.action_size)


def policy_template(spec: PolicySpec) -> dict:
    """Shapes of the stored policy item {'params', 'normalizer'} (for orbax's restore)."""
    module = policy_module(spec)
    params = jax.eval_shape(module.init, jax.random.PRNGKey(0), jnp.zeros((1, spec.observation_size)))
    params = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), params)
    return {"params": params, "normalizer": norm_lib.init(spec.observation_size)}


def make_apply(spec: PolicySpec) -> Callable[[dict, jax.Array], jax.Array]:
    """(policy item, raw obs (..., O)) -> action (..., A): normalise (if the run did), apply."""
    module = policy_module(spec)

    def apply(item, obs):
        norm = item["normalizer"] if spec.normalize_obs else None
        return module.apply(item["params"], norm_lib.apply(norm, obs))

    return apply


class Policy:
    """A deterministic policy restored from a checkpoint: `policy(obs) -> action`.

    Takes one observation (O,) or a batch (N, O) (numpy or jax, cast to float32) and returns the
    action (A,) or (N, A) as a jax array, from one jit-compiled function (compiled once per input
    shape). `observation_layout` / `action_layout` name the vector entries.
    """

    def __init__(self, spec: PolicySpec, item: dict, source: str = ""):
        self.spec, self.item, self.source = spec, item, source
        self.apply = make_apply(spec)
        # The parameters are closed over (compile-time constants), as in the exported artifact:
        # the same program, so the same actions, and a cheaper call than passing the pytree.
        self._jitted = jax.jit(_as_batch(self.batched, spec.observation_size, spec.action_size))

    observation_size = property(lambda self: self.spec.observation_size)
    action_size = property(lambda self: self.spec.action_size)
    algorithm = property(lambda self: self.spec.algorithm)
    step = property(lambda self: self.spec.step)
    meta = property(lambda self: self.spec.meta)
    observation_layout = property(lambda self: observation_layout(self.spec.meta))
    action_layout = property(lambda self: action_layout(self.spec.meta))

    def __call__(self, obs: Any) -> jax.Array:
        return self._jitted(check_observation(obs, self.spec.observation_size))

    def batched(self, obs: jax.Array) -> jax.Array:
        """`self(obs)` without the shape check, for use inside other jitted code."""
        return self.apply(self.item, obs)

    def __repr__(self) -> str:
        return (f"Policy({self.spec.algorithm}, {self.spec.kind} {self.spec.network.get('hidden')}, "
                f"obs {self.observation_size} -> action {self.action_size}, step {self.step}, {self.source})")


def load_policy(run_dir_or_checkpoint: str | Path, step: int | None = None) -> Policy:
    """The deterministic policy of a run dir (or its `checkpoints/` folder), latest step by default."""
    path = Path(run_dir_or_checkpoint)
    if not path.exists():
        raise ckpt.CheckpointError(f"no run directory or checkpoint at {path}")
    spec = read_spec(path, step)
    item = ckpt.restore_policy(path, policy_template(spec), spec.step)
    return Policy(spec, item, str(path))


def low_latency_cpu() -> None:
    """Run JAX's CPU computations synchronously in the calling thread instead of handing each one
    to a worker thread (`jax_cpu_enable_async_dispatch=False`). For one observation at a time this
    removes a thread hand-off per call (about 12 µs instead of 15-45 µs for a 256 x 256 actor on a
    busy 2-core machine); batched, jitted training code loses its host/device overlap, so call it
    only in inference processes, before their first JAX computation."""
    jax.config.update("jax_cpu_enable_async_dispatch", False)


# -- jax.export -----------------------------------------------------------------------------------

EXPORT_PLATFORMS = ("cpu", "cuda")


def export(run_dir: str | Path | Policy, path: str | Path, platforms: Sequence[str] = EXPORT_PLATFORMS) -> Path:
    """Write the policy as a serialized `jax.export` artifact: obs (b, O) -> action (b, A) float32,
    with a symbolic batch size b and the parameters baked in as constants. It runs on `platforms`
    (CPU and CUDA by default) with plain JAX, without navjax. Returns the artifact's path."""
    policy = run_dir if isinstance(run_dir, Policy) else load_policy(run_dir)
    fn = jax.jit(policy.batched)
    (batch,) = jax.export.symbolic_shape("b")
    arg = jax.ShapeDtypeStruct((batch, policy.observation_size), jnp.float32)
    try:
        exported = jax.export.export(fn, platforms=tuple(platforms))(arg)
    except Exception:  # a platform whose lowering is unavailable here: fall back to this backend
        exported = jax.export.export(fn)(arg)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(exported.serialize())
    return path


class ExportedPolicy:
    """A deserialized `export` artifact: `policy(obs)` for obs (O,) or (N, O), like `Policy`."""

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
