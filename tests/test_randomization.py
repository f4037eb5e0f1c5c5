"""Domain randomization: each perturbation does what it says, against the unperturbed env.

Each test steps a perturbed env and the clean one from the same key with the same actions (the
perturbation streams are separate, so both draw the same worlds), on the `kinematic` robot; the
wheel-radius and mass scales of the MJX model are checked against native MuJoCo with the same
edits.
"""

from __future__ import annotations

import copy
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
from navjax.robot.model import geometry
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


def test_mjx_wheel_radius_and_mass_match_native_mujoco():
    env = make_env("arena", dynamics="wheels", randomization=RandomizationConfig(
        wheel_radius_scale=(1.08, 1.08), mass_scale=(1.5, 1.5)))
    dyn = env.dynamics
    p = Perturbation(noise_std=0.0, dropout=0.0, latency=0, lag=0.0, wheel_radius_scale=jnp.float32(1.08),
                     mass_scale=jnp.float32(1.5))
    wheels = jnp.array([4.0, 6.0])  # rad/s, left and right
    start = jax.jit(dyn.init)(jnp.zeros(3))
    run = jax.jit(lambda d: jax.lax.fori_loop(0, 10, lambda _, d: dyn.step(d, wheels, p), d))
    data = run(start)

    model = copy.deepcopy(dyn.mj_model)
    native = mujoco.MjData(model)
    model.geom_size[dyn.wheel_geoms, 0] *= 1.08
    model.geom_rbound[dyn.wheel_geoms] *= 1.08
    model.body_mass[1:] *= 1.5
    model.body_inertia[1:] *= 1.5
    native.qpos[:] = np.asarray(start.qpos)
    native.ctrl[:] = np.asarray(wheels)
    for _ in range(10 * env.config.substeps):
        mujoco.mj_step(model, native)
    np.testing.assert_allclose(np.asarray(data.qpos[:3]), native.qpos[:3], atol=2e-3)
    # driven at the nominal radius's wheel speeds, the bigger wheels go 8 % faster
    v_nominal = geometry(dyn.config.robot).wheel_radius * float(wheels.mean())
    assert abs(float(dyn.velocity(data)[0]) / v_nominal - 1.08) < 0.03


@pytest.mark.parametrize("field, value", [
    ("dropout", (0.3, 0.1)), ("dropout", (0.0, 1.5)), ("latency", (0, 1.5)), ("mass_scale", (0.0, 1.0)),
    ("control_jitter", 1.0), ("linear_accel", -1.0),
])
def test_bad_randomization_is_refused(field, value):
    with pytest.raises(ValueError, match=field):
        make_env("arena", **{field: value})
