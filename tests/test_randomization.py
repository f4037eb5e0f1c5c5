"""Domain randomization: each perturbation does what it says, against the unperturbed env.

Each test steps a perturbed env and the clean one from the same key with the same actions (the
perturbation streams are separate, so both draw the same worlds), on the `kinematic` robot; the
wheel-radius and mass scales of the MJX model are checked against native MuJoCo with the same
edits.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from navjax.config import RandomizationConfig
from navjax.env import make_env
from navjax.randomization import Perturbation
from navjax.robot.model import geometry, max_wheel_speed
from navjax.world.layout import sample_layout

WORLDS = 64
STEPS = 12
R_MAX = 3.5  # LidarConfig.range_max of the scenarios, checked below


@pytest.fixture(autouse=True, scope="module")
def _fast(fast_compiles):
    """Small programs run briefly: XLA's optimisation passes would cost more than they save."""


@functools.lru_cache(maxsize=None)
def layouts():
    """WORLDS arena layouts, drawn once: every rollout starts from the same worlds."""
    config = make_env("arena").config
    keys = jax.random.split(jax.random.PRNGKey(3), WORLDS)
    return jax.jit(jax.vmap(lambda k: sample_layout(k, config)))(keys), keys


@functools.lru_cache(maxsize=None)
def rollout(**fields):
    """(observations (T+1, W, O), executed (T, W, 2), rewards (T, W), footprints (T+1, W, 2),
    perturbations) of WORLDS arena worlds driven by a fixed action sequence."""
    env = make_env("arena", randomization=RandomizationConfig(**fields))
    assert env.config.lidar.range_max == R_MAX
    actions = jnp.stack([jnp.linspace(-0.2, 1.0, STEPS), 0.6 * jnp.sin(jnp.arange(STEPS))], -1)

    def one(layout, key):
        state = env.reset_from_layout(layout, *jax.random.split(key))

        def step(state, action):
            state = env.step(state, action)
            nav = state.pipeline_state
            return state, (state.obs, nav.executed, state.reward, env.footprint(nav))

        first = env.footprint(state.pipeline_state)
        _, (obs, executed, reward, foot) = jax.lax.scan(step, state, actions)
        return (jnp.concatenate([state.obs[None], obs]), executed, reward,
                jnp.concatenate([first[None], foot]), state.pipeline_state.perturbation)

    return jax.device_get(jax.jit(jax.vmap(one, out_axes=(1, 1, 1, 1, 0)))(*layouts()))


def scans(obs):
    return obs[..., :-4] * R_MAX


def test_noise_and_dropout_perturb_only_the_observation():
    clean_obs, _, clean_reward, clean_foot, _ = rollout()
    obs, _, reward, foot, _ = rollout(range_noise=(0.03, 0.03), dropout=(0.1, 0.1))
    np.testing.assert_array_equal(foot, clean_foot)  # same worlds, same motion
    np.testing.assert_array_equal(reward, clean_reward)  # the reward reads the true scan
    np.testing.assert_array_equal(obs[..., -4:], clean_obs[..., -4:])
    clean, seen = scans(clean_obs), scans(obs)
    dropped = (seen == R_MAX) & (clean < R_MAX - 0.3)
    assert abs(dropped.mean() / (clean < R_MAX - 0.3).mean() - 0.1) < 0.015
    inside = ~dropped & (clean > 0.3) & (clean < R_MAX - 0.3)  # away from both clips
    error = (seen - clean)[inside]
    assert abs(error.mean()) < 0.002 and abs(error.std() - 0.03) < 0.002


def test_latency_delays_the_scan_by_whole_steps():
    clean_obs, _, _, clean_foot, _ = rollout()
    obs, _, _, foot, _ = rollout(latency=(2, 2))
    np.testing.assert_array_equal(foot, clean_foot)
    np.testing.assert_array_equal(scans(obs)[2:], scans(clean_obs)[:-2])
    np.testing.assert_array_equal(scans(obs)[:3], np.broadcast_to(scans(clean_obs)[0], scans(obs)[:3].shape))
    np.testing.assert_array_equal(obs[..., -4:], clean_obs[..., -4:])  # goal and command stay current


def test_latency_is_drawn_per_world_in_whole_steps():
    *_, perturbation = rollout(latency=(0, 2), range_noise=(0.0, 0.05))
    latency, noise = perturbation.latency, perturbation.noise_std
    assert set(np.unique(latency)) == {0, 1, 2}
    assert noise.min() >= 0 and noise.max() <= 0.05 and abs(noise.std() - 0.05 / math.sqrt(12)) < 0.004


def test_actuator_lag_and_acceleration_limits_follow_their_formulas():
    _, commanded, _, _, _ = rollout()
    _, lagged, _, _, _ = rollout(actuator_lag=(0.1, 0.1))
    gain = 1 - math.exp(-0.2 / 0.1)  # control_dt 0.2 s, time constant 0.1 s
    expected = np.zeros_like(commanded)
    for t in range(STEPS):
        previous = expected[t - 1] if t else 0.0
        expected[t] = previous + gain * (commanded[t] - previous)
    np.testing.assert_allclose(lagged, expected, atol=1e-6)

    _, limited, _, _, _ = rollout(linear_accel=0.25, angular_accel=2.0)  # at most 0.05 m/s and 0.4 rad/s per step
    change = np.diff(np.concatenate([np.zeros_like(limited[:1]), limited]), axis=0)
    assert np.all(np.abs(change[..., 0]) <= 0.05 + 1e-6) and np.all(np.abs(change[..., 1]) <= 0.4 + 1e-6)
    assert np.isclose(np.abs(change[..., 0]).max(), 0.05)  # the limit binds
    np.testing.assert_allclose(limited[-1, :, 0], commanded[-1, :, 0], atol=1e-6)  # and releases once caught up


