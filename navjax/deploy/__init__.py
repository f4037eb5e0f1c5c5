"""From real-robot data to a trained policy's observation and back, without ROS.

    bridge = Bridge.from_run("runs/td3-arena-...")
    v, omega = bridge.step(scan, pose, goal)         # LaserScan-like scan, odometry pose, goal point

`Bridge.observation(scan, pose, goal)` builds the observation the policy was trained on, with
the env's own formula (`navjax.env.observation_vector`), and `Bridge.step` runs the policy and
returns the (v, omega) command within the training limits. `python -m navjax.deploy.ros2 RUN`
wraps it in a ROS 2 node (`navjax.deploy.ros2`).

Inputs, in the odometry frame:
- `scan`: a `Scan` (the fields of sensor_msgs/LaserScan that matter), any beam count and start
  angle; angles are counter-clockwise from the lidar's forward axis, which points along the
  robot's heading (a lidar mounted rotated by `mount_yaw` is accounted for).
- `pose`: (x, y, yaw) of the axle midpoint (TurtleBot3's `base_footprint`, what `/odom` reports).
- `goal`: (x, y).

**Resampling rule.** The policy's beams lie at the bearings `LidarConfig.angles()`. With the
default rule `nearest`, each takes the scan beam whose bearing is closest to it (ties: the lower
index), which is exact when the trained bearings are among the scan's (the 40-beam layout and a
1-degree LDS-01 scan); `sector_min` takes the smallest reading among the scan beams within half a
trained spacing of the bearing, which never misses a thin obstacle between two trained beams.
A scan that does not reach a trained bearing within one scan increment is refused.

**Readings.** Following REP 117: NaN, +inf and readings outside the scan's
[range_min, range_max] (drivers such as the LDS-01's report 0 there) are no return and read the
trained range_max; -inf (too close to measure) reads the trained range_min; the rest is clipped
to the trained range, as the simulated lidar does.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from navjax.config import EnvConfig
from navjax.env import goal_geometry, observation_vector
from navjax.policies import Policy, act_of
from navjax.robot.actions import to_velocity
from navjax.robot.model import geometry
from navjax.sensors.occupancy import mark_visit

ResampleRule = Literal["nearest", "sector_min"]


@dataclasses.dataclass(frozen=True)
class Scan:
    """One lidar sweep, as in sensor_msgs/LaserScan: ranges (m) at angle_min + i * angle_increment."""

    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float

    @classmethod
    def from_msg(cls, msg) -> "Scan":
        """A `Scan` from a ROS LaserScan message (or anything with its fields)."""
        return cls(np.asarray(msg.ranges, np.float64), float(msg.angle_min), float(msg.angle_increment),
                   float(msg.range_min), float(msg.range_max))


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


class ScanResampler:
    """Maps scans of one beam layout (count, angle_min, angle_increment) to the trained bearings.

    The index table is built on the first scan and rebuilt when the layout changes."""

    def __init__(self, config: EnvConfig, rule: ResampleRule = "nearest", mount_yaw: float = 0.0):
        if rule not in ("nearest", "sector_min"):
            raise ValueError(f"rule={rule!r}; allowed: 'nearest', 'sector_min'")
        self.lidar, self.rule, self.mount_yaw = config.lidar, rule, mount_yaw
        self.bearings = np.asarray(self.lidar.angles(), np.float64)
        spacing = self.lidar.fov / max(self.lidar.num_rays - (0 if math.isclose(self.lidar.fov, 2 * np.pi) else 1), 1)
        self.half_sector = spacing / 2
        self._layout: tuple | None = None

    def _build(self, scan: Scan) -> None:
        n = len(scan.ranges)
        if n < 1 or not scan.angle_increment > 0:
            raise ValueError(f"scan of {n} beams with angle_increment={scan.angle_increment}; "
                             f"need >= 1 beam and a positive increment")
        # bearing of every scan beam relative to the robot's heading
        scan_bearings = self.mount_yaw + scan.angle_min + scan.angle_increment * np.arange(n)
        gap = np.abs(_wrap(self.bearings[:, None] - scan_bearings[None, :]))  # (trained, scan)
        nearest = np.argmin(gap, axis=1)
        worst = gap[np.arange(len(nearest)), nearest].max()
        if worst > scan.angle_increment + 1e-9:
            raise ValueError(f"scan covers {math.degrees(n * scan.angle_increment):.0f} deg from "
                             f"{math.degrees(scan.angle_min):.0f} deg; a trained beam is {math.degrees(worst):.1f} deg "
                             f"from its nearest scan beam (the policy needs {math.degrees(self.lidar.fov):.0f} deg)")
        self._nearest = nearest
        self._sector = gap <= self.half_sector + 1e-9
        self._sector[np.arange(len(nearest)), nearest] = True
        self._layout = (n, scan.angle_min, scan.angle_increment)

    def readings(self, scan: Scan) -> np.ndarray:
        """Scan readings (m) converted to the simulated lidar's conventions (see the module docstring)."""
        r = np.asarray(scan.ranges, np.float64)
        lidar = self.lidar
        out = np.where(np.isnan(r) | (r > scan.range_max) | (r < scan.range_min), lidar.range_max, r)
        out = np.where(np.isneginf(r), lidar.range_min, out)
        return np.clip(out, lidar.range_min, lidar.range_max)

    def __call__(self, scan: Scan) -> np.ndarray:
        """Readings (m) at the trained bearings, (num_rays,)."""
        if self._layout != (len(scan.ranges), scan.angle_min, scan.angle_increment):
            self._build(scan)
        readings = self.readings(scan)
        if self.rule == "nearest":
            return readings[self._nearest]
        return np.min(np.where(self._sector, readings[None, :], np.inf), axis=1)


