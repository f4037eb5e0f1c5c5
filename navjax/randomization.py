"""Domain randomization: per-world sensor, actuator and robot perturbations, drawn inside jit.

`draw(key, config)` gives one world's `Perturbation` at reset (each (low, high) range of
`RandomizationConfig` drawn uniformly); the env then applies, every control step:

- `observe_scan`: range noise, then dropout (a dropped beam reads range_max, as a real lidar's
  "no return"), then the clip to the lidar's range. The reward and the collision checks keep the
  true scan: only what the policy sees is perturbed.
- `delay`: the observation carries the scan of `latency` steps ago (a ring of past scans).
- `actuate`: the executed (v, omega) follows the command through a first-order lag
  (time constant `lag`) and per-second change limits.
- `control_period`: a jittered period for this step (robot, obstacles and physics advance by it).
- wheel radius and mass scales are applied by the dynamics (`navjax.robot.dynamics`).

`PRESETS` names configs for the command line (`train/*.py --randomize robust`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from navjax.config import LidarConfig, RandomizationConfig


@struct.dataclass
class Perturbation:
    """One world's drawn perturbation levels (scalars)."""

    noise_std: jax.Array
    dropout: jax.Array
    latency: jax.Array  # int32 control steps
    lag: jax.Array  # time constant (s)
    wheel_radius_scale: jax.Array
    mass_scale: jax.Array


def draw(key: jax.Array, config: RandomizationConfig) -> Perturbation:
    keys = jax.random.split(key, 6)

    def uniform(k, bounds):
        low, high = (float(b) for b in bounds)
        return jax.random.uniform(k, (), minval=low, maxval=high) if high > low else jnp.asarray(low, jnp.float32)

    low, high = (int(b) for b in config.latency)
    return Perturbation(
        noise_std=uniform(keys[0], config.range_noise), dropout=uniform(keys[1], config.dropout),
        latency=jax.random.randint(keys[2], (), low, high + 1, dtype=jnp.int32),
        lag=uniform(keys[3], config.actuator_lag), wheel_radius_scale=uniform(keys[4], config.wheel_radius_scale),
        mass_scale=uniform(keys[5], config.mass_scale),
    )


def observe_scan(ranges: jax.Array, p: Perturbation, key: jax.Array, lidar: LidarConfig) -> jax.Array:
    """What the policy sees of a scan: noise, then dropout (range_max), clipped to the lidar's range."""
    noise_key, drop_key = jax.random.split(key)
    noisy = ranges + p.noise_std * jax.random.normal(noise_key, ranges.shape)
    dropped = jax.random.uniform(drop_key, ranges.shape) < p.dropout
    return jnp.clip(jnp.where(dropped, lidar.range_max, noisy), lidar.range_min, lidar.range_max)


def delay(history: jax.Array, scan: jax.Array, latency: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(new history, the scan `latency` steps old): history (L, R) holds the last L scans, newest first."""
    everything = jnp.concatenate([scan[None], history])
    return everything[:-1], everything[latency]


def actuate(executed: jax.Array, command: jax.Array, p: Perturbation, period: jax.Array,
            config: RandomizationConfig) -> jax.Array:
    """The (v, omega) the robot executes this period, from the last executed one and the command."""
    gain = 1.0 - jnp.exp(-period / jnp.maximum(p.lag, 1e-6))
    target = executed + jnp.where(p.lag > 0, gain, 1.0) * (command - executed)
    limit = jnp.array([config.linear_accel or jnp.inf, config.angular_accel or jnp.inf]) * period
    return executed + jnp.clip(target - executed, -limit, limit)


def control_period(key: jax.Array, control_dt: float, jitter: float) -> jax.Array:
    return control_dt * (1.0 + jitter * jax.random.uniform(key, (), minval=-1.0, maxval=1.0))


PRESETS: dict[str, RandomizationConfig] = {
    # What a TurtleBot3 meets off the simulator: LDS-01 range noise of a few cm and missed returns,
    # a scan one control step old, a motor controller that lags, and +-5 % wheel radius, +-20 % mass
    # (payload), +-10 % control period. Ranges span the clean robot, so one policy serves both.
    "robust": RandomizationConfig(range_noise=(0.0, 0.04), dropout=(0.0, 0.08), latency=(0, 1),
                                  actuator_lag=(0.0, 0.1), wheel_radius_scale=(0.95, 1.05), mass_scale=(0.8, 1.2),
                                  control_jitter=0.1),
}


def preset(name: str) -> RandomizationConfig:
    if name not in PRESETS:
        raise ValueError(f"unknown randomization preset {name!r}; allowed: {', '.join(PRESETS)}")
    return PRESETS[name]
