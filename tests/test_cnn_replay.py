"""The CNN encoder's arithmetic against an independent reference, and the compact replay storage
of `grid40` observations (`navjax.sensors.occupancy.GridCodec`): exact round trips through
`replay.add` / `replay.sample`, and the bytes a transition takes."""

from __future__ import annotations

import math

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import navjax
from navjax.agents import networks, replay
from navjax.agents.networks import CNNEncoder, GridEncoder, StridedConv
from navjax.config import OccupancyConfig
from navjax.sensors import occupancy

pytestmark = pytest.mark.usefixtures("fast_compiles")


def reference_encoder(params: dict, obs: np.ndarray, config: CNNEncoder) -> np.ndarray:
    """GridEncoder's output computed in float64 numpy from its params: zero padding as XLA's
    `SAME` (stride 2, kernel 3: (0, 1) for an even size), an explicit loop over the 3 x 3 taps."""
    start, h, w, c = config.grid
    x = obs[:, start:start + h * w * c].reshape(-1, h, w, c).astype(np.float64)
    for i in range(len(config.channels)):
        layer = params[f"Conv_{i}"]
        kernel, bias = np.asarray(layer["kernel"], np.float64), np.asarray(layer["bias"], np.float64)
        n, h, w, _ = x.shape
        oh, ow = -(-h // 2), -(-w // 2)
        (top, bottom), (left, right) = [(t // 2, t - t // 2) for t in
                                        (max(2 * (oh - 1) + 3 - h, 0), max(2 * (ow - 1) + 3 - w, 0))]
        padded = np.pad(x, ((0, 0), (top, bottom), (left, right), (0, 0)))
        out = np.zeros((n, oh, ow, kernel.shape[-1])) + bias
        for a in range(3):
            for b in range(3):
                out += padded[:, a:a + 2 * oh - 1:2, b:b + 2 * ow - 1:2, :] @ kernel[a, b]
        x = np.maximum(out, 0.0)
    dense = params["Dense_0"]
    features = np.maximum(x.reshape(len(x), -1) @ np.asarray(dense["kernel"], np.float64)
                          + np.asarray(dense["bias"], np.float64), 0.0)
    return np.concatenate([features, obs[:, :start], obs[:, start + config.grid[1] * config.grid[2] * 3:]], axis=-1)


@pytest.mark.parametrize("implementation", ["patches", "lax", "auto"])
def test_cnn_encoder_matches_an_explicit_convolution(monkeypatch, implementation):
    # An odd-sized image (padding (1, 1)) after the lead entries, then (0, 1) paddings.
    config = CNNEncoder(grid=(2, 9, 10, 3), channels=(4, 5), features=6)
    size = 2 + 9 * 10 * 3 + 3
    obs = np.asarray(jax.random.normal(jax.random.PRNGKey(0), (3, size)), np.float32)
    monkeypatch.setattr(networks, "CONV_IMPLEMENTATION", implementation)
    encoder = GridEncoder(config)
    params = encoder.init(jax.random.PRNGKey(1), jnp.asarray(obs))
    params = jax.tree.map(lambda p: p + 0.1, params)  # non-zero biases
    out = np.asarray(jax.jit(encoder.apply)(params, jnp.asarray(obs)))
    expected = reference_encoder(params["params"], obs, config)
    assert out.shape == (3, 6 + 5) and np.abs(expected[:, :6]).max() > 0.1
    np.testing.assert_allclose(out, expected, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("channels_first", [True, False])
def test_strided_conv_has_nn_conv_parameters_and_gradients(channels_first):
    """Same names, shapes and initial values as the `nn.Conv` it replaced (older checkpoints load),
    and outputs and gradients that agree with it, channels-first (patches) or not (XLA's conv)."""
    x = jax.random.normal(jax.random.PRNGKey(2), (4, 12, 11, 3))
    ours, theirs = StridedConv(8), nn.Conv(8, (3, 3), strides=(2, 2), padding="SAME")
    params = ours.init(jax.random.PRNGKey(3), x)
    reference = theirs.init(jax.random.PRNGKey(3), x)
    jax.tree.map(np.testing.assert_array_equal, params, reference)

    def ours_apply(p, x):
        if not channels_first:
            return ours.apply(p, x)
        return ours.apply(p, x.transpose(3, 0, 1, 2), True).transpose(1, 2, 3, 0)

    np.testing.assert_allclose(ours_apply(params, x), theirs.apply(params, x), rtol=1e-5, atol=1e-5)
    loss = lambda apply: lambda p, x: jnp.sum(jnp.sin(apply(p, x)))  # noqa: E731
    ours_grad = jax.grad(loss(ours_apply), argnums=(0, 1))(params, x)
    theirs_grad = jax.grad(loss(theirs.apply), argnums=(0, 1))(params, x)
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-4), ours_grad, theirs_grad)


def test_occupancy_levels_are_the_noisy_or():
    table = occupancy.levels(0.5, 400)
    assert table.dtype == np.float32 and table.shape == (401,)
    np.testing.assert_array_equal(table[:4], [0.0, 0.5, 0.75, 0.875])
    assert table[24] < 1.0 and np.all(table[25:] == 1.0)  # float32 saturates at 25 returns
    np.testing.assert_allclose(occupancy.levels(0.3, 10), 1 - 0.7 ** np.arange(11), rtol=1e-6)


def grid_observations(steps: int = 12, **overrides):
    """Observations of 16 `arena` worlds driving at random for `steps` steps (their grids hold
    several scans of returns), stacked (steps * 16, 4804), and the env."""
    env = navjax.make_vec_env("arena", num_envs=16, observation_kind="grid40", dynamics="kinematic", **overrides)

    def run(key):
        def body(state, k):
            state = env.step(state, jax.random.uniform(k, (16, 2), minval=-1.0, maxval=1.0))
            return state, state.obs

        return jax.lax.scan(body, env.reset(key), jax.random.split(key, steps))[1]

    return np.asarray(jax.jit(run)(jax.random.PRNGKey(7))).reshape(-1, env.observation_size), env


@pytest.mark.parametrize("overrides, dtype", [({}, np.uint8),
                                              ({"polar_channels": "masked", "hit_probability": 0.02}, np.uint16)])
def test_compact_replay_round_trips_grid_observations_exactly(overrides, dtype):
    obs, env = grid_observations(**overrides)
    codec = occupancy.replay_codec(env)
    assert codec is not None and codec.dtype == dtype
    occupied = obs[:, 0:4800:3]
    assert len(np.unique(occupied)) > 3  # cells with different numbers of returns
    packed = jax.jit(codec.pack)(obs)
    assert packed.level.dtype == dtype and packed.level.shape == (len(obs), 1600) and packed.rest.shape == (len(obs), 4)
    np.testing.assert_array_equal(np.asarray(jax.jit(codec.unpack)(packed)), obs)

    # Through the buffer: what `sample` returns is bit for bit what `add` was given.
    n = 64
    batch = replay.Transition(obs=jnp.asarray(obs[:n]), action=jnp.zeros((n, 2)), reward=jnp.arange(n, dtype=jnp.float32),
                              discount=jnp.ones(n), next_obs=jnp.asarray(obs[n:2 * n]))
    example = jax.tree.map(lambda x: x[0], batch)
    buffer = replay.init(example, 128, codec=codec)
    buffer = jax.jit(replay.add)(buffer, batch)
    out = jax.jit(replay.sample, static_argnums=2)(buffer, jax.random.PRNGKey(8), 32)
    rows = np.asarray(out.reward).astype(int)
    np.testing.assert_array_equal(np.asarray(out.obs), obs[rows])
    np.testing.assert_array_equal(np.asarray(out.next_obs), obs[n + rows])
    per = replay.bytes_per_transition(buffer)
    assert per == 2 * (1600 * np.dtype(dtype).itemsize + 4 * 4) + 2 * 4 + 4 + 4
    assert replay.bytes_per_transition(replay.init(example, 128)) == 2 * 4804 * 4 + 16


def test_only_grid_observations_get_a_codec():
    assert occupancy.replay_codec(navjax.make_vec_env("arena", num_envs=2)) is None
    codec = occupancy.replay_codec(navjax.make_env("arena", observation_kind="grid40"))
    assert codec.size == 4804 and codec.returns == 10 * 40 and math.isclose(codec.config.hit_probability, 0.5)
    assert codec.bytes_per_observation() == 1600 + 16
    assert OccupancyConfig() == codec.config
