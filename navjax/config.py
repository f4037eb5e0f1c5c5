"""Typed configuration of a navigation task: robot, lidar, world and episode rules.

Every constant an environment uses lives here with its unit and its source. Configs are frozen
dataclasses, hashable, so they can be closed over by jitted functions as static data.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Literal

Dynamics = Literal["kinematic", "wheels", "contact"]
DYNAMICS: tuple[str, ...] = typing.get_args(Dynamics)
"""Every robot dynamics, by name (the one place they are spelled)."""
ObstacleKind = Literal["box", "capsule"]
ObservationKind = Literal["lidar", "grid40"]


ACTION_TABLES: dict[str, tuple[tuple[float, float], ...]] = {
    # turtlebot3_drlnav's five DQN actions.
    "drlnav5": ((0.3, -1.0), (0.3, -0.5), (1.0, 0.0), (0.3, 0.5), (0.3, 1.0)),
    # Paper 001's DQN: four actions with backward enabled (its Table 1). Forward and backward at
    # full speed, turning in place at half the yaw-rate limit (the paper gives no speeds).
    "paper001": ((1.0, 0.0), (-1.0, 0.0), (0.0, 0.5), (0.0, -0.5)),
}
"""The discrete learners' action tables by name (`EnvConfig.action_set`): rows of (fraction of
v_max, fraction of omega_max)."""

ROBOT_OVERRIDES = ("wheel_radius", "wheel_separation", "footprint_offset")
"""Robot geometry that a config may override: the MJCF is edited (`navjax.robot.model`), so both
dynamics see the changed robot."""


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """The robot: its MJCF (the source of all its geometry) and the command limits it does not hold."""

    mjcf: str = ""
    """Path of a differential-drive robot MJCF (parts listed in `navjax.robot.model`); empty: the
    packaged TurtleBot3 Burger, `assets/turtlebot3_burger.xml`."""
    overrides: tuple[tuple[str, float], ...] = ()
    """(name, value) geometry edits applied to the MJCF before anything reads it; names in
    ROBOT_OVERRIDES."""
    v_min: float = 0.0
    """Lowest commanded linear speed (m/s)."""
    v_max: float = 0.22
    """Highest commanded linear speed (m/s); paper 004 used 0.7."""
    omega_max: float = 2.0
    """Highest commanded |yaw rate| (rad/s); the Burger's limit is 2.84, paper 004 used 1.5."""
    # Wheel radius and separation, footprint, lidar pose, mass and actuator limits are read from
    # the MJCF by `navjax.robot.model.geometry(robot)`, which reads this config (not vice versa).


