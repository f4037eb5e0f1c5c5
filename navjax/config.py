"""Typed configuration of a navigation task: robot, lidar, world and episode rules.

Every constant an environment uses lives here with its unit and its source. Configs are frozen
dataclasses, hashable, so they can be closed over by jitted functions as static data.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

Dynamics = Literal["kinematic", "wheels"]
ObstacleKind = Literal["box", "capsule"]


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """TurtleBot3 Burger-like differential drive (REFERENCE.md, TurtleBot3 Burger)."""

    wheel_radius: float = 0.033
    """Wheel radius r (m)."""
    wheel_separation: float = 0.160
    """Distance L between the wheel contact points (m)."""
    footprint_offset: float = -0.032
    """x of the footprint centre (and of the lidar) in the axle frame (m)."""
    radius: float = 0.113
    """Collision disc radius around the footprint centre: half-diagonal of 178 x 138 mm (m)."""
    lidar_height: float = 0.171
    """Height of the LDS-01 scan plane above the floor (m)."""
    v_min: float = 0.0
    """Lowest commanded linear speed (m/s)."""
    v_max: float = 0.22
    """Highest commanded linear speed (m/s); paper 004 used 0.7."""
    omega_max: float = 2.0
    """Highest commanded |yaw rate| (rad/s); the Burger's limit is 2.84, paper 004 used 1.5."""


@dataclasses.dataclass(frozen=True)
class LidarConfig:
    """A planar LDS-01-like lidar built from MuJoCo rangefinders."""

    num_rays: int = 40
    """Number of beams, spread evenly over `fov`."""
    fov: float = 2 * math.pi
    """Field of view (rad), centred on the robot's heading. 2*pi means a full turn."""
    range_min: float = 0.12
    """Readings below this are clipped up to it (m)."""
    range_max: float = 3.5
    """Readings beyond this, and rays that hit nothing, read this (m)."""
    noise_std: float = 0.0
    """Standard deviation of Gaussian range noise added before clipping (m)."""

    def angles(self) -> tuple[float, ...]:
        """Beam angles relative to the heading (rad), counter-clockwise."""
        if self.num_rays == 1:
            return (0.0,)
        full_turn = math.isclose(self.fov, 2 * math.pi)
        # A full turn must not put two beams on the same bearing (-pi and +pi).
        step = self.fov / (self.num_rays if full_turn else self.num_rays - 1)
        start = -math.pi if full_turn else -self.fov / 2
        return tuple(start + i * step for i in range(self.num_rays))


@dataclasses.dataclass(frozen=True)
class ObstacleConfig:
    """One obstacle slot. Its shape is fixed; its pose is drawn per world at every reset."""

    kind: ObstacleKind = "capsule"
    size: tuple[float, float] = (0.15, 0.0)
    """Box: half-extents (hx, hy) in m. Capsule: (radius, unused)."""
    speed: float = 0.0
    """Speed (m/s) of a moving obstacle; 0 keeps it static."""

    def footprint_radius(self) -> float:
        """Radius of the smallest disc around the centre that covers the obstacle (m)."""
        if self.kind == "box":
            return math.hypot(*self.size)
        return self.size[0]


