"""The one policy artifact, `PolicyBundle`, and the one registry of policy network kinds.

A learner's `policy(state)` returns a `PolicyBundle`: the network spec, its parameters, the
observation normaliser and the observation and action layouts. Checkpoints store it, the
evaluator plays it, `navjax.inference` loads it and `jax.export` exports it; all of them call
`bundle.act(obs)`, which runs the same flax module the learner trained.

A network kind is registered once, in `POLICY_KINDS`: how to build its module from a
`NetworkSpec` and how to read the deterministic action from that module's output. The learners
build their actor through `build_module(spec)`, so a new kind (a discrete argmax head) is added
here and nowhere else. Any kind can read an image slice of the observation through a CNN encoder
(`encoder_options`, `encoder_of`: options of the spec, so they travel with checkpoints).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct

from navjax.agents import normalizer as norm_lib
from navjax.agents.networks import (LOG_STD_MAX, LOG_STD_MIN, CNNEncoder, DeterministicActor, QNetwork,
                                    TanhGaussianActor)


@dataclasses.dataclass(frozen=True)
class NetworkSpec:
    """What it takes to rebuild a policy network: its kind, sizes and kind-specific options."""

    kind: str
    hidden: tuple[int, ...]
    observation_size: int
    action_size: int
    normalize_obs: bool = False
    options: tuple[tuple[str, Any], ...] = ()
    """Kind-specific settings as (name, value) pairs, e.g. the log-std bounds of a Gaussian head."""

    def option(self, name: str, default: Any = None) -> Any:
        return dict(self.options).get(name, default)

    def to_json(self) -> dict:
        return {"kind": self.kind, "hidden": list(self.hidden), "observation_size": self.observation_size,
                "action_size": self.action_size, "normalize_obs": self.normalize_obs,
                "options": {k: v for k, v in self.options}}

    @classmethod
    def from_json(cls, data: dict) -> "NetworkSpec":
        return cls(kind=str(data["kind"]), hidden=tuple(int(h) for h in data["hidden"]),
                   observation_size=int(data["observation_size"]), action_size=int(data["action_size"]),
                   normalize_obs=bool(data.get("normalize_obs", False)),
                   options=tuple(sorted((k, _frozen(v)) for k, v in (data.get("options") or {}).items())))


def _frozen(value: Any) -> Any:
    """JSON lists back to the tuples a spec holds (a spec is hashed as a static jit argument)."""
    return tuple(_frozen(v) for v in value) if isinstance(value, list) else value


class PolicyKind(NamedTuple):
    """A registered network kind."""

    build: Callable[[NetworkSpec], nn.Module]
    """spec -> the flax module the learner trains (and inference re-creates)."""
    act: Callable[[nn.Module, Any, jax.Array], jax.Array]
    """(module, params, normalised obs (N, O)) -> deterministic action (N, A)."""


ENCODERS = ("mlp", "cnn")
"""What a network reads the observation with: `mlp` the whole flat vector; `cnn` the image slice
of the observation layout (the `grid40` occupancy grid) through `networks.GridEncoder` first."""


@dataclasses.dataclass(frozen=True)
class EncoderConfig:
    """The encoder settings every learner's config shares (it inherits them from here)."""

    encoder: str = "mlp"
    """`mlp`: every network reads the flat observation. `cnn`: the occupancy grid of
    `--env observation_kind=grid40` goes through a small CNN first (3 x 3 stride-2 convolutions,
    a dense layer; `navjax.agents.networks.GridEncoder`), in the policy and in every critic or
    value network, each with its own encoder."""
    encoder_channels: tuple[int, ...] = (16, 32, 32)
    """Output channels of the CNN's convolutions (one per layer); `encoder=cnn` only."""
    encoder_features: int = 128
    """Width of the CNN's dense layer; `encoder=cnn` only."""


