"""How moving obstacles, pedestrians and a drifting goal move: one control step at a time, in JAX.

Every mover is a disc (its slot's `footprint_radius`). A step proposes a new position and accepts
it only where the disc keeps clear of the arena walls, of every static obstacle, and of every other
mover both where that mover was and where it proposes to go; otherwise the mover stays where it
was. Positions that start clear therefore stay clear whichever moves are accepted, so nothing ever
passes through anything (`tests/test_motion.py` checks this over 10 000 steps).

- `bounce` (WorldConfig.motion): constant speed along straight lines. A blocked mover reflects its
  velocity about the normal of what blocked it, so one moving along a corridor goes back and forth
  on a linear path (paper 000's Env3) and one in an open room bounces like a billiard ball.
- `social`: pedestrians (paper 001's crowd) walk toward their own random goal at their slot's
  speed, pushed away from each other, the robot, the obstacles and the walls by exponential social
  forces (Helbing and Molnar's model), and draw a new goal on arrival. They also keep clear of the
  robot's footprint, so only the robot's own motion can bring it into contact with one; with
  `pedestrians_yield=False` (paper 001) they are blind to the robot and walk into it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from navjax.config import WorldConfig
from navjax.world import geometry
from navjax.world.layout import shape_arrays

SOCIAL_TAU = 0.5
"""Relaxation time (s) with which a pedestrian's velocity approaches its desired velocity."""
SOCIAL_PUSH = 1.0
"""Strength (m/s^2) of the repulsion between a pedestrian and anything at contact distance."""
SOCIAL_RANGE = 0.3
"""Length (m) over which the social repulsion decays by a factor e."""
SOCIAL_ARRIVAL = 0.3
"""A pedestrian closer than this (m) to its goal draws a new one."""
ROBOT_MARGIN = 0.05
"""Gap (m) pedestrians keep from the robot's footprint disc, so a touch is never their doing."""
GOAL_CANDIDATES = 16
"""Random points drawn per pedestrian when it needs a new goal; the first free one is taken."""


def radii(world: WorldConfig) -> np.ndarray:
    """(K,) the disc radius of every slot (m)."""
    return np.array([o.footprint_radius() for o in world.slots], np.float32)


def _static(world: WorldConfig):
    moving = np.array(world.moving, bool)
    is_box, size = shape_arrays(world)
    return moving, is_box[~moving], size[~moving]


def static_clearance(points: jax.Array, obstacles, world: WorldConfig) -> jax.Array:
    """Distance (...,) from points (..., 2) to the nearest wall or static obstacle surface."""
    moving, is_box, size = _static(world)
    static = ~moving
    return geometry.surface_distance(points, world.half_extent, is_box, obstacles.pos[static],
                                     obstacles.yaw[static], size)


def _others(p, i, centres, radius, r):
    """Gap from a disc of radius r at p to every mover in `centres` (M, 2) but mover i."""
    gap = jnp.linalg.norm(p - centres, axis=-1) - radius - r
    return jnp.where(jnp.arange(centres.shape[0]) == i, jnp.inf, gap)


def _resolve(obstacles, proposed, world: WorldConfig, robot):
    """Accept each mover's proposed position where it keeps clear (module docstring).

    Returns (accepted (M,) bool, new positions (M, 2), unit normals (M, 2) of what blocks each
    mover at its proposal)."""
    moving = np.flatnonzero(world.moving)
    r = jnp.asarray(radii(world)[moving])
    now = obstacles.pos[moving]

    def gap(p, i):
        out = static_clearance(p, obstacles, world) - r[i]
        out = jnp.minimum(out, jnp.min(_others(p, i, now, r, r[i])))
        out = jnp.minimum(out, jnp.min(_others(p, i, proposed, r, r[i])))
        if robot is not None:
            xy, radius = robot
            out = jnp.minimum(out, jnp.linalg.norm(p - xy) - radius - ROBOT_MARGIN - r[i])
        return out

    index = jnp.arange(len(moving))
    clear = jax.vmap(gap)(proposed, index) >= 0
    normal = jax.vmap(jax.grad(gap))(proposed, index)
    normal = normal / jnp.maximum(jnp.linalg.norm(normal, axis=-1, keepdims=True), 1e-9)
    return clear, jnp.where(clear[:, None], proposed, now), normal


def _reflect(vel, normal, clear):
    """Velocity reflected about `normal` where a move was refused (reversed if it already points away)."""
    into = jnp.sum(vel * normal, axis=-1, keepdims=True)
    reflected = jnp.where(into < 0, vel - 2 * into * normal, -vel)
    return jnp.where(clear[:, None], vel, reflected)


