"""Named scenarios: each is a documented `EnvConfig`.

`make_env(name, **overrides)` in `navjax.env` starts from one of these. Obstacles are boxes and
vertical capsules only: MJX rays do not see cylinders, so the "round obstacles" of the papers are
capsules whose cylindrical part spans the lidar's scan plane.
"""

from __future__ import annotations

import dataclasses
import math
import os
import typing
from pathlib import Path

from navjax.config import OccupancyConfig, ROBOT_OVERRIDES, EnvConfig, LidarConfig, ObstacleConfig, WorldConfig, field_value
from navjax.robot.model import check_fits


def _box(hx: float, hy: float, speed: float = 0.0) -> ObstacleConfig:
    return ObstacleConfig(kind="box", size=(hx, hy), speed=speed)


def _round(radius: float, speed: float = 0.0) -> ObstacleConfig:
    return ObstacleConfig(kind="capsule", size=(radius, 0.0), speed=speed)


# TurtleBot3-scale 4 x 4 m arena with 8 static obstacles: four boxes (two of them long, wall-like)
# and four round ones, at least 0.6 m apart (about 2.7 robot widths). Dense enough that a
# controller heading straight for the goal fails in most episodes.
ARENA_OBSTACLES = (
    _box(0.24, 0.10), _box(0.22, 0.12), _box(0.18, 0.18), _box(0.15, 0.15),
    _round(0.26), _round(0.22), _round(0.20), _round(0.16),
)
ARENA = WorldConfig(half_extent=2.0, grid=3, obstacles=ARENA_OBSTACLES, passage=0.6, start_goal_distance=(1.5, 4.0))

SCENARIOS: dict[str, EnvConfig] = {
    # Paper 003, env1: an empty walled arena.
    "empty": EnvConfig(world=WorldConfig(half_extent=2.0, obstacles=(), grid=1)),
    # Paper 000, Env1: 10 x 10 m with 5 round obstacles.
    "cylinders": EnvConfig(
        world=WorldConfig(half_extent=5.0, grid=3, start_goal_distance=(2.0, 8.0),
                          obstacles=(_round(0.5), _round(0.45), _round(0.4), _round(0.4), _round(0.35))),
        time_limit=100.0,
    ),
    # Default training scenario: TurtleBot3-scale arena with static clutter.
    "arena": EnvConfig(world=ARENA),
    # `arena` with three of its round obstacles replaced by moving ones (papers 000 Env3 / 001):
    # constant speed, bouncing off the walls.
    "dynamic": EnvConfig(world=dataclasses.replace(
        ARENA, obstacles=ARENA_OBSTACLES[:5] + (_round(0.15, 0.1), _round(0.15, 0.1), _round(0.15, 0.1)))),
}

# Paper 000's Env2: a 20 x 20 m maze, drawn per world (`navjax.world.maze`): 8 x 8 cells of 2.5 m
# (2.4 m corridors, well above the paper's 0.6 m minimum), a spanning tree plus loops, start and
# goal 2-10 cells apart along the maze, and the paper's 1000-step episodes.
MAZE = WorldConfig(half_extent=10.0, maze_cells=8, maze_wall_thickness=0.1, maze_loops=0.2, maze_path_cells=(2, 10))
SCENARIOS["maze"] = EnvConfig(world=MAZE, time_limit=200.0, goal_distance_scale=5.0)
# Paper 000's Env3: the maze with three round obstacles moving back and forth along corridors.
SCENARIOS["maze_dynamic"] = dataclasses.replace(SCENARIOS["maze"], world=dataclasses.replace(
    MAZE, obstacles=(_round(0.2, 0.1), _round(0.2, 0.15), _round(0.2, 0.2))))
# Paper 000's Env2 on the paper's terms: one fixed 20 x 20 m maze (the walls carved once, from
# PAPER000_MAZE_SEED), whose 2.5 m cells are rooms joined by 0.6 m doors (`maze_door`: the paper's
# minimum passage), random start and goal 2-10 cells apart along the maze, and paper 000's state
# (the 40 x 40 occupancy grid of the last 10 scans, the goal as distance / arena diagonal, sin
# and cos of its bearing, the last two commands) and reward (`ddpg_000`). No route is given. The
# paper's layout is shown in a figure only: the cells, doors and loops are navjax's choice.
PAPER000_MAZE_SEED = 0
PAPER000_MAZE = dataclasses.replace(MAZE, maze_door=0.6, layout_seed=PAPER000_MAZE_SEED)
SCENARIOS["maze000"] = EnvConfig(world=PAPER000_MAZE, time_limit=200.0, observation_kind="grid40",
                                 observation_tail="paper000", reward="ddpg_000")
