"""Moving obstacles, pedestrians and drifting goals never pass through anything (navjax.world.motion)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from navjax.env import make_env
from navjax.robot.model import geometry
from navjax.world import motion
from navjax.world.layout import sample_layout

STEPS = 3_000
WORLDS = 6


def _simulate(name: str, steps: int = STEPS, robot_radius: float | None = None):
    """Obstacle (and goal) motion alone for `steps` control steps in WORLDS worlds; with
    `robot_radius`, a robot of that radius stands still at each world's start."""
    env = make_env(name)
    world, dt = env.config.world, env.config.control_dt

    def one(key):
        layout = sample_layout(key, env.config)
        robot = None if robot_radius is None else (layout.start[:2], robot_radius)
        goal_velocity = jnp.array([world.goal_speed, 0.0])

        def step(carry, k):
            obstacles, goal, gv = carry
            obstacles = motion.move_obstacles(obstacles, dt, world, key=k, robot=robot)
            if world.goal_speed > 0:
                goal, gv = motion.drift_goal(goal, gv, dt, obstacles, world)
            return (obstacles, goal, gv), (obstacles.pos, goal)

        _, (pos, goal) = jax.lax.scan(step, (layout.obstacles, layout.goal, goal_velocity),
                                      jax.random.split(jax.random.fold_in(key, 7), steps))
        return layout, pos, goal

    layout, pos, goal = jax.jit(jax.vmap(one))(jax.random.split(jax.random.PRNGKey(3), WORLDS))
    if robot_radius is not None:
        return env, layout, np.asarray(pos), np.asarray(goal)
    return env, layout.obstacles, np.asarray(pos), np.asarray(goal)


def _gaps(env, first, pos):
    """Smallest gap (m) of every mover to the walls and static obstacles, and to every other mover."""
    world = env.config.world
    moving = np.flatnonzero(world.moving)
    r = motion.radii(world)[moving]
    static = jax.vmap(lambda obstacles, p: motion.static_clearance(p, obstacles, world))(first, jnp.asarray(pos[:, :, moving]))
    to_static = np.asarray(static) - r
    centres = pos[:, :, moving]
    pair = np.linalg.norm(centres[:, :, :, None] - centres[:, :, None], axis=-1) - r[:, None] - r[None]
    pair[:, :, np.arange(len(moving)), np.arange(len(moving))] = np.inf
    return to_static, pair


@pytest.mark.parametrize("name", ["dynamic", "maze_dynamic", "crowd"])
def test_movers_never_overlap_walls_obstacles_or_each_other(name):
    env, first, pos, goal = _simulate(name)
    world, dt = env.config.world, env.config.control_dt
    moving = np.flatnonzero(world.moving)
    assert len(moving) >= 3
    to_static, pair = _gaps(env, first, pos)
    assert to_static.min() >= -1e-4, f"a mover entered a wall or obstacle by {-to_static.min():.4f} m"
    assert pair.min() >= -1e-4, f"two movers overlap by {-pair.min():.4f} m"
    # Static obstacles stay where they are; movers keep moving (a frozen mover would pass trivially).
    static = np.flatnonzero(~np.array(world.moving))
    np.testing.assert_array_equal(pos[:, :, static], np.broadcast_to(np.asarray(first.pos)[:, None, static], pos[:, :, static].shape))
    travelled = np.linalg.norm(np.diff(pos[:, :, moving], axis=1), axis=-1).sum(axis=1)  # (worlds, movers)
    speed = np.array([world.slots[i].speed for i in moving])
    assert np.median(travelled / (speed * dt * STEPS)) > 0.5
    if world.goal_speed > 0:
        goal_gap = np.asarray(jax.vmap(lambda o, g: motion.static_clearance(g, o, world))(first, jnp.asarray(goal)))
        assert goal_gap.min() >= world.goal_clearance - 1e-4
        drift = np.linalg.norm(np.diff(goal, axis=1), axis=-1).sum(axis=1)
        assert np.median(drift / (world.goal_speed * dt * STEPS)) > 0.5


def test_bouncing_mover_in_a_corridor_goes_back_and_forth_on_a_line():
    env, first, pos, _ = _simulate("maze_dynamic", steps=2000)
    moving = np.flatnonzero(env.config.world.moving)
    path = pos[:, :, moving]  # (worlds, steps, movers, 2)
    spread = path.max(axis=1) - path.min(axis=1)  # (worlds, movers, 2)
    # One coordinate never changes (the corridor's axis is x or y), the other sweeps a segment.
    assert np.all(spread.min(axis=-1) < 1e-4)
    assert np.median(spread.max(axis=-1)) > 1.0
    reversals = np.sum(np.diff(np.sign(np.diff(path.sum(axis=-1), axis=1)), axis=1) != 0, axis=1)
    assert np.median(reversals) >= 2


def test_pedestrians_keep_off_the_robot_and_walk_at_their_speeds():
    env = make_env("crowd")
    radius = geometry(env.config.robot).radius
    _, layout, pos, _ = _simulate("crowd", steps=3000, robot_radius=radius)
    world = env.config.world
    moving = np.flatnonzero(world.moving)
    r = motion.radii(world)[moving]
    start = np.asarray(layout.start)[:, None, None, :2]  # the robot stands at each world's start
    gap = np.linalg.norm(pos[:, :, moving] - start, axis=-1) - r - radius
    assert gap.min() >= motion.ROBOT_MARGIN - 1e-4
    step = np.linalg.norm(np.diff(pos[:, :, moving], axis=1), axis=-1) / env.config.control_dt
    speed = np.array([world.slots[i].speed for i in moving])
    assert np.all(step.max(axis=(0, 1)) <= 1.3 * speed + 1e-4)
    # Walking to goals all over the room, pedestrians cover far more than their start's neighbourhood.
    assert np.median(pos[:, :, moving].max(axis=1) - pos[:, :, moving].min(axis=1)) > 2.0