def encoder_options(encoder: str, observation: "ObservationLayout | None", channels: tuple[int, ...] = (16, 32, 32),
                    features: int = 128) -> tuple[tuple[str, Any], ...]:
    """NetworkSpec options of a learner's `encoder` setting; the image's place and shape come from the
    env's observation layout (`layouts_of`), never from the caller. One-line ValueError for an
    unknown encoder or an observation without an image."""
    if encoder not in ENCODERS:
        raise ValueError(f"encoder={encoder!r}; allowed: {', '.join(map(repr, ENCODERS))}")
    if encoder == "mlp":
        return ()
    if observation is None or observation.grid is None:
        raise ValueError("encoder='cnn' needs an observation with an occupancy grid (e.g. --env observation_kind=grid40); "
                         "this env's has none")
    channels = tuple(int(c) for c in channels)
    if not channels or min(channels) < 1 or features < 1:
        raise ValueError(f"encoder-channels={list(channels)}, encoder-features={features}; need at least one "
                         f"conv layer, every width >= 1")
    fixed = (("fixed_channels", tuple(int(c) for c in observation.fixed_channels)),) if observation.fixed_channels else ()
    implicit = (("implicit_polar", True),) if observation.implicit_polar else ()
    return (("conv_channels", channels), ("conv_features", int(features)), ("encoder", "cnn"),
            *fixed, ("grid", tuple(int(g) for g in observation.grid)), *implicit)


def encoder_of(spec: "NetworkSpec") -> CNNEncoder | None:
    """The CNN encoder a spec's options describe (None: the MLP reads the vector); the learners build
    their critics with it too, so every network of a learner reads the observation the same way."""
    if spec.option("encoder", "mlp") != "cnn":
        return None
    return CNNEncoder(grid=tuple(spec.option("grid")), channels=tuple(spec.option("conv_channels", (16, 32, 32))),
                      features=int(spec.option("conv_features", 128)),
                      fixed_channels=tuple(spec.option("fixed_channels", ())),
                      implicit_polar=bool(spec.option("implicit_polar", False)))


POLICY_KINDS: dict[str, PolicyKind] = {
    # TD3 / DDPG: tanh(MLP(obs)).
    "deterministic_tanh_mlp": PolicyKind(
        build=lambda s: DeterministicActor(hidden=s.hidden, action_size=s.action_size, encoder=encoder_of(s)),
        act=lambda module, params, obs: module.apply(params, obs)),
    # SAC / PPO: a tanh-squashed Gaussian; the deterministic action is tanh(mean).
    "tanh_gaussian_mlp": PolicyKind(
        build=lambda s: TanhGaussianActor(hidden=s.hidden, action_size=s.action_size,
                                          log_std_min=s.option("log_std_min", LOG_STD_MIN),
                                          log_std_max=s.option("log_std_max", LOG_STD_MAX), encoder=encoder_of(s)),
        act=lambda module, params, obs: module.deterministic(params, obs)),
    # DQN: Q-values for a table of env actions (option `actions`, K rows of action_size); the
    # policy plays the row of the largest Q-value.
    "discrete_q_mlp": PolicyKind(
        build=lambda s: QNetwork(hidden=s.hidden, num_actions=len(s.option("actions")),
                                 dueling=bool(s.option("dueling", False)), actions=s.option("actions"),
                                 cells=int(s.option("cells", 0)), initial_q=float(s.option("initial_q", 0.0)),
                                 encoder=encoder_of(s)),
        act=lambda module, params, obs: module.greedy(params, obs)),
}


def register_policy_kind(kind: str, build: Callable[[NetworkSpec], nn.Module],
                         act: Callable[[nn.Module, Any, jax.Array], jax.Array]) -> None:
    """Add a network kind; learners and inference then build it through `build_module`."""
    POLICY_KINDS[kind] = PolicyKind(build, act)


def policy_kind(kind: str) -> PolicyKind:
    if kind not in POLICY_KINDS:
        raise ValueError(f"policy network kind {kind!r}; known kinds: {', '.join(sorted(POLICY_KINDS))}")
    return POLICY_KINDS[kind]


def build_module(spec: NetworkSpec) -> nn.Module:
    return policy_kind(spec.kind).build(spec)