@dataclasses.dataclass(frozen=True)
class LidarConfig:
    """A planar LDS-01-like lidar: rays cast in JAX (`navjax.sensors.lidar`), equal to MuJoCo's
    rangefinders on the same beams to 1e-4 m (tests/test_lidar.py)."""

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
    maze_cells: int = 0
    """Cells per side of a random maze that fills the arena (0: no maze). Each world carves its own
    maze from its key (`navjax.world.maze`): a random spanning tree of the cell grid, so every cell
    is reachable from every other, plus the loops `maze_loops` opens. The obstacles configured
    beside it are placed at free cell centres instead of on the placement grid."""
    maze_wall_thickness: float = 0.1
    """Thickness of the maze's internal walls (m); a corridor is one cell minus this wide."""
    maze_loops: float = 0.2
    """Probability that each wall the spanning tree keeps is opened as well, giving the maze loops."""
    maze_path_cells: tuple[int, int] = (2, 10)
    """Range of the start-to-goal path length through the maze, in cells (0: the goal may share the
    start's cell, as in the first stage of a near-goals-first curriculum)."""
    maze_door: float = 0.0
    """Width (m) of the doorway through each open maze edge. 0: open edges are fully open, so the
    corridors are one cell minus the wall thickness wide (`maze`). > 0: an open edge keeps a wall
    with a gap this wide at one of its ends (which end is drawn per edge with the maze), so the
    cells are rooms joined by doors of exactly this width where a wall meets the door's far side
    (paper 000's Env2: a minimum passage of 0.6 m)."""
    motion: Literal["bounce", "social"] = "bounce"
    """How moving obstacles move (`navjax.world.motion`). `bounce`: straight lines at constant
    speed, reflected off walls, static obstacles and each other, never passing through them.
    `social`: pedestrians walking to random goals at their slot's speed, pushed away from each
    other, the obstacles, the walls and the robot by social forces, and never entering any of them."""
    goal_speed: float = 0.0
    """Speed (m/s) at which the robot's goal drifts during an episode, bouncing off walls and
    obstacles (paper 001's shifting targets); 0 keeps it fixed."""
    pedestrians_yield: bool = True
    """`social` motion: pedestrians feel the robot and keep clear of it (True), or walk their own
    paths blind to it (False, paper 001's setting), so that one can walk into the robot; any
    touch is then a collision with an obstacle, whoever moved."""
    layout_seed: int = -1
    """>= 0: every world has the same room. The static obstacles (or the maze's walls and doors)
    are placed from this seed, not the world's key; the moving ones start at random in the
    placement cells (maze cells) the room leaves free (paper 001 trained and tested in one fixed
    world, paper 000 in one fixed maze). -1: everything drawn per world."""
    start_point: tuple[float, ...] = ()
    """(x, y): the robot's footprint centre starts here in every world, at a random heading;
    (): drawn per world."""
    goal_set: tuple[tuple[float, float], ...] = ()
    """Goals drawn uniformly from these points (paper 001's eleven targets); (): drawn anywhere.
    Either way a goal lies `start_goal_distance` from the start."""

    @property
    def maze_cell(self) -> float:
        """Side of one maze cell (m)."""
        return 2 * self.half_extent / max(self.maze_cells, 1)

    @property
    def num_maze_walls(self) -> int:
        """Wall slots of the maze: (cells - 1)^2, the walls a spanning tree of the cells leaves."""
        return (self.maze_cells - 1) ** 2 if self.maze_cells else 0

    @property
    def num_door_walls(self) -> int:
        """Door-wall slots (`maze_door` > 0): one per internal edge, 2 cells (cells - 1), since
        any edge may be open; 0 without doors."""
        return 2 * self.maze_cells * (self.maze_cells - 1) if self.maze_cells and self.maze_door > 0 else 0

    @property
    def slots(self) -> tuple[ObstacleConfig, ...]:
        """Every obstacle slot of a world: the maze's wall segments first (boxes one cell long,
        overlapping at the corners), then its door walls (one cell less the door long), then the
        configured obstacles."""
        half_length, half_thickness = (self.maze_cell + self.maze_wall_thickness) / 2, self.maze_wall_thickness / 2
        wall = ObstacleConfig(kind="box", size=(half_length, half_thickness))
        door_wall = ObstacleConfig(kind="box", size=((self.maze_cell - self.maze_door) / 2, half_thickness))
        return (wall,) * self.num_maze_walls + (door_wall,) * self.num_door_walls + tuple(self.obstacles)

    @property
    def num_obstacles(self) -> int:
        return len(self.slots)

    @property
    def moving(self) -> tuple[bool, ...]:
        return tuple(o.speed > 0 for o in self.slots)


@dataclasses.dataclass(frozen=True)
class PhysicsConfig:
    """MuJoCo solver options of the `wheels` dynamics (the timestep is EnvConfig.physics_dt).

    Defaults chosen for MJX speed on a CPU without giving up accuracy (tests/test_physics.py,
    benchmarks/mjx_levers.py)."""

    integrator: Literal["euler", "implicitfast"] = "euler"
    """`euler`: explicit, the wheel servo stable while timestep * kv / wheel inertia < 1.
    `implicitfast`: the servo's damping integrated implicitly."""
    solver: Literal["newton", "cg"] = "newton"
    solver_iterations: int = 4
    ls_iterations: int = 1
    tolerance: float = 1e-3
    """Newton's relative-improvement tolerance: the stiff tyre contact (solimp 0.99) would take 2-4
    iterations to 1e-6 in every world of an MJX batch; at 1e-3 trajectories are the same to 1 mm
    (tests/test_physics.py) and MJX is 1.1x faster."""
    cone: Literal["pyramidal", "elliptic"] = "pyramidal"


