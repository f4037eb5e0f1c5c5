"""The navigation environment: brax's `Env` interface over one world.

`NavEnv.reset(rng)` draws a world (obstacles, start, goal) from the key; `NavEnv.step(state,
action)` drives the robot one control period, casts the lidar, scores the step and tells the
outcome. `make_env(name, **overrides)` builds one from a scenario, and `make_vec_env(name,
num_envs)` gives N worlds in one batched, auto-resetting env (see `navjax.wrappers`).

Observation (all in [-1, 1] or [0, 1]):
    [lidar ranges / range_max (num_rays), goal distance / scale, heading error / pi,
     previous v / v_max, previous omega / omega_max]
With `observation_kind="grid40"` the flattened egocentric occupancy grid (cells x cells x 3, or 4
with episode memory; `navjax.sensors.occupancy`) built from the observed scans takes the ranges'
place. With `observation_tail="paper000"` the entries after them are paper 000's: goal distance /
scale, sin and cos of the heading error, and the last two commands (v / v_max, omega / omega_max,
the newest first); with `observation_tail="pose"` the robot's pose and goal in the map (footprint x and y /
half_extent, cos and sin of the heading, goal x and y / half_extent), and with `pose_frequencies`
= k > 0 a positional encoding of those four coordinates (8k entries), come before the four, and
with `visit_cells` = k > 0 the k x k map of the cells the robot has entered this episode follows them.
"""

from __future__ import annotations

import enum

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State
from flax import struct

from navjax import randomization
from navjax.config import EnvConfig
from navjax.rewards import RewardInput, make_reward
from navjax.robot.actions import ACTION_SETS, discrete_to_continuous, to_velocity, to_wheel_speeds
from navjax.robot.model import check_fits, geometry
from navjax.scenarios import DEFAULT_SCENARIO, configure
from navjax.sensors import lidar, occupancy
from navjax.world import maze, motion
from navjax.world.contact import make_dynamics
from navjax.world.layout import Layout, Obstacles, check_room, clearance, sample_layout


class Outcome(enum.IntEnum):
    """How an episode ended (0 while it runs)."""

    RUNNING = 0
    SUCCESS = 1
    COLLISION_WALL = 2
    COLLISION_OBSTACLE = 3
    TIMEOUT = 4
    TUMBLE = 5


@struct.dataclass
class NavState:
    """Everything that evolves in one world (the `pipeline_state` of brax's State)."""

    robot: object  # PlanarState (kinematic) or mjx.Data (wheels)
    obstacles: Obstacles
    goal: jax.Array  # (2,)
    key: jax.Array  # this world's PRNG key, advanced every step
    steps: jax.Array  # control steps taken in this episode
    command: jax.Array  # (2,) last commanded (v, omega)
    goal_distance: jax.Array
    initial_goal_distance: jax.Array
    path_length: jax.Array  # distance driven by the footprint centre (m)
    min_clearance: jax.Array  # smallest footprint-to-obstacle/wall gap so far (m)
    episode_return: jax.Array
    executed: jax.Array  # (2,) (v, omega) the robot executed last: the command unless actuators are perturbed
    perturbation: randomization.Perturbation  # this world's domain-randomization draw
    scan_history: jax.Array  # (max latency, R) past observed scans, newest first; (0, R) without latency
    goal_velocity: jax.Array  # (2,) drift of the goal (m/s); zero unless world.goal_speed > 0
    route: jax.Array  # (cells^2,) next maze cell toward the goal from each cell; (0,) without a maze
    exits: jax.Array  # (cells^2, 3) the route's exit point from each cell and its length on from there (`maze.exits`); (0, 3) unless progress_distance="maze"
    waypoint: jax.Array  # (2,) the point the observation steers to: the goal, or a maze waypoint
    scan_points: jax.Array  # (scans, R, 3) world-frame lidar returns of the occupancy grid, newest first; (0, R, 3) without it
    memory: jax.Array  # (2, M, M) uint8 episode map of the grid's `memory="episode"` (return counts, visited); (0, 0, 0) without it
    earlier_command: jax.Array  # (2,) the command before `command`
    visited: jax.Array  # (visit_cells^2,) 1 in the map cells the footprint centre has entered; (0,) without it


# fold_in constant of the key a world's perturbation is drawn from (the other streams stay unchanged)
_PERTURBATION_STREAM = 0x5EED
# ... and of the key the goal's drift direction is drawn from
_GOAL_STREAM = 0x60A1