def move_obstacles(obstacles, dt, world: WorldConfig, key: jax.Array | None = None, robot=None):
    """`obstacles` one step of `dt` seconds later (`world.motion` picks the model).

    `robot` is (footprint centre (2,), radius) for the social model, which keeps pedestrians off
    the robot unless `world.pedestrians_yield` is False; `key` draws pedestrians' new goals."""
    moving = np.flatnonzero(world.moving)
    if len(moving) == 0:
        return obstacles
    if world.motion == "social":
        return _social_step(obstacles, dt, world, key, robot if world.pedestrians_yield else None)
    vel = obstacles.vel[moving]
    clear, pos, normal = _resolve(obstacles, obstacles.pos[moving] + vel * dt, world, None)
    return obstacles.replace(pos=obstacles.pos.at[moving].set(pos),
                             vel=obstacles.vel.at[moving].set(_reflect(vel, normal, clear)))


def _social_step(obstacles, dt, world: WorldConfig, key, robot):
    moving = np.flatnonzero(world.moving)
    r = jnp.asarray(radii(world)[moving])
    speed = jnp.asarray(np.array([world.slots[i].speed for i in moving], np.float32))
    pos, vel, target = obstacles.pos[moving], obstacles.vel[moving], obstacles.target[moving]

    arrived = jnp.linalg.norm(target - pos, axis=-1) < SOCIAL_ARRIVAL
    target = jnp.where(arrived[:, None], _free_points(key, obstacles, world, r), target)

    to_target = target - pos
    desired = speed[:, None] * to_target / jnp.maximum(jnp.linalg.norm(to_target, axis=-1, keepdims=True), 1e-9)
    # Repulsion from the static scene along its distance field's gradient, then from the other
    # pedestrians and the robot along the line between the centres.
    dist, grad = jax.vmap(jax.value_and_grad(lambda p: static_clearance(p, obstacles, world)))(pos)
    force = SOCIAL_PUSH * jnp.exp((r - dist) / SOCIAL_RANGE)[:, None] * grad
    offset = pos[:, None] - pos[None]  # (M, M, 2)
    centre_gap = jnp.linalg.norm(offset, axis=-1)
    push = SOCIAL_PUSH * jnp.exp((r[:, None] + r[None] - centre_gap) / SOCIAL_RANGE)
    push = jnp.where(jnp.eye(len(moving), dtype=bool), 0.0, push)
    force += jnp.sum(push[..., None] * offset / jnp.maximum(centre_gap, 1e-9)[..., None], axis=1)
    if robot is not None:
        xy, radius = robot
        away = pos - xy
        d = jnp.linalg.norm(away, axis=-1, keepdims=True)
        force += SOCIAL_PUSH * jnp.exp((r[:, None] + radius - d) / SOCIAL_RANGE) * away / jnp.maximum(d, 1e-9)
    vel = vel + dt * ((desired - vel) / SOCIAL_TAU + force)
    top = 1.3 * speed[:, None]
    vel = vel * jnp.minimum(1.0, top / jnp.maximum(jnp.linalg.norm(vel, axis=-1, keepdims=True), 1e-9))

    clear, pos, _ = _resolve(obstacles, pos + vel * dt, world, robot)
    vel = jnp.where(clear[:, None], vel, 0.0)
    return obstacles.replace(pos=obstacles.pos.at[moving].set(pos), vel=obstacles.vel.at[moving].set(vel),
                             target=obstacles.target.at[moving].set(target))


def _free_points(key, obstacles, world: WorldConfig, r):
    """(M, 2) one random point per pedestrian that keeps its disc (plus 0.1 m) off the static scene."""
    h = world.half_extent
    points = jax.random.uniform(key, (len(r), GOAL_CANDIDATES, 2), minval=-h, maxval=h)
    ok = static_clearance(points, obstacles, world) >= r[:, None] + 0.1
    return points[jnp.arange(len(r)), jnp.argmax(ok, axis=-1)]


def drift_goal(goal, vel, dt, obstacles, world: WorldConfig):
    """The goal and its velocity one step later: `bounce` motion keeping `goal_clearance` from the
    walls and the static obstacles (paper 001's shifting targets)."""
    proposed = goal + vel * dt

    def gap(p):
        return static_clearance(p, obstacles, world) - world.goal_clearance

    clear = gap(proposed) >= 0
    normal = jax.grad(gap)(proposed)
    normal = normal / jnp.maximum(jnp.linalg.norm(normal), 1e-9)
    return jnp.where(clear, proposed, goal), _reflect(vel[None], normal[None], clear[None])[0]