def test_wheel_radius_scales_the_kinematic_speed_and_jitter_the_period():
    _, _, _, clean_foot, _ = rollout()
    _, _, _, foot, perturbation = rollout(wheel_radius_scale=(0.9, 1.1))
    distance = np.linalg.norm(np.diff(foot, axis=0), axis=-1)
    clean_distance = np.linalg.norm(np.diff(clean_foot, axis=0), axis=-1)
    moving = clean_distance > 0.01
    ratio = distance[moving] / clean_distance[moving]
    # chord length of an arc: v and omega both scale, so the ratio is the scale up to the arc's sinc
    scale = np.broadcast_to(perturbation.wheel_radius_scale, distance.shape)[moving]
    np.testing.assert_allclose(ratio, scale, rtol=0.02)
    assert scale.min() < 0.95 and scale.max() > 1.05

    _, _, _, jittered, _ = rollout(control_jitter=0.2)
    ratio = np.linalg.norm(np.diff(jittered, axis=0), axis=-1)[moving] / clean_distance[moving]
    assert ratio.min() > 0.79 and ratio.max() < 1.21 and ratio.std() > 0.08


# (wheel radius scale, mass scale): smaller and larger wheels, and larger wheels on a heavier robot.
ROBOT_CASES = ((0.95, 1.0), (1.05, 1.0), (1.08, 1.5))


def test_mjx_wheel_radius_and_mass_match_native_mujoco():
    """The perturbed MJX robot against native MuJoCo on the model the static `wheel_radius`
    override builds (the same edits: wheels, caster, spawn height), with masses and inertias
    scaled: 1 s held still (spawned at rest, level), then 4 s of random wheel speeds."""
    from navjax.robot import reference
    from navjax.world.builder import build_model

    env = make_env("empty", dynamics="wheels")
    dyn, cfg = env.dynamics, env.config
    radius = geometry(cfg.robot).wheel_radius
    rng = np.random.default_rng(4)
    still, moving = 5, 20  # control steps
    wheels = np.concatenate([np.zeros((still, 2)), rng.uniform(-1, 1, (moving, 2)) * max_wheel_speed(cfg)])
    scales = np.array(ROBOT_CASES, np.float32)
    p = Perturbation(noise_std=jnp.zeros(len(scales)), dropout=jnp.zeros(len(scales)),
                     latency=jnp.zeros(len(scales), jnp.int32), lag=jnp.zeros(len(scales)),
                     wheel_radius_scale=jnp.asarray(scales[:, 0]), mass_scale=jnp.asarray(scales[:, 1]))

    @jax.jit
    @functools.partial(jax.vmap, in_axes=(0, None))
    def run(p, wheels):
        def step(data, ctrl):
            data = dyn.step(data, ctrl, p)
            return data, (dyn.pose(data), dyn.velocity(data), data.qpos[2], dyn.tilt(data))

        start = dyn.init(jnp.zeros(3), p)
        return start.qpos[2], jax.lax.scan(step, start, wheels)[1]

    spawn, (pose, velocity, height, tilt) = jax.tree.map(np.asarray, run(p, jnp.asarray(wheels, jnp.float32)))
    for case, (scale, mass) in enumerate(ROBOT_CASES):
        override = make_env("empty", dynamics="wheels", wheel_radius=radius * scale).config
        model = build_model(override, lidar=False, scene=False)
        model.body_mass[1:] *= mass
        model.body_inertia[1:] *= mass
        native = reference.rollout(model, override, wheels[None], model_wheel_radius=radius * scale)
        # Spawned at the perturbed robot's resting height: still, it neither drops nor tips.
        assert abs(spawn[case] - reference.resting_height(model, radius * scale)) < 2e-5, case
        np.testing.assert_allclose(height[case, :still], spawn[case], atol=2e-5)
        assert tilt[case, :still].max() < 0.01, case
        np.testing.assert_allclose(pose[case, :, :2], native.pose[0, :, :2], atol=1e-3)
        np.testing.assert_allclose(np.angle(np.exp(1j * (pose[case, :, 2] - native.pose[0, :, 2]))), 0, atol=2e-3)
    # Driven at constant wheel speeds (the same compiled rollout), each robot's speed after 10 steps is
    # the nominal radius's times its radius scale: the bigger wheels go 8 % faster, the smaller 5 % slower.
    constant = np.array([4.0, 6.0], np.float32)
    forward = np.asarray(run(p, jnp.asarray(np.tile(constant, (len(wheels), 1))))[1][1])[:, 9, 0]
    v_nominal = radius * float(constant.mean())
    np.testing.assert_allclose(forward / v_nominal, scales[:, 0], atol=0.03)


@pytest.mark.parametrize("field, value", [
    ("dropout", (0.3, 0.1)), ("dropout", (0.0, 1.5)), ("latency", (0, 1.5)), ("mass_scale", (0.0, 1.0)),
    ("control_jitter", 1.0), ("linear_accel", -1.0),
])
def test_bad_randomization_is_refused(field, value):
    with pytest.raises(ValueError, match=field):
        make_env("arena", **{field: value})
