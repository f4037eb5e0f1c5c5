"""The CNN encoder's arithmetic against an independent reference, and the compact replay storage
of `grid40` observations (`navjax.sensors.occupancy.GridCodec`): exact round trips through
`replay.add` / `replay.sample`, and the bytes a transition takes."""

from __future__ import annotations

import dataclasses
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


def _fixed_channel_obs(rows: int, key: int) -> np.ndarray:
    """Observations (rows, 2 + 9 * 10 * 3 + 3) whose image channels 1 and 2 are the same in every
    row (as the grid's distance and angle), channel 0 and the other entries random."""
    k1, k2, k3 = jax.random.split(jax.random.PRNGKey(key), 3)
    image = np.array(jax.random.normal(k1, (rows, 9, 10, 3)), np.float32)
    image[..., 1:] = np.asarray(jax.random.normal(k2, (9, 10, 2)), np.float32)
    rest = np.asarray(jax.random.normal(k3, (rows, 5)), np.float32)
    return np.concatenate([rest[:, :2], image.reshape(rows, -1), rest[:, 2:]], axis=-1)


def test_fixed_channels_are_convolved_once_per_batch_with_the_same_result():
    """`fixed_channels`: the first convolution takes the fixed channels' share from the batch's first
    image; on images whose fixed channels agree, outputs and parameter gradients are the full
    convolution's (the explicit float64 reference), and they differ where the channels do not agree."""
    full = CNNEncoder(grid=(2, 9, 10, 3), channels=(4, 5), features=6)
    split = CNNEncoder(grid=(2, 9, 10, 3), channels=(4, 5), features=6, fixed_channels=(1, 2))
    obs = jnp.asarray(_fixed_channel_obs(4, 5))
    params = jax.tree.map(lambda p: p + 0.1, GridEncoder(full).init(jax.random.PRNGKey(1), obs))
    out = np.asarray(jax.jit(GridEncoder(split).apply)(params, obs))
    np.testing.assert_allclose(out, reference_encoder(params["params"], np.asarray(obs), full), rtol=1e-5, atol=1e-5)
    loss = lambda config: lambda p: jnp.sum(jnp.sin(GridEncoder(config).apply(p, obs)))  # noqa: E731
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5),
                 jax.grad(loss(split))(params), jax.grad(loss(full))(params))
    varied = np.array(obs)
    varied[1:, 2 + 1:2 + 270:3] += 1.0  # rows 1.. get another channel 1: the split no longer applies
    assert np.abs(np.asarray(GridEncoder(split).apply(params, jnp.asarray(varied)))[1:]
                  - reference_encoder(params["params"], varied, full)[1:]).max() > 1e-3


def test_encoded_critics_are_applied_one_by_one_with_vmaps_parameters():
    """The CNN critics keep the parameters `nn.vmap` stacks (older checkpoints load), and applying
    them one by one gives what the vmapped ensemble computes, outputs and gradients."""
    from navjax.agents.networks import EncodedQ, QEnsemble

    config = CNNEncoder(grid=(2, 9, 10, 3), channels=(4,), features=6)
    obs, action = jnp.asarray(_fixed_channel_obs(3, 7)), jax.random.normal(jax.random.PRNGKey(8), (3, 2))
    ensemble = QEnsemble(hidden=(8,), num_critics=2, encoder=config)
    params = ensemble.init(jax.random.PRNGKey(9), obs, action)
    vmapped = nn.vmap(EncodedQ, variable_axes={"params": 0}, split_rngs={"params": True}, in_axes=None,
                      out_axes=0, axis_size=2)((8, 1), False, config)
    inner = {"params": params["params"]["VmapEncodedQ_0"]}
    jax.tree.map(lambda a, b: np.testing.assert_array_equal(a.shape, b.shape), inner,
                 vmapped.init(jax.random.PRNGKey(9), obs, action))
    expected = vmapped.apply(inner, obs, action)[..., 0]
    np.testing.assert_allclose(ensemble.apply(params, obs, action), expected, rtol=1e-5, atol=1e-6)
    assert expected.shape == (2, 3) and np.abs(np.asarray(expected[0] - expected[1])).max() > 1e-4
    ours = jax.grad(lambda p: jnp.sum(ensemble.apply(p, obs, action) ** 2))(params)["params"]["VmapEncodedQ_0"]
    theirs = jax.grad(lambda p: jnp.sum(vmapped.apply(p, obs, action) ** 2))(inner)["params"]
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-6), ours, theirs)