def _wrap_angle(a: jax.Array) -> jax.Array:
    return jnp.arctan2(jnp.sin(a), jnp.cos(a))


def goal_geometry(centre: jax.Array, heading: jax.Array, goal: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(distance, heading error in [-pi, pi]) from the footprint centre, facing `heading`, to `goal`."""
    to_goal = goal - centre
    return jnp.linalg.norm(to_goal), _wrap_angle(jnp.arctan2(to_goal[1], to_goal[0]) - heading)


def observation_vector(ranges: jax.Array, goal_distance: jax.Array, heading_error: jax.Array, command: jax.Array,
                       config: EnvConfig, distance_scale: float, grid: jax.Array | None = None,
                       earlier_command: jax.Array | None = None, pose: jax.Array | None = None,
                       goal: jax.Array | None = None, visited: jax.Array | None = None) -> jax.Array:
    """The observation layout of the module docstring, from the scan (m) and the goal geometry;
    `navjax.deploy` builds real-robot observations with it too. With `observation_kind="grid40"`
    `grid` is the occupancy grid (cells, cells, channels) that leads the vector instead of the
    ranges; `observation_tail="paper000"` needs `earlier_command`, the command before `command`, and
    `observation_tail="pose"` the footprint centre's `pose` (x, y, heading) and the `goal` (x, y) in the map,
    and `visit_cells` > 0 the `visited` map (`navjax.sensors.occupancy.mark_visit`)."""
    if config.observation_kind == "grid40":
        if grid is None:
            raise ValueError("observation_kind='grid40' builds its observation from the occupancy grid "
                             "(navjax.sensors.occupancy), which was not given")
        leading = grid.reshape(-1)
    else:
        leading = ranges / config.lidar.range_max
    distance = jnp.minimum(goal_distance / distance_scale, 1.0)
    scale = jnp.array([config.robot.v_max, config.robot.omega_max])
    if config.observation_tail == "paper000":
        if earlier_command is None:
            raise ValueError("observation_tail='paper000' holds the last two commands; earlier_command was not given")
        tail = [jnp.stack([distance, jnp.sin(heading_error), jnp.cos(heading_error)]), command / scale,
                earlier_command / scale]
    else:
        tail = [jnp.stack([distance, heading_error / jnp.pi]), command / scale]
    if config.observation_tail == "pose":
        if pose is None or goal is None:
            raise ValueError("observation_tail='pose' holds the robot's pose and goal in the map; pose or goal was "
                             "not given")
        half = config.world.half_extent
        tail = [jnp.stack([pose[0] / half, pose[1] / half, jnp.cos(pose[2]), jnp.sin(pose[2]), goal[0] / half,
                           goal[1] / half]), pose_encoding(pose, goal, half, config.pose_frequencies)] + tail
    if config.visit_cells:
        if visited is None or visited.shape != (config.visit_cells**2,):
            raise ValueError(f"visit_cells={config.visit_cells} ends the observation with the visit map, "
                             f"{config.visit_cells**2} entries; visited was "
                             f"{'not given' if visited is None else f'of shape {tuple(visited.shape)}'}")
        tail.append(visited)
    return jnp.concatenate([leading] + tail)


def pose_encoding(pose: jax.Array, goal: jax.Array, half_extent: float, frequencies: int) -> jax.Array:
    """(8 * frequencies,) sin and cos of 2^j pi u, j < `frequencies`, for u in the footprint's x and
    y and the goal's x and y / half_extent: `EnvConfig.pose_frequencies`."""
    u = jnp.stack([pose[0], pose[1], goal[0], goal[1]]) / half_extent
    angle = u[:, None] * (jnp.pi * 2.0 ** jnp.arange(frequencies))  # (4, k)
    return jnp.stack([jnp.sin(angle), jnp.cos(angle)], -1).reshape(-1)


class NavEnv(Env):
    """One navigation world with brax's `Env` API; vmap it or use `make_vec_env`."""

    def __init__(self, config: EnvConfig):
        self.config = check_fits(config.validate())
        check_room(self.config)
        self.dynamics = make_dynamics(self.config)
        self.reward_fn = make_reward(self.config.reward, **dict(self.config.reward_overrides))
        self.beams = lidar.beam_directions(self.config.lidar)
        self.distance_scale = self.config.distance_scale

    # Everything above follows from the config, so two envs of one config are one env: jitted
    # functions that take the env as a static argument (the evaluator's rollout) then reuse their
    # compiled program for a rebuilt env (each seed of a run directory, each CLI call in a process).
    def __eq__(self, other):
        return type(other) is type(self) and other.config == self.config

    def __hash__(self):
        return hash((type(self), self.config))

    # -- brax Env interface -------------------------------------------------------------------
    @property
    def observation_size(self) -> int:
        return self.config.observation_size

    @property
    def action_size(self) -> int:
        return 2

    @property
    def backend(self) -> str:
        return "kinematic" if self.config.dynamics == "kinematic" else "mjx"

    @property
    def discrete_actions(self) -> np.ndarray:
        """The discrete actions of `config.action_set` (turtlebot3_drlnav's five by default) as rows
        of continuous actions in [-1, 1]^2 for this robot's limits: what a DQN policy plays."""
        count = len(ACTION_SETS[self.config.action_set])
        return np.asarray(discrete_to_continuous(np.arange(count), self.config.robot, self.config.action_set), np.float32)

    def reset(self, rng: jax.Array) -> State:
        layout_key, noise_key, world_key = jax.random.split(rng, 3)
        return self.reset_from_layout(sample_layout(layout_key, self.config), noise_key, world_key)

    def reset_from_layout(self, layout: Layout, noise_key: jax.Array, world_key: jax.Array) -> State:
        """The first state of an episode in a given world (`reset` draws the world from its key)."""
        fx, fy, heading = layout.start
        offset = geometry(self.config.robot).footprint_offset
        axle = jnp.stack([fx - offset * jnp.cos(heading), fy - offset * jnp.sin(heading), heading])
        distance = jnp.linalg.norm(layout.goal - layout.start[:2])
        rnd = self.config.randomization
        drift = jax.random.uniform(jax.random.fold_in(world_key, _GOAL_STREAM), (), minval=-jnp.pi, maxval=jnp.pi)
        perturbation = randomization.draw(jax.random.fold_in(world_key, _PERTURBATION_STREAM), rnd)
        nav = NavState(  # a perturbed wheel radius changes the spawn height
            robot=self.dynamics.init(axle, perturbation if rnd.robot else None, layout.obstacles),
            obstacles=layout.obstacles,
            goal=layout.goal, key=world_key,
            steps=jnp.zeros((), jnp.int32), command=jnp.zeros(2), goal_distance=distance,
            initial_goal_distance=distance, path_length=jnp.zeros(()), min_clearance=jnp.full((), jnp.inf),
            episode_return=jnp.zeros(()), executed=jnp.zeros(2),
            perturbation=perturbation,
            scan_history=jnp.zeros((int(rnd.latency[1]), self.config.lidar.num_rays)),
            goal_velocity=self.config.world.goal_speed * jnp.stack([jnp.cos(drift), jnp.sin(drift)]),
            route=layout.route, exits=layout.exits, waypoint=layout.goal,
            scan_points=occupancy.empty_points(self.config.occupancy, self.config.lidar.num_rays,
                                               self.config.observation_kind == "grid40"),
            memory=occupancy.empty_map(self.config.occupancy, self.config.world.half_extent,
                                       self.config.observation_kind == "grid40"),
            earlier_command=jnp.zeros(2),
            visited=jnp.zeros(self.config.visit_cells**2),
        )
        nav = nav.replace(waypoint=self.target(nav))
        sense = self._sense(nav, noise_key, fresh=True)
        nav = nav.replace(min_clearance=sense["clearance"], scan_history=sense["history"], scan_points=sense["points"],
                          memory=sense["memory"], visited=sense["visited"])
        zero = jnp.zeros(())
        info = {"truncation": zero, "outcome": jnp.zeros((), jnp.int32)}
        return State(pipeline_state=nav, obs=sense["obs"], reward=zero, done=zero, metrics={}, info=info)

    def step(self, state: State, action: jax.Array) -> State:
        cfg = self.config
        nav: NavState = state.pipeline_state
        key, noise_key = jax.random.split(nav.key)
        v, omega = to_velocity(action, cfg.robot)
        command = jnp.stack([v, omega])
        rnd, period = cfg.randomization, None
        if rnd.control_jitter > 0:
            period = randomization.control_period(jax.random.fold_in(noise_key, 2), cfg.control_dt, rnd.control_jitter)
        dt = cfg.control_dt if period is None else period
        executed = command
        if rnd.actuators:
            executed = randomization.actuate(nav.executed, command, nav.perturbation, dt, rnd)
        before = self.footprint(nav)
        # The obstacles move first (from where the robot was), so that the `contact` physics steps
        # the robot among them where the geometric test will look for them.
        obstacles = motion.move_obstacles(nav.obstacles, dt, cfg.world, key=jax.random.fold_in(noise_key, 3),
                                          robot=(before, geometry(cfg.robot).radius))
        robot = self.dynamics.step(nav.robot, to_wheel_speeds(executed[0], executed[1], cfg.robot),
                                   nav.perturbation if rnd.robot else None, period, obstacles)
        goal, goal_velocity = nav.goal, nav.goal_velocity
        if cfg.world.goal_speed > 0:
            goal, goal_velocity = motion.drift_goal(goal, goal_velocity, dt, obstacles, cfg.world)
        previous_waypoint = nav.waypoint
        nav = nav.replace(robot=robot, obstacles=obstacles, key=key, steps=nav.steps + 1, command=command,
                          earlier_command=nav.command, executed=executed, goal=goal, goal_velocity=goal_velocity)
        nav = nav.replace(waypoint=self.target(nav))
        sense = self._sense(nav, noise_key)
        # Progress is scored toward the goal, or with waypoints toward the waypoint the robot was
        # steering to (the next waypoint is one cell further on: its distance would jump), or
        # along the maze's route to the goal (`progress_distance="maze"`).
        progress_to, progress_from = sense["goal_distance"], nav.goal_distance
        if cfg.waypoints:
            progress_to = jnp.linalg.norm(self.footprint(nav) - previous_waypoint)
            progress_from = jnp.linalg.norm(before - previous_waypoint)
        elif cfg.progress_distance == "maze":
            progress_to = maze.route_distance(self.footprint(nav), nav.exits, cfg.world, cfg.door_alignment)
            progress_from = maze.route_distance(before, nav.exits, cfg.world, cfg.door_alignment)

        reached = sense["goal_distance"] <= cfg.goal_radius
        hit_wall = sense["wall_clearance"] <= 0
        hit_obstacle = sense["obstacle_clearance"] <= 0
        if self.dynamics.contacts:  # `contact`: a collision is a touch MJX reported
            hit_wall, hit_obstacle = robot.touched[0], robot.touched[1]
        tumbled = self.dynamics.tilt(robot) > cfg.tumble_angle
        timeout = nav.steps >= cfg.max_steps
        outcome = jnp.select(
            [reached, hit_obstacle, hit_wall, tumbled, timeout],
            [Outcome.SUCCESS, Outcome.COLLISION_OBSTACLE, Outcome.COLLISION_WALL, Outcome.TUMBLE, Outcome.TIMEOUT],
            Outcome.RUNNING,
        ).astype(jnp.int32)
        reward = self.reward_fn(RewardInput(
            goal_dist=progress_to, prev_goal_dist=progress_from,
            initial_goal_dist=nav.initial_goal_distance, heading_error=sense["heading_error"], v=v, omega=omega,
            min_scan=jnp.min(sense["ranges"]), min_obstacle_dist=jnp.maximum(sense["clearance"], 0.0),
            reached=reached, collided=(hit_wall | hit_obstacle) & ~reached, v_max=cfg.robot.v_max,
            dt=cfg.control_dt, prev_omega=nav.earlier_command[1], omega_max=cfg.robot.omega_max,
        ))
        nav = nav.replace(
            goal_distance=sense["goal_distance"],
            path_length=nav.path_length + jnp.linalg.norm(self.footprint(nav) - before),
            min_clearance=jnp.minimum(nav.min_clearance, sense["clearance"]),
            episode_return=nav.episode_return + reward, scan_history=sense["history"], scan_points=sense["points"],
            memory=sense["memory"], visited=sense["visited"],
        )
        done = outcome != Outcome.RUNNING
        info = {**state.info, "truncation": (outcome == Outcome.TIMEOUT).astype(jnp.float32), "outcome": outcome}
        return state.replace(pipeline_state=nav, obs=sense["obs"], reward=reward.astype(jnp.float32),
                             done=done.astype(jnp.float32), info=info)

    # -- helpers ------------------------------------------------------------------------------
    def target(self, nav: NavState) -> jax.Array:
        """The point the observation steers to: a waypoint on the maze route, or the goal."""
        if not self.config.waypoints:
            return nav.goal
        return maze.waypoint(self.footprint(nav), nav.goal, nav.route, self.config.world)

    def footprint(self, nav: NavState) -> jax.Array:
        """xy of the footprint centre (the lidar's axis) in the world."""
        x, y, yaw = self.dynamics.pose(nav.robot)
        offset = geometry(self.config.robot).footprint_offset
        return jnp.stack([x + offset * jnp.cos(yaw), y + offset * jnp.sin(yaw)])

    def scan(self, nav: NavState, key: jax.Array | None = None) -> jax.Array:
        """Lidar readings (m), one per beam."""
        origin, rot = self.dynamics.lidar_frame(nav.robot)
        scene = lidar.make_scene(self.config, nav.obstacles)
        if self.dynamics.planar:  # rot is a pure yaw: rotate the beams' (cos, sin) elementwise
            c, s, bx, by = rot[0, 0], rot[1, 0], self.beams[:, 0], self.beams[:, 1]
            distances = lidar.cast_planar(origin, jnp.stack([c * bx - s * by, s * bx + c * by], -1), scene)
        else:
            distances = lidar.cast(origin, self.beams @ rot.T, scene)
        return lidar.ranges(distances, self.config.lidar, key)

    def _sense(self, nav: NavState, key: jax.Array, fresh: bool = False) -> dict[str, jax.Array]:
        """Clearances, goal geometry and the observation. The reward reads the true `ranges`; the
        observation the perturbed, delayed scan (`navjax.randomization`). `fresh`: first scan of an
        episode, which fills the latency history."""
        cfg = self.config
        centre = self.footprint(nav)
        wall, obstacle = clearance(centre, nav.obstacles, cfg.world)
        wall, obstacle = wall - geometry(cfg.robot).radius, obstacle - geometry(cfg.robot).radius
        ranges = self.scan(nav, key)
        heading = self.dynamics.pose(nav.robot)[2]
        distance, heading_error = goal_geometry(centre, heading, nav.goal)
        steer_distance = distance
        if cfg.waypoints:
            steer_distance, heading_error = goal_geometry(centre, heading, nav.waypoint)
        observed, history = ranges, nav.scan_history
        if cfg.randomization.sensor:
            observed = randomization.observe_scan(ranges, nav.perturbation, jax.random.fold_in(key, 1), cfg.lidar)
        if history.shape[0]:
            if fresh:
                history = jnp.broadcast_to(observed, history.shape)
            history, observed = randomization.delay(history, observed, nav.perturbation.latency)
        points, memory, grid = nav.scan_points, nav.memory, None
        if cfg.observation_kind == "grid40" and cfg.occupancy.memory == "episode":  # everything seen this episode
            origin, rot = self.dynamics.lidar_frame(nav.robot)
            memory, grid = occupancy.observe_memory(memory, origin, rot, self.beams, observed, cfg.lidar.range_max,
                                                    centre, geometry(cfg.robot).radius, cfg.occupancy,
                                                    cfg.world.half_extent)
        elif cfg.observation_kind == "grid40":  # the grid of the observed scan and the ones before it
            origin, rot = self.dynamics.lidar_frame(nav.robot)
            points, grid = occupancy.observe(points, origin, rot, self.beams, observed, cfg.lidar.range_max,
                                             cfg.occupancy)
        visited = nav.visited
        if cfg.visit_cells:
            visited = occupancy.mark_visit(visited, centre, cfg.world.half_extent)
        obs = observation_vector(observed, steer_distance, heading_error, nav.command, cfg, self.distance_scale, grid,
                                 nav.earlier_command, jnp.append(centre, heading), nav.goal, visited)
        return {"obs": obs, "ranges": ranges, "history": history, "points": points, "memory": memory,
                "visited": visited,
                "goal_distance": distance,
                "heading_error": heading_error,
                "wall_clearance": wall, "obstacle_clearance": obstacle, "clearance": jnp.minimum(wall, obstacle)}


def make_env(name: str = DEFAULT_SCENARIO, **overrides) -> NavEnv:
    """The single-world env of scenario `name` (see `navjax.scenarios`), with config overrides."""
    return NavEnv(configure(name, **overrides))
