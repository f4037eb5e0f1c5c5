"""Flax MLPs for actors and critics, and the CNN encoder any of them can put in front.

Every network here takes the flat observation vector. With `encoder` (a `CNNEncoder`, set from a
learner's `encoder="cnn"` through `navjax.agents.policy.encoder_options`) the image slice the
observation layout names (the `grid40` occupancy grid) goes through `GridEncoder` first: strided
convolutions, then a dense layer, whose features are concatenated with the vector's other
entries and fed to the same MLP as before. Without it a network's parameters are what they always
were, so older checkpoints load unchanged.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from navjax.sensors import occupancy


class MLP(nn.Module):
    """Dense layers with ReLU between them (LayerNorm before each ReLU with `layer_norm`); no
    activation after the last."""

    features: Sequence[int]
    layer_norm: bool = False

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for i, width in enumerate(self.features):
            x = nn.Dense(width)(x)
            if i < len(self.features) - 1:
                x = nn.relu(nn.LayerNorm()(x) if self.layer_norm else x)
        return x


@dataclasses.dataclass(frozen=True)
class CNNEncoder:
    """Where the image lies in the observation vector and the conv net that reads it."""

    grid: tuple[int, int, int, int]
    """(start, height, width, channels) of the image, stored row-major (H, W, C) from `start`
    (`ObservationLayout.grid`)."""
    channels: tuple[int, ...] = (16, 32, 32)
    """Output channels of the 3 x 3, stride-2 convolutions (ReLU after each): 40 x 40 -> 20 -> 10 -> 5."""
    features: int = 128
    """Width of the dense layer (ReLU) after the flattened convolutions."""
    fixed_channels: tuple[int, ...] = ()
    """The image's last channels, if they are the same in every observation of a batch
    (`ObservationLayout.fixed_channels`: the grid's cell distance and angle). The first convolution
    takes them from the batch's first image and, on the CPU, computes their share once for all: the
    same function for such inputs, with a third of the first layer's work for the 3-channel grid."""
    implicit_polar: bool = False
    """The observation left the grid's distance and angle channels out (`polar_channels="implicit"`):
    the encoder appends them (`occupancy.polar_cells`) after the image's channels, as `fixed` would hold them."""


CONV_IMPLEMENTATION = "auto"
"""How `StridedConv` computes its convolution: `patches` (the 3 x 3 neighbourhoods gathered by
strided slices, then one matrix product, channels-first), `lax` (`jax.lax.conv_general_dilated`,
channels-last), or `auto`: `patches` on the CPU, `lax` elsewhere (cuDNN and TPU convolutions are
fast). Both compute the same function of the same parameters. It is read when a network is traced
(benchmarks and tests set it to compare the two; a jitted function traced before keeps its own)."""


def conv_implementation() -> str:
    if CONV_IMPLEMENTATION == "auto":
        return "patches" if jax.default_backend() == "cpu" else "lax"
    return CONV_IMPLEMENTATION


def same_padding(size: int, stride: int = 2, kernel: int = 3) -> tuple[int, int]:
    """(low, high) padding of one spatial axis for a `SAME` convolution (XLA's and flax's rule)."""
    out = -(-size // stride)
    total = max((out - 1) * stride + kernel - size, 0)
    return total // 2, total - total // 2


def patches(x: jax.Array, stride: int = 2, kernel: int = 3) -> jax.Array:
    """Channels-first images (C, N, H, W) -> (kernel^2 C, N H' W'): column m holds output cell m's
    `SAME`-padded kernel x kernel neighbourhood, rows ordered (row, column, channel) as a flax / HWIO
    kernel reshaped to (kernel^2 C, features); H' = ceil(H / stride)."""
    channels, n, height, width = x.shape
    out_h, out_w = -(-height // stride), -(-width // stride)
    x = jnp.pad(x, ((0, 0), (0, 0), same_padding(height, stride, kernel), same_padding(width, stride, kernel)))
    taps = [x[:, :, i:i + stride * (out_h - 1) + 1:stride, j:j + stride * (out_w - 1) + 1:stride]
            for i in range(kernel) for j in range(kernel)]
    return jnp.stack(taps).reshape(kernel * kernel * channels, n * out_h * out_w)


class StridedConv(nn.Module):
    """A 3 x 3, stride-2, `SAME` convolution with bias: `nn.Conv(features, (3, 3), strides=(2, 2),
    padding="SAME")`'s parameters (`kernel` (3, 3, C, features), `bias`) and initialisers.

    XLA's CPU convolutions are slow for these small images and channel counts, slower still for
    their gradients, and far slower under `vmap` over parameters (the twin critics: grouped
    convolutions). With `channels_first` (images (C, N, H, W), what `GridEncoder` passes on the
    CPU) the convolution is instead the matrix product kernel^T (features, 9 C) @ `patches(x)`
    (9 C, N H' W'), whose long axis is the contiguous one in it and in both of its gradients'
    products (kernel: g @ patches^T; input: kernel @ g, then strided pads). Otherwise x is
    (N, H, W, C) and `lax.conv_general_dilated` runs."""

    features: int

    @nn.compact
    def __call__(self, x: jax.Array, channels_first: bool = False, constant: jax.Array | None = None) -> jax.Array:
        """`constant`: more input channels, after x's, whose values are the same in every image of the
        batch, given once ((K, 1, H, W) channels-first, (1, H, W, K) otherwise); channels-first, their
        part of the product is computed on that one image and broadcast over the batch."""
        k = 0 if constant is None else constant.shape[0 if channels_first else -1]
        channels = (x.shape[0] if channels_first else x.shape[-1]) + k
        kernel = self.param("kernel", nn.initializers.lecun_normal(), (3, 3, channels, self.features))
        bias = self.param("bias", nn.initializers.zeros_init(), (self.features,))
        if channels_first:
            _, n, height, width = x.shape
            shape = (self.features, n, -(-height // 2), -(-width // 2))
            taps = jnp.reshape(kernel, (9, channels, self.features))  # params may arrive as numpy arrays
            mine = taps[:, :channels - k].reshape(-1, self.features)
            y = (mine.T @ patches(x)).reshape(shape)
            if k:
                theirs = taps[:, channels - k:].reshape(-1, self.features)
                y = y + (theirs.T @ patches(constant)).reshape(shape[:1] + (1,) + shape[2:])
            return y + bias[:, None, None, None]
        if k:
            x = jnp.concatenate([x, jnp.broadcast_to(constant, x.shape[:-1] + (k,))], axis=-1)
        y = jax.lax.conv_general_dilated(x, kernel, (2, 2), "SAME", dimension_numbers=("NHWC", "HWIO", "NHWC"))
        return y + bias


class GridEncoder(nn.Module):
    """Flat observation (..., O) -> (..., features + O - H*W*C): the image slice through the conv
    net and a dense layer, then the observation's entries before and after the image."""

    config: CNNEncoder

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        start, height, width, channels = self.config.grid
        stop = start + height * width * channels
        lead = obs.shape[:-1]
        x = obs[..., start:stop].reshape((-1, height, width, channels))
        fixed = len(self.config.fixed_channels)
        if tuple(self.config.fixed_channels) != tuple(range(channels - fixed, channels)):
            raise ValueError(f"fixed_channels={self.config.fixed_channels}: must be the image's last channels "
                             f"(of {channels})")
        constant = x[:1, ..., channels - fixed:] if fixed else None  # (1, H, W, K): the same in every image
        x = x[..., :channels - fixed]
        if self.config.implicit_polar:  # the distance and angle channels the observation left out
            polar = jnp.asarray(occupancy.polar_cells(height, width))[None]
            constant = polar if constant is None else jnp.concatenate([constant, polar], axis=-1)
        channels_first = conv_implementation() == "patches"
        if channels_first:
            x = x.transpose(3, 0, 1, 2)
            constant = None if constant is None else constant.transpose(3, 0, 1, 2)
        for i, width_out in enumerate(self.config.channels):  # named as nn.Conv was: older checkpoints load
            x = nn.relu(StridedConv(width_out, name=f"Conv_{i}")(x, channels_first, constant if i == 0 else None))
        if channels_first:
            x = x.transpose(1, 2, 3, 0)  # back to (N, H, W, C): the dense layer reads the HWC flattening
        x = nn.relu(nn.Dense(self.config.features)(x.reshape((x.shape[0], -1))))
        return jnp.concatenate([x.reshape(lead + (self.config.features,)), obs[..., :start], obs[..., stop:]], axis=-1)


def encode(encoder: CNNEncoder | None, obs: jax.Array) -> jax.Array:
    """`obs` through a `GridEncoder` (created in the calling module's compact scope), or unchanged."""
    return obs if encoder is None else GridEncoder(encoder)(obs)


class DeterministicActor(nn.Module):
    """obs -> action in [-1, 1]^A (TD3, DDPG)."""

    hidden: Sequence[int]
    action_size: int
    encoder: CNNEncoder | None = None

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return jnp.tanh(MLP((*self.hidden, self.action_size))(encode(self.encoder, obs)))


class EncodedQ(nn.Module):
    """One critic with its own encoder: Q(encode(obs), action)."""

    features: Sequence[int]
    layer_norm: bool
    encoder: CNNEncoder

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        return MLP(self.features, self.layer_norm)(jnp.concatenate([encode(self.encoder, obs), action], axis=-1))


class QEnsemble(nn.Module):
    """`num_critics` independent Q(obs, action) heads, stacked on the first axis."""

    hidden: Sequence[int]
    num_critics: int = 2
    layer_norm: bool = False
    encoder: CNNEncoder | None = None
    """Each critic gets its own encoder (none is shared with the actor)..."""
    shared_encoder: bool = False
    """... or, with `shared_encoder`, the critics read one encoder's features, each through its own MLP."""

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        if self.encoder is not None and self.shared_encoder:
            obs = GridEncoder(self.encoder)(obs)
        elif self.encoder is not None:
            q = nn.vmap(EncodedQ, variable_axes={"params": 0}, split_rngs={"params": True}, in_axes=None,
                        out_axes=0, axis_size=self.num_critics)((*self.hidden, 1), self.layer_norm, self.encoder,
                                                                  name="VmapEncodedQ_0")
            if self.is_initializing():
                return q(obs, action)[..., 0]
            # The params stay stacked (as vmap made them), but each critic is applied on its own slice:
            # under vmap every convolution becomes a batched (grouped) product, which XLA's CPU runs
            # several times slower; unrolled, a loss that reads one critic (the actor's Q_1) skips the other.
            single = EncodedQ((*self.hidden, 1), self.layer_norm, self.encoder)
            stacked = self.variables["params"]["VmapEncodedQ_0"]
            return jnp.stack([single.apply({"params": jax.tree.map(lambda p: p[i], stacked)}, obs, action)[..., 0]
                              for i in range(self.num_critics)])
        q = nn.vmap(
            MLP, variable_axes={"params": 0}, split_rngs={"params": True}, in_axes=None,
            out_axes=0, axis_size=self.num_critics,
        )((*self.hidden, 1), self.layer_norm)
        return q(jnp.concatenate([obs, action], axis=-1))[..., 0]


LOG_STD_MIN = -5.0
LOG_STD_MAX = 2.0


class TanhGaussianActor(nn.Module):
    """obs -> (mean, log_std) of a diagonal Gaussian over pre-squash actions u; action = tanh(u).

    Used by SAC and PPO. Its only submodule is `MLP((*hidden, 2 * action_size))` (so its params
    are `{'params': {'MLP_0': <that MLP's params>}}`; with an `encoder`, `GridEncoder_0` beside it); the first `action_size` outputs are the
    mean, the last `action_size` are squashed into `[log_std_min, log_std_max]` with a tanh
    (bounded log-std, smooth gradients). The deterministic action is `tanh(mean)`, which is what
    inference runs (policy meta `{'kind': 'tanh_gaussian_mlp', 'hidden': [...], ...}`).
    """

    hidden: Sequence[int]
    action_size: int
    log_std_min: float = LOG_STD_MIN
    log_std_max: float = LOG_STD_MAX
    encoder: CNNEncoder | None = None

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        out = MLP((*self.hidden, 2 * self.action_size))(encode(self.encoder, obs))
        mean, raw = jnp.split(out, 2, axis=-1)
        log_std = self.log_std_min + 0.5 * (self.log_std_max - self.log_std_min) * (jnp.tanh(raw) + 1.0)
        return mean, log_std

    def deterministic(self, params, obs: jax.Array) -> jax.Array:
        """tanh(mean): the action inference uses."""
        return jnp.tanh(self.apply(params, obs)[0])


class ValueMLP(nn.Module):
    """obs -> V(obs), a scalar per observation (PPO's critic)."""

    hidden: Sequence[int]
    encoder: CNNEncoder | None = None

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return MLP((*self.hidden, 1))(encode(self.encoder, obs))[..., 0]


class QNetwork(nn.Module):
    """obs -> Q(obs, a) for each of `num_actions` discrete actions (DQN).

    `dueling` (Wang et al., 2016) splits the last layer into a value V(obs) and advantages
    A(obs, a): Q = V + A - mean_a A. With `cells` > 0 the observation is one number, a cell index
    in [0, cells), and the first layer is a `cells`-row embedding: a Dense layer on the cell's
    one-hot code, without building the one-hot vector. `actions` (K rows of env actions, as
    policies carry it) is what `greedy` plays."""

    hidden: Sequence[int]
    num_actions: int
    dueling: bool = False
    actions: tuple[tuple[float, ...], ...] = ()
    cells: int = 0
    initial_q: float = 0.0
    """With `cells` and no hidden layers: every entry of the Q-table starts at this value."""
    encoder: CNNEncoder | None = None

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        hidden = tuple(self.hidden)
        obs = encode(self.encoder, obs)
        if self.cells:
            index = jnp.clip(obs[..., 0].astype(jnp.int32), 0, self.cells - 1)
            if not hidden:  # a linear Q-function of the one-hot code: one row per cell
                init = nn.initializers.constant(self.initial_q)
                return nn.Embed(self.cells, self.num_actions, embedding_init=init)(index)
            obs = nn.relu(nn.Embed(self.cells, hidden[0])(index))
            hidden = hidden[1:]
        if not self.dueling:
            return MLP((*hidden, self.num_actions))(obs)
        features = nn.relu(MLP(hidden)(obs)) if hidden else obs
        value = nn.Dense(1)(features)
        advantage = nn.Dense(self.num_actions)(features)
        return value + advantage - jnp.mean(advantage, axis=-1, keepdims=True)

    def greedy(self, params, obs: jax.Array) -> jax.Array:
        """The env action of the largest Q-value: actions[argmax_a Q(obs, a)]."""
        return jnp.asarray(self.actions, jnp.float32)[jnp.argmax(self.apply(params, obs), axis=-1)]