def test_shared_critic_encoder_is_one_cnn_under_two_heads():
    """`critic_encoder="shared"`: one GridEncoder's features feed both critics' MLPs, so the two Q
    values differ only through their heads, and a TD3 update trains the encoder and both heads."""
    import dataclasses

    from navjax.agents import td3
    from navjax.agents.networks import QEnsemble
    from navjax.agents.replay import Transition

    config = CNNEncoder(grid=(2, 9, 10, 3), channels=(4,), features=6)
    obs, action = jnp.asarray(_fixed_channel_obs(3, 7)), jax.random.normal(jax.random.PRNGKey(8), (3, 2))
    shared = QEnsemble(hidden=(8,), num_critics=2, encoder=config, shared_encoder=True)
    params = shared.init(jax.random.PRNGKey(9), obs, action)["params"]
    assert set(params) == {"GridEncoder_0", "VmapMLP_0"}
    assert params["GridEncoder_0"]["Conv_0"]["kernel"].shape == (3, 3, 3, 4)  # one encoder, not stacked
    features = GridEncoder(config).apply({"params": params["GridEncoder_0"]}, obs)
    heads = networks.MLP((8, 1))
    for i in range(2):
        head = jax.tree.map(lambda p: p[i], params["VmapMLP_0"])
        np.testing.assert_allclose(shared.apply({"params": params}, obs, action)[i],
                                   heads.apply({"params": head}, jnp.concatenate([features, action], -1))[:, 0],
                                   rtol=1e-5, atol=1e-6)
    layout = navjax.agents.policy.ObservationLayout(size=obs.shape[1], grid=(2, 9, 10, 3), fixed_channels=(1, 2))
    td3_config = dataclasses.replace(td3.TD3Config(actor_hidden=(8,), critic_hidden=(8,)), encoder="cnn",
                                     encoder_channels=(4,), encoder_features=6, critic_encoder="shared")
    state = td3.init(jax.random.PRNGKey(0), td3_config, obs.shape[1], 2, observation=layout)
    batch = Transition(obs=obs, action=action, reward=jnp.ones(3), discount=jnp.ones(3), next_obs=obs[::-1])
    new, metrics, _ = jax.jit(td3.update)(state, batch, jax.random.PRNGKey(1))
    moved = jax.tree.map(lambda a, b: float(jnp.abs(a - b).max()), new.critic["params"], state.critic["params"])
    assert moved["GridEncoder_0"]["Conv_0"]["kernel"] > 0 and moved["VmapMLP_0"]["Dense_1"]["kernel"] > 0
    assert np.isfinite(float(metrics["critic_loss"]))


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
                                              ({"polar_channels": "masked", "hit_probability": 0.02}, np.uint16),
                                              ({"polar_channels": "implicit"}, np.uint8)])
def test_compact_replay_round_trips_grid_observations_exactly(overrides, dtype):
    obs, env = grid_observations(**overrides)
    codec = occupancy.replay_codec(env)
    assert codec is not None and codec.dtype == dtype
    channels = env.config.occupancy.channels
    occupied = obs[:, 0:1600 * channels:channels]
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
    assert replay.bytes_per_transition(replay.init(example, 128)) == 2 * env.observation_size * 4 + 16


def test_only_grid_observations_get_a_codec():
    assert occupancy.replay_codec(navjax.make_vec_env("arena", num_envs=2)) is None
    codec = occupancy.replay_codec(navjax.make_env("arena", observation_kind="grid40"))
    assert codec.size == 4804 and codec.returns == 10 * 40 and math.isclose(codec.config.hit_probability, 0.5)
    assert codec.bytes_per_observation() == 1600 + 16
    assert OccupancyConfig() == codec.config


@pytest.mark.parametrize("implementation", ["patches", "lax"])
def test_implicit_polar_channels_leave_the_constants_out_and_the_encoder_puts_them_back(monkeypatch, implementation):
    """`polar_channels="implicit"`: the same worlds give the `fixed` observation's occupancy and tail
    without the distance and angle channels (1604 entries, not 4804), and a CNN encoder with
    `implicit_polar` computes from them what it computes from the `fixed` observation, same params."""
    from navjax.agents.policy import encoder_of, encoder_options, layouts_of, NetworkSpec

    fixed_obs, fixed_env = grid_observations(steps=3)
    implicit_obs, implicit_env = grid_observations(steps=3, polar_channels="implicit")
    assert implicit_env.observation_size == 1604 and fixed_env.observation_size == 4804
    np.testing.assert_array_equal(implicit_obs[:, :1600], fixed_obs[:, 0:4800:3])
    np.testing.assert_array_equal(implicit_obs[:, 1600:], fixed_obs[:, 4800:])
    assert np.count_nonzero(implicit_obs[:, :1600]) > 100

    def encoder(env):
        layout = layouts_of(env)[0]
        options = encoder_options("cnn", layout, (4, 5), 6)
        return layout, encoder_of(NetworkSpec(kind="deterministic_tanh_mlp", hidden=(8,), observation_size=layout.size,
                                              action_size=2, options=options))

    fixed_layout, fixed_encoder = encoder(fixed_env)
    implicit_layout, implicit_encoder = encoder(implicit_env)
    assert fixed_layout.fixed_channels == (1, 2) and not fixed_layout.implicit_polar
    assert implicit_layout.grid == (0, 40, 40, 1) and implicit_layout.implicit_polar and not implicit_layout.fixed_channels
    monkeypatch.setattr(networks, "CONV_IMPLEMENTATION", implementation)
    params = GridEncoder(fixed_encoder).init(jax.random.PRNGKey(1), jnp.asarray(fixed_obs[:2]))
    params = jax.tree.map(lambda p: p + 0.05, params)
    expected = reference_encoder(params["params"], fixed_obs[:40], dataclasses.replace(fixed_encoder, fixed_channels=()))
    out = np.asarray(jax.jit(GridEncoder(implicit_encoder).apply)(params, jnp.asarray(implicit_obs[:40])))
    assert np.abs(expected[:, :6]).max() > 0.1
    np.testing.assert_allclose(out, expected, rtol=1e-5, atol=1e-5)