# ... its Env3: the same maze with three round obstacles moving on straight lines (bouncing off walls).
SCENARIOS["maze000_dynamic"] = dataclasses.replace(SCENARIOS["maze000"], world=dataclasses.replace(
    PAPER000_MAZE, obstacles=SCENARIOS["maze_dynamic"].world.obstacles))
# ... and navjax's generalisation: a new narrow maze drawn per world (held-out mazes in evaluation),
# read through the episode-memory grid, which keeps every return and the robot's trail.
SCENARIOS["maze000_random"] = dataclasses.replace(
    SCENARIOS["maze000"], world=dataclasses.replace(PAPER000_MAZE, layout_seed=-1),
    occupancy=OccupancyConfig(memory="episode"))
# Paper 001's crowd: a 6 x 6 m room with four pieces of furniture and twelve pedestrians walking to
# random goals at 0.10-0.30 m/s under social forces, while the robot's goal drifts at 5 cm/s. The
# reward keeps a wider berth from people than the default: its proximity penalty starts at 0.5 m
# (not 0.25 m) at twice the weight, and a collision costs 20 (chosen by tuning TD3 on the crowd;
# docs/results.md has the before and after).
PAPER001_ROOM_SEED = 9
"""The fixed room of `paper001_room`: of the first 40 seeds whose furniture keeps clear of the start
and of every target, the one whose furniture stands across the most straight start-target lines (3
of 11), so that reaching them takes a way round."""
CROWD_PEOPLE = tuple(_round(0.15, 0.10 + 0.20 * i / 11) for i in range(12))
CROWD_REWARD = (("proximity_threshold", 0.5), ("proximity_weight", 0.4), ("collision_reward", -20.0))
SCENARIOS["crowd"] = EnvConfig(reward_overrides=CROWD_REWARD, world=WorldConfig(
    half_extent=3.0, grid=5, passage=0.4, motion="social", goal_speed=0.05, start_goal_distance=(1.5, 4.5),
    obstacles=(_box(0.30, 0.12), _box(0.25, 0.15), _box(0.20, 0.20), _box(0.30, 0.10)) + CROWD_PEOPLE))
# Paper 001's own setting: one fixed room (the crowd's furniture placed once, from `layout_seed`)
# in which the robot starts at the origin and drives to one of the paper's eleven targets; the
# crowd's twelve pedestrians start at random in the free cells and walk their own paths, blind to
# the robot, so that one can walk into it (a collision). The room's size and furniture, the number
# and speeds of the pedestrians and the start are navjax's choice: the paper shows its Gazebo
# world in a figure only.
PAPER001_TARGETS = ((0.5, 0.0), (2.0, 2.0), (2.0, 1.5), (2.0, -2.0), (-1.0, -1.2), (-2.0, 1.0), (-2.4, 2.4),
                    (0.3, -1.0), (0.0, -1.0), (0.0, 2.0), (-1.0, 1.0))
"""Paper 001's eleven target locations (its Tables 2 and 3), in its order."""
SCENARIOS["paper001_room"] = dataclasses.replace(SCENARIOS["crowd"], reward_overrides=(), world=dataclasses.replace(
    SCENARIOS["crowd"].world, pedestrians_yield=False, layout_seed=PAPER001_ROOM_SEED, start_point=(0.0, 0.0),
    goal_set=PAPER001_TARGETS, start_goal_distance=(0.4, 6.0)))
# Paper 003's two worlds, in the paper's order: env1 is the larger, empty walled arena (5 x 5 m here),
# env2 a smaller one (4 x 4 m) whose four cylinders (radius 0.15 m, TurtleBot3's stage 2) make the
# robot choose a way around them. Both have the paper's 10 cm goal threshold. The paper gives
# neither size; these are navjax's choice, placed at random per world.
SCENARIOS["paper003_env1"] = EnvConfig(goal_radius=0.1, world=WorldConfig(
    half_extent=2.5, obstacles=(), grid=1, start_goal_distance=(1.0, 5.0)))
SCENARIOS["paper003_env2"] = EnvConfig(goal_radius=0.1, world=WorldConfig(
    half_extent=2.0, grid=2, passage=0.6, obstacles=(_round(0.15),) * 4, start_goal_distance=(1.0, 4.0)))