# -- layouts ----------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class ObservationLayout:
    """Named slices `(name, start, stop)` of the observation vector and how each is scaled."""

    size: int
    slices: tuple[tuple[str, int, int], ...] = ()
    scaling: str = ""
    lidar_fov: float | None = None
    lidar_range_max: float | None = None
    grid: tuple[int, int, int, int] | None = None
    """(start, height, width, channels) of an image inside the vector, stored row-major (H, W, C):
    the occupancy grid of `observation_kind="grid40"`, which a CNN encoder reads."""
    fixed_channels: tuple[int, ...] = ()
    """Channels of `grid` that hold the same values in every observation (the grid's cell distance
    and angle with `polar_channels="fixed"`): a CNN encoder convolves them once per batch."""
    implicit_polar: bool = False
    """The grid's distance and angle channels are left out (`polar_channels="implicit"`): a CNN
    encoder appends them."""

    def to_json(self) -> dict:
        out = {"size": self.size, **{name: [a, b] if b - a > 1 else a for name, a, b in self.slices},
               "scaling": self.scaling, "lidar_fov": self.lidar_fov, "lidar_range_max": self.lidar_range_max}
        if self.grid is not None:
            out["grid"] = list(self.grid)
        if self.fixed_channels:
            out["fixed_channels"] = list(self.fixed_channels)
        if self.implicit_polar:
            out["implicit_polar"] = True
        return out


@dataclasses.dataclass(frozen=True)
class ActionLayout:
    """A continuous action in [-1, 1]^size and the physical command each entry maps to."""

    size: int
    names: tuple[str, ...] = ()
    low: tuple[float, ...] = ()
    high: tuple[float, ...] = ()
    """Physical values at action -1 and +1 (e.g. m/s and rad/s for (v, omega))."""

    def to_json(self) -> dict:
        out = {"size": self.size, "range": [-1.0, 1.0]}
        for name, lo, hi in zip(self.names, self.low, self.high):
            out[name] = {"at_minus_1": lo, "at_plus_1": hi}
        return out


def layouts_of(env: Any) -> tuple[ObservationLayout, ActionLayout]:
    """The layouts of a navjax env (or of the navjax env inside a batched one); sizes only for
    other brax envs."""
    inner = getattr(env, "env", env)
    config = getattr(inner, "config", None)
    lidar = getattr(config, "lidar", None)
    obs_size, action_size = int(env.observation_size), int(env.action_size)
    if lidar is None or getattr(config, "observation_size", None) != obs_size:
        return ObservationLayout(obs_size), ActionLayout(action_size)
    robot, tail = config.robot, getattr(config, "tail_size", 4)
    lead = obs_size - tail
    if getattr(config, "observation_tail", "navjax") == "paper000":
        names = ("goal_distance", "sin_heading_error", "cos_heading_error", "previous_v", "previous_omega",
                 "earlier_v", "earlier_omega")
        scaling = ("goal distance / scale (clipped to 1), sin and cos of the heading error, the last two commands "
                   "(newest first) as v / v_max, omega / omega_max")
    else:
        names = ("goal_distance", "heading_error", "previous_v", "previous_omega")
        scaling = ("goal distance / arena diagonal (clipped to 1), heading error / pi, previous v / v_max, "
                   "previous omega / omega_max")
        if getattr(config, "observation_tail", "navjax") == "pose":
            k = int(getattr(config, "pose_frequencies", 0))
            encoding = tuple(f"{trig}_{2**j}pi_{u}" for u in ("x", "y", "goal_x", "goal_y") for j in range(k)
                             for trig in ("sin", "cos"))
            names = ("x", "y", "cos_heading", "sin_heading", "goal_x", "goal_y") + encoding + names
            scaling = ("footprint x and y / half_extent, cos and sin of the heading, goal x and y / half_extent, "
                       + (f"sin and cos of 2^j pi times each of those four, j < {k}, " if k else "") + scaling)
    features = tuple((name, lead + i, lead + i + 1) for i, name in enumerate(names))
    visits = int(getattr(config, "visit_cells", 0))
    if visits:  # the visit map ends the tail
        features += (("visit_map", lead + len(names), obs_size),)
        scaling += (f", then the visit map {visits} x {visits} over the arena (row-major over x, y; 1 where the "
                    "footprint centre has been this episode, else 0)")
    if getattr(config, "observation_kind", "lidar") == "grid40":
        cells, grid = config.occupancy.cells, config.occupancy
        implicit = grid.polar_channels == "implicit"
        channels = "occupancy probability" + (", visited (0 / 1)" if grid.memory == "episode" else "") + \
            ("" if implicit else ", cell distance / half diagonal, cell angle / pi")
        observation = ObservationLayout(
            size=obs_size, slices=(("occupancy_grid", 0, lead),) + features,
            scaling=f"occupancy grid {cells} x {cells} x {grid.channels} (x ahead, y left, channel; row-major): "
                    f"{channels} (navjax.sensors.occupancy" + ("; distance and angle left out" if implicit else "") + "); "
                    + scaling,
            lidar_fov=float(lidar.fov), lidar_range_max=float(lidar.range_max), grid=(0, cells, cells, grid.channels),
            fixed_channels=(grid.channels - 2, grid.channels - 1) if grid.polar_channels == "fixed" else (),
            implicit_polar=implicit)
    else:
        observation = ObservationLayout(
            size=obs_size, slices=(("lidar", 0, lead),) + features, scaling="lidar / range_max, " + scaling,
            lidar_fov=float(lidar.fov), lidar_range_max=float(lidar.range_max))
    action = ActionLayout(size=action_size, names=("v", "omega"), low=(robot.v_min, -robot.omega_max),
                          high=(robot.v_max, robot.omega_max))
    return observation, action