@dataclasses.dataclass(frozen=True)
class RandomizationConfig:
    """Domain randomization (`navjax.randomization`): sensor, actuator and robot perturbations.

    Every (low, high) range is drawn uniformly per world at each reset, inside jit; low == high
    fixes a perturbation (how `benchmarks/robustness.py` evaluates one). The defaults perturb
    nothing, and the env then runs the unperturbed program.
    """

    range_noise: tuple[float, float] = (0.0, 0.0)
    """Standard deviation (m) of Gaussian noise on every observed lidar beam."""
    dropout: tuple[float, float] = (0.0, 0.0)
    """Probability that an observed beam returns nothing (reads range_max)."""
    latency: tuple[int, int] = (0, 0)
    """Control steps by which the observed scan lags the robot (integers)."""
    actuator_lag: tuple[float, float] = (0.0, 0.0)
    """Time constant (s) of a first-order lag between the commanded and the executed (v, omega)."""
    linear_accel: float = 0.0
    """Largest change of executed v per second (m/s^2); 0: no limit."""
    angular_accel: float = 0.0
    """Largest change of executed omega per second (rad/s^2); 0: no limit."""
    wheel_radius_scale: tuple[float, float] = (1.0, 1.0)
    """True wheel radius over the MJCF's: the commands still use the MJCF radius, so v and omega
    come out scaled (both dynamics)."""
    mass_scale: tuple[float, float] = (1.0, 1.0)
    """Factor on every robot body's mass and inertia in the MJX model (`wheels` only: the kinematic
    robot has no mass)."""
    control_jitter: float = 0.0
    """Each control period is control_dt * (1 + u), u uniform in [-jitter, jitter], drawn per step."""

    @property
    def sensor(self) -> bool:
        return self.range_noise[1] > 0 or self.dropout[1] > 0

    @property
    def actuators(self) -> bool:
        return self.actuator_lag[1] > 0 or self.linear_accel > 0 or self.angular_accel > 0

    @property
    def robot(self) -> bool:
        return self.wheel_radius_scale != (1.0, 1.0) or self.mass_scale != (1.0, 1.0)

    def problems(self) -> list[str]:
        """One line per invalid setting (empty when the config is valid)."""
        out = []
        ranges = {"range_noise": (0.0, math.inf), "dropout": (0.0, 1.0), "latency": (0, math.inf),
                  "actuator_lag": (0.0, math.inf), "wheel_radius_scale": (1e-3, math.inf),
                  "mass_scale": (1e-3, math.inf)}
        for name, (lo, hi) in ranges.items():
            value = getattr(self, name)
            if len(value) != 2 or not lo <= value[0] <= value[1] <= hi:
                out.append(f"{name}={tuple(value)}; need {lo} <= low <= high <= {hi}")
        if any(int(x) != x for x in self.latency):
            out.append(f"latency={tuple(self.latency)}; must be whole control steps")
        if self.linear_accel < 0 or self.angular_accel < 0:
            out.append(f"linear_accel={self.linear_accel}, angular_accel={self.angular_accel}; must be >= 0")
        if not 0 <= self.control_jitter < 1:
            out.append(f"control_jitter={self.control_jitter}; must be in [0, 1)")
        return out


OBSERVATION_TAILS = {"navjax": 4, "paper000": 7, "pose": 10}
"""`EnvConfig.observation_tail` names and how many entries each adds."""