class Bridge:
    """A trained policy on robot data: `observation(scan, pose, goal)`, `step(...) -> (v, omega)`.

    `policy` is a `navjax.policies.Policy` (a `PolicyBundle` or a batched `obs -> action`
    callable such as `load_policy(run)`), jitted here, or None for a bridge that only builds
    observations. Keeps the last command, which the observation carries, as in training
    (`reset()` zeroes it)."""

    def __init__(self, policy: Policy | None, config: EnvConfig, rule: ResampleRule = "nearest",
                 mount_yaw: float = 0.0):
        self.policy, self.config = policy, config
        self._act = None if policy is None else jax.jit(act_of(policy))
        self.resample = ScanResampler(config, rule, mount_yaw)
        self.footprint_offset = geometry(config.robot).footprint_offset
        self.distance_scale = config.distance_scale
        self.last_command = np.zeros(2, np.float32)
        self.earlier_command = np.zeros(2, np.float32)
        self.visited = np.zeros(config.visit_cells**2, np.float32)
        # one compiled call each, not dozens of eager JAX operations (~10 ms on a busy CPU)
        self._geometry = jax.jit(self._geometry_fn)
        self._observation = jax.jit(self._observation_fn)
        self._command = jax.jit(lambda action: to_velocity(action, config.robot))

    @classmethod
    def from_run(cls, run_dir: str, rule: ResampleRule = "nearest", mount_yaw: float = 0.0, seed: int = 0) -> "Bridge":
        """The bridge of a training run's kept policy and its env config."""
        from navjax.evaluate.run_dirs import env_for_run
        from navjax.inference import load_policy

        policy = load_policy(run_dir, seed=seed)
        # the scan and goal conventions do not depend on the dynamics: build the cheap one
        return cls(policy, env_for_run(policy.meta, dynamics="kinematic").config, rule, mount_yaw)

    def reset(self) -> None:
        """A new episode: no command yet, and (with `visit_cells`) no cell visited."""
        self.last_command = np.zeros(2, np.float32)
        self.earlier_command = np.zeros(2, np.float32)
        self.visited = np.zeros(self.config.visit_cells**2, np.float32)

    def _centre(self, pose):
        """The footprint centre's (x, y, heading) from the axle pose (x, y, heading)."""
        x, y, yaw = pose[0], pose[1], pose[2]
        return jnp.stack([x + self.footprint_offset * jnp.cos(yaw), y + self.footprint_offset * jnp.sin(yaw), yaw])

    def _geometry_fn(self, pose, goal):
        centre = self._centre(pose)
        return goal_geometry(centre[:2], centre[2], goal)

    def _observation_fn(self, readings, pose, goal, command, earlier_command, visited):
        distance, error = self._geometry_fn(pose, goal)
        centre = self._centre(pose)
        if self.config.visit_cells:
            visited = mark_visit(visited, centre[:2], self.config.world.half_extent)
        obs = observation_vector(readings, distance, error, command, self.config, self.distance_scale,
                                 earlier_command=earlier_command, pose=centre, goal=goal, visited=visited)
        return obs, visited

    def goal_geometry(self, pose: Sequence[float], goal: Sequence[float]) -> tuple[float, float]:
        """(distance, heading error) from the footprint centre to the goal, as the env measures them."""
        distance, error = self._geometry(np.asarray(pose, np.float32), np.asarray(goal, np.float32))
        return float(distance), float(error)

    def observation(self, scan: Scan, pose: Sequence[float], goal: Sequence[float]) -> np.ndarray:
        """The policy's observation; with `visit_cells` it also marks the pose's cell visited."""
        obs, visited = self._observation(np.asarray(self.resample(scan), np.float32), np.asarray(pose, np.float32),
                                         np.asarray(goal, np.float32), np.asarray(self.last_command, np.float32),
                                         np.asarray(self.earlier_command, np.float32), self.visited)
        self.visited = np.asarray(visited, np.float32)
        return np.asarray(obs, np.float32)

    def command(self, action) -> tuple[float, float]:
        """A policy action in [-1, 1]^2 as (v, omega) within the training limits."""
        v, omega = self._command(np.asarray(action, np.float32))
        return float(v), float(omega)

    def step(self, scan: Scan, pose: Sequence[float], goal: Sequence[float]) -> tuple[float, float]:
        """Observation, policy, command; the command is remembered for the next observation."""
        v, omega = self.command(self._act(self.observation(scan, pose, goal)[None])[0])
        self.last_command, self.earlier_command = np.array([v, omega], np.float32), self.last_command
        return v, omega

    def reached(self, pose: Sequence[float], goal: Sequence[float]) -> bool:
        return self.goal_geometry(pose, goal)[0] <= self.config.goal_radius


__all__ = ["Bridge", "Scan", "ScanResampler"]