# -- the bundle -------------------------------------------------------------------------------------


@struct.dataclass
class PolicyBundle:
    """A deterministic policy: `bundle.act(obs (N, O)) -> action (N, A)` in [-1, 1]^A.

    `params` and `normalizer` are arrays (a pytree); the spec and layouts are static, so a
    bundle passed into a jitted function compiles once per network spec."""

    params: Any
    normalizer: norm_lib.Normalizer
    network: NetworkSpec = struct.field(pytree_node=False)
    observation: ObservationLayout = struct.field(pytree_node=False)
    action: ActionLayout = struct.field(pytree_node=False)

    def act(self, obs: jax.Array) -> jax.Array:
        norm = self.normalizer if self.network.normalize_obs else None
        module = build_module(self.network)
        return policy_kind(self.network.kind).act(module, self.params, norm_lib.apply(norm, obs))

    def meta(self) -> dict:
        """JSON description (what checkpoints store beside the arrays)."""
        return {"network": self.network.to_json(), "observation_layout": self.observation.to_json(),
                "action_layout": self.action.to_json()}


def template(network: NetworkSpec, observation: ObservationLayout | None = None,
             action: ActionLayout | None = None) -> PolicyBundle:
    """A zero-valued bundle of the right shapes (what a checkpoint restore fills)."""
    module = build_module(network)
    shapes = jax.eval_shape(module.init, jax.random.PRNGKey(0), jnp.zeros((1, network.observation_size)))
    return PolicyBundle(params=jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes),
                        normalizer=norm_lib.init(network.observation_size), network=network,
                        observation=observation or ObservationLayout(network.observation_size),
                        action=action or ActionLayout(network.action_size))


def layouts_from_json(observation: dict | None, action: dict | None, network: NetworkSpec
                      ) -> tuple[ObservationLayout, ActionLayout]:
    """Inverse of the layouts' `to_json` (for bundles restored from a checkpoint)."""
    observation = observation or {}
    reserved = {"size", "scaling", "lidar_fov", "lidar_range_max", "grid", "fixed_channels", "implicit_polar"}
    slices = []
    for name, where in observation.items():
        if name in reserved:
            continue
        start, stop = (where[0], where[1]) if isinstance(where, list) else (where, where + 1)
        slices.append((name, int(start), int(stop)))
    grid = observation.get("grid")
    obs = ObservationLayout(size=network.observation_size, slices=tuple(sorted(slices, key=lambda s: s[1])),
                            scaling=observation.get("scaling", ""), lidar_fov=observation.get("lidar_fov"),
                            lidar_range_max=observation.get("lidar_range_max"),
                            grid=None if grid is None else tuple(int(g) for g in grid),
                            fixed_channels=tuple(int(c) for c in observation.get("fixed_channels", ())),
                            implicit_polar=bool(observation.get("implicit_polar", False)))
    action = action or {}
    names = tuple(k for k, v in action.items() if isinstance(v, dict))
    act = ActionLayout(size=network.action_size, names=names,
                       low=tuple(float(action[n]["at_minus_1"]) for n in names),
                       high=tuple(float(action[n]["at_plus_1"]) for n in names))
    return obs, act