@dataclasses.dataclass(frozen=True)
class OccupancyConfig:
    """Paper 000's egocentric occupancy grid (`EnvConfig.observation_kind="grid40"`, built by
    `navjax.sensors.occupancy`): `cells x cells` cells of `resolution` m around the lidar, each
    with three channels (occupancy probability, relative distance, relative angle), from the hit
    points of the last `scans` observed lidar scans. The defaults are paper 000's 40 x 40 grid of
    5 x 5 m (sec. 4.2, G_t); `scans` and `hit_probability` are navjax's choices (the paper gives
    no accumulation rule)."""

    cells: int = 40
    """Cells per side (paper 000: 40)."""
    resolution: float = 0.125
    """Side of one cell (m; paper 000: 0.125, so the grid spans 5 x 5 m)."""
    scans: int = 10
    """Lidar scans whose returns accumulate in the grid, the newest included (2 s at the 5 Hz
    control rate, in which the robot drives up to 0.44 m at the Burger's 0.22 m/s)."""
    hit_probability: float = 0.5
    """Occupancy probability of a cell holding one lidar return; n returns (over all kept scans)
    give 1 - (1 - hit_probability)^n (0.5: 1, 2, 4 returns give 0.5, 0.75, 0.94)."""
    polar_channels: Literal["fixed", "masked", "implicit"] = "fixed"
    """`fixed`: the distance and angle channels hold each cell's centre in polar coordinates
    relative to the robot, the same in every step (paper 000). `masked`: the same values times the
    cell's occupancy probability, so they vary with what is seen (a per-feature observation
    normaliser maps constant inputs to 0). `implicit`: the observation leaves the two constant
    channels out (a third of the floats per step to move and store); a CNN encoder appends them
    to every image itself, so it computes what it computes on `fixed` (to an MLP a constant input
    is only a bias)."""
    memory: Literal["scans", "episode"] = "scans"
    """`scans`: the grid holds the returns of the last `scans` scans (paper 000's variant; what the
    robot turned away from drops out). `episode`: every return of the episode accumulates in a
    world-frame map of the arena at `resolution`, and a fourth channel, after the occupancy, marks
    the map cells the robot's footprint has covered: the grid remembers dead ends and where the
    robot has been (`navjax.sensors.occupancy`)."""

    @property
    def extent(self) -> float:
        """Side of the grid (m)."""
        return self.cells * self.resolution

    @property
    def channels(self) -> int:
        """Channels per cell in the observation: occupancy, (visited, with episode memory,) distance,
        angle (these two not with `polar_channels="implicit"`)."""
        return (2 if self.memory == "episode" else 1) + (0 if self.polar_channels == "implicit" else 2)

    def problems(self) -> list[str]:
        """One line per invalid setting (empty when the config is valid)."""
        checks = [
            (self.cells >= 1, f"occupancy.cells={self.cells}; must be >= 1"),
            (self.resolution > 0, f"occupancy.resolution={self.resolution}; must be > 0 (m)"),
            (self.scans >= 1, f"occupancy.scans={self.scans}; must be >= 1"),
            (0 < self.hit_probability <= 1, f"occupancy.hit_probability={self.hit_probability}; must be in (0, 1]"),
            (self.polar_channels in ("fixed", "masked", "implicit"),
             f"occupancy.polar_channels={self.polar_channels!r}; allowed: 'fixed', 'masked', 'implicit'"),
            (self.memory in ("scans", "episode"), f"occupancy.memory={self.memory!r}; allowed: 'scans', 'episode'"),
        ]
        return [message for ok, message in checks if not ok]


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Everything that defines one navigation task."""

    world: WorldConfig = WorldConfig()
    lidar: LidarConfig = LidarConfig()
    robot: RobotConfig = RobotConfig()
    physics: PhysicsConfig = PhysicsConfig()
    randomization: RandomizationConfig = RandomizationConfig()
    occupancy: OccupancyConfig = OccupancyConfig()
    """The occupancy grid of `observation_kind="grid40"` (unused otherwise)."""
    observation_kind: ObservationKind = "lidar"
    """`lidar`: the scan's ranges lead the observation (num_rays + 4 entries). `grid40`: paper
    000's egocentric occupancy grid (`occupancy`, cells^2 x `occupancy.channels` entries, flattened row-major
    (x ahead, y left, channel)) takes the ranges' place; the four goal and motion entries follow
    either (`navjax.env`)."""
    observation_tail: Literal["navjax", "paper000", "pose"] = "navjax"
    """The entries after the lidar ranges or the grid. `navjax` (4): goal distance / scale, heading
    error / pi, previous v / v_max, previous omega / omega_max. `paper000` (7, paper 000 sec. 4.2):
    goal distance / scale, sin and cos of the heading error, then the last two commands, each as
    v / v_max, omega / omega_max (the newest first). `pose` (10): the robot's pose and its goal in the
    map (the footprint centre's x and y / half_extent, cos and sin of the heading, the goal's x and
    y / half_extent: what a localised robot with a goal in the map frame knows, and what tells a
    reactive policy where it is in one fixed maze), then `navjax`'s four."""
    pose_frequencies: int = 0
    """With `observation_tail="pose"`, k > 0 puts a positional encoding after the six pose entries:
    sin and cos of 2^j pi u for j = 0 .. k-1 and each u of the footprint's x and y and the goal's x
    and y / half_extent (8k entries, grouped by u, then j, sin before cos): features on a map's
    scale of tens of centimetres for an MLP (at k = 6 the finest period is half_extent / 16, 0.625 m
    in paper 000's maze). Measured there, it slowed TD3's first stage (docs/results.md)."""
    visit_cells: int = 0
    """With `observation_tail="pose"`, k > 0 ends the observation with an episode memory an MLP can
    read: a k x k map over the arena (cells of 2 half_extent / k m) with 1 in every cell the
    footprint centre has entered this episode and 0 elsewhere, flattened row-major over (x, y)
    (`navjax.sensors.occupancy.mark_visit`). k = 8 gives one entry per room of paper 000's maze:
    with the pose, it tells a reactive policy which rooms it has already been through."""
    dynamics: Dynamics = "kinematic"
    """`kinematic`: exact differential-drive kinematics, no contacts (the TurtleBot3 fake node).
    `wheels`: MJX rigid-body physics, the robot driven by wheel-floor friction; collisions with
    walls and obstacles are the geometric test's. `contact`: `wheels` with the arena walls and the
    obstacles (mocap bodies, movers included) in MJX too, and a collision is a contact MJX reports
    between them and the robot's footprint collider (`navjax.world.contact.ContactDynamics`)."""
    control_dt: float = 0.2
    """Period of one env step (s); 5 Hz is the LDS-01 scan rate."""
    physics_dt: float = 0.025
    """MuJoCo timestep of the `wheels` and `contact` dynamics (s); control_dt must be a multiple of
    it. 0.025 s (8 substeps) is the coarsest step that meets the error budget against a converged
    reference (native MuJoCo at 1 ms, navjax/robot/reference.py): at most 2 cm and 2 degrees off
    after 10 s of random commands, speeds within 3 % (1.8 cm and 1.6 degrees on the worst of 8
    sequences; tests/test_converged.py, benchmarks/mjx_levers.py). The explicitly integrated wheel
    servo is stable with margin: timestep * kv / inertia is 0.62 for a wheel off the floor (below 1:
    no overshoot; see assets/turtlebot3_burger.xml). 0.04 s (5 substeps, the default until
    2026-12-24) ran the MJX physics about 1.6x faster but missed the budget on its worst sequence
    (4.2 cm, 3.6 degrees)."""
    time_limit: float = 50.0
    """Episode timeout (s), as in turtlebot3_drlnav. A timeout is a truncation."""
    goal_radius: float = 0.2
    """Goal reached when the footprint centre is this close to the goal (m)."""
    tumble_angle: float = 0.5
    """`wheels` and `contact`: episode ends as a tumble when the base tilts more than this (rad)."""
    reward: str = "navjax"
    """Name in `navjax.rewards.REWARDS`."""
    reward_overrides: tuple[tuple[str, float], ...] = ()
    """(field, value) pairs overriding the reward's paper constants."""
    goal_distance_scale: float = 0.0
    """Goal distance is divided by this in the observation; 0 means the arena diagonal."""
    action_set: str = "drlnav5"
    """The table of (v, omega) a discrete learner (DQN) plays, by name in `ACTION_TABLES`:
    turtlebot3_drlnav's five, or paper 001's four (forward,
    backward, turn left, turn right; backward needs robot.v_min <= -v_max)."""
    waypoints: bool = False
    """Replace the goal in the observation (and in the reward's progress terms) by a look-ahead
    point on the shortest path through the maze to the goal (`navjax.world.maze.waypoint`): a
    global planner on the static map feeding the learned local planner. Mazes only."""
    progress_distance: Literal["straight", "maze"] = "straight"
    """The goal distance the reward's progress terms are scored by. `straight`: the straight line,
    as every paper. `maze`: the length of the shortest route through the maze's doors
    (`navjax.world.maze.route_distance`), so a robot is paid for heading to the right door, not
    for pressing toward a goal behind a wall. It is training-time knowledge of the true maze for
    the reward only: the observation keeps the straight-line goal, and no route reaches the policy.
    Mazes with a fixed goal only."""
    door_alignment: float = 1.0
    """With `progress_distance="maze"`, how much an offset across a door (along its wall) counts in
    the distance to it (`navjax.world.maze.route_distance`): 1 is the straight line; above 1 the
    progress pays most for a path that lines up with the door before going through, rather than
    one that cuts in at an angle past its jamb."""

    @property
    def max_steps(self) -> int:
        return int(round(self.time_limit / self.control_dt))

    @property
    def substeps(self) -> int:
        return int(round(self.control_dt / self.physics_dt))

    @property
    def tail_size(self) -> int:
        """Entries after the ranges or the grid (`observation_tail`)."""
        encoding = 8 * self.pose_frequencies + self.visit_cells**2 if self.observation_tail == "pose" else 0
        return OBSERVATION_TAILS.get(self.observation_tail, 4) + encoding

    @property
    def observation_size(self) -> int:
        if self.observation_kind == "grid40":
            return self.occupancy.channels * self.occupancy.cells**2 + self.tail_size
        return self.lidar.num_rays + self.tail_size

    @property
    def distance_scale(self) -> float:
        """Goal distances are divided by this in the observation (m): goal_distance_scale, or the
        arena diagonal."""
        return self.goal_distance_scale or 2 * 2**0.5 * self.world.half_extent

    def validate(self) -> "EnvConfig":
        """Raise a one-line ValueError for an inconsistent config; return self otherwise. Whether
        the robot's MJCF can do what the config asks is `navjax.robot.model.check_fits`'s."""
        w, lid, r = self.world, self.lidar, self.robot
        checks = [
            (self.dynamics in DYNAMICS, f"dynamics={self.dynamics!r}; allowed: {', '.join(map(repr, DYNAMICS))}"),
            (lid.num_rays >= 1, f"num_rays={lid.num_rays}; must be >= 1"),
            (0 < lid.fov <= 2 * math.pi + 1e-9, f"fov={lid.fov}; must be in (0, 2*pi]"),
            (0 <= lid.range_min < lid.range_max, f"lidar range ({lid.range_min}, {lid.range_max}); need 0 <= min < max"),
            (lid.noise_std >= 0, f"noise_std={lid.noise_std}; must be >= 0"),
            (w.half_extent > 0, f"half_extent={w.half_extent}; must be > 0"),
            (w.maze_cells or w.grid**2 >= w.num_obstacles,
             f"grid={w.grid} holds {w.grid**2} obstacles, world has {w.num_obstacles}"),
            (r.v_min <= r.v_max, f"v range ({r.v_min}, {r.v_max}); need v_min <= v_max"),
            (r.omega_max > 0, f"omega_max={r.omega_max}; must be > 0"),
            (self.control_dt > 0, f"control_dt={self.control_dt}; must be > 0"),
            (self.physics.integrator in ("euler", "implicitfast"),
             f"integrator={self.physics.integrator!r}; allowed: 'euler', 'implicitfast'"),
            (self.physics.solver in ("newton", "cg"), f"solver={self.physics.solver!r}; allowed: 'newton', 'cg'"),
            (self.physics.cone in ("pyramidal", "elliptic"), f"cone={self.physics.cone!r}; allowed: 'pyramidal', 'elliptic'"),
            (self.physics.solver_iterations >= 1 and self.physics.ls_iterations >= 1,
             f"solver_iterations={self.physics.solver_iterations}, ls_iterations={self.physics.ls_iterations}; "
             f"both must be >= 1"),
            (self.time_limit >= self.control_dt, f"time_limit={self.time_limit}; must be >= control_dt"),
            (abs(self.substeps * self.physics_dt - self.control_dt) < 1e-9,
             f"control_dt={self.control_dt} is not a multiple of physics_dt={self.physics_dt}"),
            (0 < w.start_goal_distance[0] <= w.start_goal_distance[1],
             f"start_goal_distance={w.start_goal_distance}; need 0 < min <= max"),
        ]
        checks += [(False, problem) for problem in self.randomization.problems()]
        checks.append((self.observation_kind in ("lidar", "grid40"),
                       f"observation_kind={self.observation_kind!r}; allowed: 'lidar', 'grid40'"))
        checks.append((self.observation_tail in OBSERVATION_TAILS,
                       f"observation_tail={self.observation_tail!r}; allowed: "
                       f"{', '.join(map(repr, OBSERVATION_TAILS))}"))
        checks.append((self.pose_frequencies >= 0, f"pose_frequencies={self.pose_frequencies}; must be >= 0"))
        checks.append((not self.pose_frequencies or self.observation_tail == "pose",
                       f"pose_frequencies={self.pose_frequencies} encodes the pose tail; it needs observation_tail='pose' "
                       f"(not {self.observation_tail!r})"))
        checks.append((self.visit_cells >= 0, f"visit_cells={self.visit_cells}; must be >= 0"))
        checks.append((not self.visit_cells or self.observation_tail == "pose",
                       f"visit_cells={self.visit_cells} maps the visited cells in the map frame; it needs "
                       f"observation_tail='pose' (not {self.observation_tail!r})"))
        checks += [(False, problem) for problem in self.occupancy.problems()]
        checks += [
            (w.motion in ("bounce", "social"), f"motion={w.motion!r}; allowed: 'bounce', 'social'"),
            (w.goal_speed >= 0, f"goal_speed={w.goal_speed}; must be >= 0"),
            (w.layout_seed >= -1, f"layout_seed={w.layout_seed}; must be -1 (a room per world) or >= 0"),
            (len(w.start_point) in (0, 2), f"start_point={list(w.start_point)}; must be [] or [x, y]"),
            (all(max(abs(c) for c in p) <= w.half_extent - w.goal_clearance for p in w.goal_set),
             f"goal_set={[list(p) for p in w.goal_set]}; every goal must lie within "
             f"{w.half_extent - w.goal_clearance:g} m of the centre on both axes (half_extent - goal_clearance)"),
            (not w.maze_cells or not (w.start_point or w.goal_set),
             "start_point and goal_set are for open rooms; a maze draws its own (maze_cells > 0)"),
            (not self.waypoints or w.maze_cells, "waypoints=True needs a maze (maze_cells > 0)"),
            (not self.waypoints or not w.maze_door,
             f"waypoints=True steers through cell centres, not through doors; it needs maze_door=0 "
             f"(it is {w.maze_door})"),
            (self.progress_distance in ("straight", "maze"),
             f"progress_distance={self.progress_distance!r}; allowed: 'straight', 'maze'"),
            (self.progress_distance != "maze" or (w.maze_cells and not self.waypoints and not w.goal_speed),
             "progress_distance='maze' needs a maze (maze_cells > 0) with a fixed goal (goal_speed=0) and no "
             "waypoints (they score progress toward the waypoint)"),
            (self.door_alignment >= 1.0 and (self.door_alignment == 1.0 or self.progress_distance == "maze"),
             f"door_alignment={self.door_alignment}; allowed: 1 or more, and above 1 only with "
             f"progress_distance='maze' (it is {self.progress_distance!r})"),
            (self.action_set in ACTION_TABLES,
             f"action_set={self.action_set!r}; allowed: {', '.join(map(repr, ACTION_TABLES))}"),
        ]
        if w.maze_cells:
            lo, hi = w.maze_path_cells
            checks += [
                (w.maze_cells >= 2, f"maze_cells={w.maze_cells}; must be 0 (no maze) or >= 2"),
                (0 < w.maze_wall_thickness < w.maze_cell / 2,
                 f"maze_wall_thickness={w.maze_wall_thickness}; must be in (0, {w.maze_cell / 2:.3f}) for "
                 f"{w.maze_cells} cells"),
                (0 <= w.maze_loops <= 1, f"maze_loops={w.maze_loops}; must be in [0, 1]"),
                (0 <= w.maze_door <= w.maze_cell - 2 * w.maze_wall_thickness,
                 f"maze_door={w.maze_door}; must be in [0, {w.maze_cell - 2 * w.maze_wall_thickness:.3f}] m "
                 f"(a cell of {w.maze_cell:.3f} m less two wall thicknesses)"),
                (0 <= lo <= hi, f"maze_path_cells={w.maze_path_cells}; need 0 <= min <= max"),
                (len(w.obstacles) <= w.maze_cells**2 - 2,
                 f"{len(w.obstacles)} obstacles need as many free maze cells; the maze has {w.maze_cells**2 - 2}"),
            ]
        cell = (w.maze_cell - w.maze_wall_thickness) if w.maze_cells else (2 * w.half_extent - w.passage) / w.grid
        for i, o in enumerate(w.obstacles):
            checks.append((o.kind in ("box", "capsule"), f"obstacle {i} kind={o.kind!r}; allowed: 'box', 'capsule'"))
            checks.append((2 * o.footprint_radius() + w.passage <= cell,
                           f"obstacle {i} (radius {o.footprint_radius():.3f} m) does not fit a {cell:.3f} m "
                           f"{'corridor' if w.maze_cells else 'cell'} with passage {w.passage} m"))
        if self.action_set in ACTION_TABLES:
            slowest = min(row[0] for row in ACTION_TABLES[self.action_set]) * r.v_max
            checks.append((slowest >= r.v_min - 1e-9,
                           f"action_set={self.action_set!r} drives at {slowest:g} m/s; needs robot.v_min <= {slowest:g} "
                           f"(it is {r.v_min:g})"))
        for ok, message in checks:
            if not ok:
                raise ValueError(message)
        return self