@dataclasses.dataclass(frozen=True)
class WorldConfig:
    """A square walled arena with obstacles placed on a jittered grid.

    The arena shrunk by `passage / 2` is cut into `grid x grid` cells; each obstacle gets its own
    cell, with a random offset and yaw that keep its bounding disc inside the cell shrunk by
    another `passage / 2`. Any two obstacles, and any obstacle and a wall, are therefore at least
    `passage` apart, so when `passage` exceeds the robot's diameter every free place of the arena
    is reachable from every other: no world is unsolvable.
    """

    half_extent: float = 2.0
    """The free interior is [-half_extent, half_extent]^2 (m)."""
    wall_height: float = 0.5
    wall_thickness: float = 0.05
    obstacles: tuple[ObstacleConfig, ...] = ()
    grid: int = 3
    """Cells per side of the placement grid; must satisfy grid**2 >= len(obstacles)."""
    passage: float = 0.35
    """Minimum gap between obstacles and between obstacles and walls (m)."""
    obstacle_height: float = 0.5
    start_goal_distance: tuple[float, float] = (1.0, 4.0)
    """Range of the straight-line start-goal distance (m)."""
    start_clearance: float = 0.25
    """Minimum gap between the robot's footprint at the start and any obstacle or wall (m)."""
    goal_clearance: float = 0.2
    """Minimum distance from the goal point to any obstacle or wall surface (m)."""

    @property
    def num_obstacles(self) -> int:
        return len(self.obstacles)

    @property
    def moving(self) -> tuple[bool, ...]:
        return tuple(o.speed > 0 for o in self.obstacles)


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Everything that defines one navigation task."""

    world: WorldConfig = WorldConfig()
    lidar: LidarConfig = LidarConfig()
    robot: RobotConfig = RobotConfig()
    dynamics: Dynamics = "kinematic"
    """`kinematic`: exact differential-drive kinematics, no contacts (the TurtleBot3 fake node).
    `wheels`: MJX rigid-body physics, the robot driven by wheel-floor friction."""
    control_dt: float = 0.2
    """Period of one env step (s); 5 Hz is the LDS-01 scan rate."""
    physics_dt: float = 0.02
    """MuJoCo timestep of the `wheels` dynamics (s); control_dt must be a multiple of it. At 0.02 s
    the explicitly integrated wheel servo does not overshoot (timestep * kv / wheel inertia = 0.98,
    see assets/turtlebot3_burger.xml) and speeds track within 5 % (tests/test_physics.py)."""
    time_limit: float = 50.0
    """Episode timeout (s), as in turtlebot3_drlnav. A timeout is a truncation."""
    goal_radius: float = 0.2
    """Goal reached when the footprint centre is this close to the goal (m)."""
    tumble_angle: float = 0.5
    """`wheels`: episode ends as a tumble when the base tilts more than this (rad)."""
    reward: str = "navjax"
    """Name in `navjax.rewards.REWARDS`."""
    reward_overrides: tuple[tuple[str, float], ...] = ()
    """(field, value) pairs overriding the reward's paper constants."""
    goal_distance_scale: float = 0.0
    """Goal distance is divided by this in the observation; 0 means the arena diagonal."""

    @property
    def max_steps(self) -> int:
        return int(round(self.time_limit / self.control_dt))

    @property
    def substeps(self) -> int:
        return int(round(self.control_dt / self.physics_dt))

    @property
    def observation_size(self) -> int:
        return self.lidar.num_rays + 4

    def validate(self) -> "EnvConfig":
        """Raise a one-line ValueError for an inconsistent config; return self otherwise."""
        w, lid, r = self.world, self.lidar, self.robot
        checks = [
            (self.dynamics in ("kinematic", "wheels"), f"dynamics={self.dynamics!r}; allowed: 'kinematic', 'wheels'"),
            (lid.num_rays >= 1, f"num_rays={lid.num_rays}; must be >= 1"),
            (0 < lid.fov <= 2 * math.pi + 1e-9, f"fov={lid.fov}; must be in (0, 2*pi]"),
            (0 <= lid.range_min < lid.range_max, f"lidar range ({lid.range_min}, {lid.range_max}); need 0 <= min < max"),
            (lid.noise_std >= 0, f"noise_std={lid.noise_std}; must be >= 0"),
            (w.half_extent > 0, f"half_extent={w.half_extent}; must be > 0"),
            (w.grid**2 >= w.num_obstacles, f"grid={w.grid} holds {w.grid**2} obstacles, world has {w.num_obstacles}"),
            (r.v_min <= r.v_max, f"v range ({r.v_min}, {r.v_max}); need v_min <= v_max"),
            (r.omega_max > 0, f"omega_max={r.omega_max}; must be > 0"),
            (self.control_dt > 0, f"control_dt={self.control_dt}; must be > 0"),
            (self.time_limit >= self.control_dt, f"time_limit={self.time_limit}; must be >= control_dt"),
            (abs(self.substeps * self.physics_dt - self.control_dt) < 1e-9,
             f"control_dt={self.control_dt} is not a multiple of physics_dt={self.physics_dt}"),
            (0 < w.start_goal_distance[0] <= w.start_goal_distance[1],
             f"start_goal_distance={w.start_goal_distance}; need 0 < min <= max"),
        ]
        cell = (2 * w.half_extent - w.passage) / w.grid
        for i, o in enumerate(w.obstacles):
            checks.append((o.kind in ("box", "capsule"), f"obstacle {i} kind={o.kind!r}; allowed: 'box', 'capsule'"))
            checks.append((2 * o.footprint_radius() + w.passage <= cell,
                           f"obstacle {i} (radius {o.footprint_radius():.3f} m) does not fit a {cell:.3f} m cell "
                           f"with passage {w.passage} m"))
        for ok, message in checks:
            if not ok:
                raise ValueError(message)
        return self