# Fixed goal sets for `python -m navjax.evaluate RUN --targets NAME` (per-target tables).
TARGET_SETS: dict[str, tuple[tuple[float, float], ...]] = {
    # Paper 001's eleven target locations (its Tables 2 and 3), 25 trials each in the paper.
    "paper001": PAPER001_TARGETS,
}

DEFAULT_SCENARIO = "arena"

# Observation presets (REFERENCE.md): paper 001's 44 inputs, papers 003/004's 14 inputs.
OBSERVATION_PRESETS: dict[str, LidarConfig] = {
    "drlnav44": LidarConfig(num_rays=40, fov=2 * math.pi),
    "front14": LidarConfig(num_rays=10, fov=math.pi),
}


def get_scenario(name: str) -> EnvConfig:
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; allowed: {', '.join(sorted(SCENARIOS))}")
    return SCENARIOS[name]


def _flat_fields(config) -> dict[str, tuple[str, ...]]:
    """Map every leaf field name of a nested config to its path, e.g. num_rays -> (lidar, num_rays)."""
    out: dict[str, tuple[str, ...]] = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            for leaf, path in _flat_fields(value).items():
                out.setdefault(leaf, (f.name,) + path)
        out[f.name] = (f.name,)
    return out


def _replace_path(config, path: tuple[str, ...], value, name: str):
    """`config` with the field at `path` set to `value`, converted to the field's type."""
    if len(path) == 1:
        hints = typing.get_type_hints(type(config))
        return dataclasses.replace(config, **{path[0]: field_value(hints[path[0]], value, name)})
    return dataclasses.replace(config, **{path[0]: _replace_path(getattr(config, path[0]), path[1:], value, name)})


def _field_path(config, key: str, leaves: dict[str, tuple[str, ...]]) -> tuple[str, ...] | None:
    """The path of option `key`: a leaf field name (`num_rays`) or a dotted path (`lidar.num_rays`)."""
    if "." not in key:
        return leaves.get(key)
    path, node = tuple(key.split(".")), config
    for part in path:
        if not dataclasses.is_dataclass(node) or part not in {f.name for f in dataclasses.fields(node)}:
            return None
        node = getattr(node, part)
    return path


def configure(name: str = DEFAULT_SCENARIO, **overrides) -> EnvConfig:
    """The scenario `name` with overrides applied and validated.

    Overrides may name any field of the config tree by its leaf name (`num_rays=10`,
    `dynamics="wheels"`, `v_max=0.7`) or its dotted path (`world.half_extent=3.0`; values are
    converted to the field's type, as from JSON or YAML), a whole sub-config (`lidar=LidarConfig(...)`),
    `observation=` one of OBSERVATION_PRESETS (keeping the scenario's noise setting), `randomization=`
    a `RandomizationConfig` or the name of one in `navjax.randomization.PRESETS`, `robot=` the
    path of a robot MJCF, or a robot geometry field of ROBOT_OVERRIDES (`wheel_radius=0.05`), which
    edits the MJCF so that both dynamics drive the changed robot.
    """
    config = get_scenario(name)
    robot = overrides.pop("robot", None)
    if isinstance(robot, (str, os.PathLike)):
        robot = dataclasses.replace(config.robot, mjcf=str(Path(robot).expanduser().resolve()))
    if robot is not None:
        config = dataclasses.replace(config, robot=robot)
    edits = tuple((key, float(overrides.pop(key))) for key in ROBOT_OVERRIDES if key in overrides)
    if edits:
        kept = tuple(item for item in config.robot.overrides if item[0] not in dict(edits))
        config = dataclasses.replace(config, robot=dataclasses.replace(config.robot, overrides=kept + edits))
    preset = overrides.pop("observation", None)
    if preset is not None:
        if preset not in OBSERVATION_PRESETS:
            raise ValueError(f"unknown observation preset {preset!r}; allowed: {', '.join(OBSERVATION_PRESETS)}")
        config = dataclasses.replace(config, lidar=dataclasses.replace(
            OBSERVATION_PRESETS[preset], noise_std=config.lidar.noise_std))
    if isinstance(overrides.get("randomization"), str):
        from navjax.randomization import preset as randomization_preset

        overrides["randomization"] = randomization_preset(overrides["randomization"])
    fields = _flat_fields(config)
    for key, value in overrides.items():
        path = _field_path(config, key, fields)
        if path is None:
            raise ValueError(f"unknown env option {key!r}; allowed: a dotted field path or {', '.join(sorted(fields))}")
        config = _replace_path(config, path, value, key)
    return check_fits(config.validate())