# -- JSON / YAML values to typed configs -----------------------------------------------------------


def field_value(annotation, value, name: str):
    """`value` (as JSON or YAML gives it) as the type a config field is annotated with, or a
    one-line ValueError naming the field, the value and what it allows."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if dataclasses.is_dataclass(annotation):
        if isinstance(value, annotation):
            return value
        return config_from_json(annotation, value, name)
    if origin is typing.Literal:
        if value not in args:
            raise ValueError(f"{name}={value!r}; allowed: {', '.join(map(repr, args))}")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{name}={value!r}; must be a list")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(field_value(args[0], v, f"{name}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ValueError(f"{name}={list(value)!r}; must have {len(args)} entries")
        return tuple(field_value(a, v, f"{name}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if annotation is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{name}={value!r}; must be true or false")
        return value
    if annotation is int:
        if isinstance(value, bool) or not (isinstance(value, int) or (isinstance(value, float) and value.is_integer())):
            raise ValueError(f"{name}={value!r}; must be a whole number")
        return int(value)
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{name}={value!r}; must be a number")
        return float(value)
    if annotation is str:
        if not isinstance(value, str):
            raise ValueError(f"{name}={value!r}; must be a string")
        return value
    return value


def config_from_json(cls, data, name: str = ""):
    """The config dataclass `cls` from nested dicts and lists (`to_json`'s output, a config file):
    fields it lacks keep their defaults, unknown or mistyped ones raise a one-line ValueError."""
    label = name or cls.__name__
    if not isinstance(data, dict):
        raise ValueError(f"{label}: expected a mapping of fields, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ValueError(f"{label}: unknown field {unknown[0]!r}; allowed: {', '.join(names)}")
    prefix = f"{name}." if name else ""
    return cls(**{key: field_value(hints[key], value, prefix + key) for key, value in data.items()})
