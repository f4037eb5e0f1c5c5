"""Batched lidar: exact ray casting against the scene's boxes, capsules and floor, in JAX.

MJX's rangefinder tests every geom inside every physics substep and is slow on a CPU
(REFERENCE.md). The scene here has only oriented boxes (walls, box obstacles), vertical capsules
and the floor plane, so the rays are cast analytically, once per control step:

- `cast`: full 3D, for any beam direction (a tilted `wheels` robot's beams are handled exactly);
- `cast_planar`: horizontal beams only (the `kinematic` robot never tilts). Each shape reduces
  to its cross-section at the beam height, so it is exact too, at about a third of the work.

`tests/test_lidar.py` checks both against MuJoCo's own rangefinders and `mj_ray` to 1e-4 m.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from navjax.config import EnvConfig, LidarConfig
from navjax.world.geometry import arena_walls
from navjax.world.layout import Obstacles, shape_arrays

_EPS = 1e-12


@struct.dataclass
class RayScene:
    """What the beams can hit, in world coordinates."""

    box_center: jax.Array  # (B, 3)
    box_yaw: jax.Array  # (B,)
    box_half: jax.Array  # (B, 3)
    capsule_xy: jax.Array  # (C, 2)
    capsule_radius: jax.Array  # (C,)
    capsule_z: jax.Array  # (2,) bottom and top of the cylindrical part


def beam_directions(lidar: LidarConfig) -> np.ndarray:
    """Unit beam directions (R, 3) in the lidar's frame (x forward, z up)."""
    angles = np.asarray(lidar.angles(), dtype=np.float64)
    return np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=-1).astype(np.float32)


def make_scene(config: EnvConfig, obstacles: Obstacles) -> RayScene:
    """The ray scene of one world: static walls plus this world's obstacle poses."""
    world = config.world
    walls = arena_walls(world)
    wall_center = np.array([wall.center for wall in walls], np.float32)
    wall_half = np.array([wall.half for wall in walls], np.float32)
    is_box, size = shape_arrays(world)
    box_idx, cap_idx = np.flatnonzero(is_box), np.flatnonzero(~is_box)
    oh = world.obstacle_height / 2
    box_center = jnp.concatenate([
        wall_center, jnp.concatenate([obstacles.pos[box_idx], jnp.full((len(box_idx), 1), oh)], axis=-1)])
    box_half = np.concatenate([wall_half, np.concatenate([size[box_idx], np.full((len(box_idx), 1), oh)], -1)])
    return RayScene(
        box_center=box_center,
        box_yaw=jnp.concatenate([jnp.zeros(len(walls)), obstacles.yaw[box_idx]]),
        box_half=jnp.asarray(box_half, jnp.float32),
        capsule_xy=obstacles.pos[cap_idx],
        capsule_radius=jnp.asarray(size[cap_idx, 0]),
        capsule_z=jnp.array([0.0, 2 * oh]),
    )


def _safe_inverse(x: jax.Array) -> jax.Array:
    return 1.0 / jnp.where(jnp.abs(x) < _EPS, jnp.where(x < 0, -_EPS, _EPS), x)


def _ray_boxes(origin, dirs, center, yaw, half):
    """Entry distance (R, B) of rays origin + t*dirs into oriented boxes; inf on a miss."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    rel = origin - center  # (B, 3)
    o = jnp.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1], rel[:, 2]], -1)
    dx, dy, dz = dirs[:, None, 0], dirs[:, None, 1], dirs[:, None, 2]
    d = jnp.stack([c * dx + s * dy, -s * dx + c * dy, jnp.broadcast_to(dz, (dirs.shape[0], c.shape[0]))], -1)
    inv = _safe_inverse(d)  # (R, B, 3)
    t1, t2 = (-half - o) * inv, (half - o) * inv
    near = jnp.max(jnp.minimum(t1, t2), axis=-1)
    far = jnp.min(jnp.maximum(t1, t2), axis=-1)
    return jnp.where((far >= near) & (near >= 0), near, jnp.inf)


def _ray_spheres(origin, dirs, centers, radius):
    """Entry distance (R, S) into spheres; inf on a miss."""
    oc = origin - centers  # (S, 3)
    b = dirs @ oc.T  # (R, S)
    c = jnp.sum(oc**2, -1) - radius**2
    disc = b**2 - c
    t = -b - jnp.sqrt(jnp.maximum(disc, 0.0))
    return jnp.where((disc >= 0) & (t >= 0), t, jnp.inf)


def _ray_capsules(origin, dirs, xy, radius, z):
    """Entry distance (R, C) into vertical capsules (cylinder z[0]..z[1] plus end spheres)."""
    oc = origin[:2] - xy  # (C, 2)
    a = jnp.sum(dirs[:, :2] ** 2, -1)[:, None]  # (R, 1)
    b = dirs[:, :2] @ oc.T  # (R, C) (half of the usual b)
    c = jnp.sum(oc**2, -1) - radius**2
    disc = b**2 - a * c
    t = (-b - jnp.sqrt(jnp.maximum(disc, 0.0))) / jnp.maximum(a, _EPS)
    hz = origin[2] + t * dirs[:, 2:3]
    cylinder = jnp.where((disc >= 0) & (t >= 0) & (a > _EPS) & (hz >= z[0]) & (hz <= z[1]), t, jnp.inf)
    ends = [jnp.concatenate([xy, jnp.full((xy.shape[0], 1), zi)], -1) for zi in (z[0], z[1])]
    bottom = _ray_spheres(origin, dirs, ends[0], radius)
    top = _ray_spheres(origin, dirs, ends[1], radius)
    return jnp.minimum(cylinder, jnp.minimum(bottom, top))


def cast(origin: jax.Array, dirs: jax.Array, scene: RayScene) -> jax.Array:
    """Distance (R,) along each unit direction (R, 3) from `origin` (3,) to the first surface; inf on a miss."""
    hits = [jnp.min(_ray_boxes(origin, dirs, scene.box_center, scene.box_yaw, scene.box_half), axis=-1)]
    if scene.capsule_xy.shape[0]:
        hits.append(jnp.min(_ray_capsules(origin, dirs, scene.capsule_xy, scene.capsule_radius, scene.capsule_z), -1))
    floor = jnp.where(dirs[:, 2] < 0, -origin[2] / jnp.minimum(dirs[:, 2], -_EPS), jnp.inf)
    hits.append(floor)
    return jnp.min(jnp.stack(hits), axis=0)


def cast_planar(origin: jax.Array, cos_sin: jax.Array, scene: RayScene) -> jax.Array:
    """Distance (R,) along horizontal unit directions (R, 2) = (cos, sin) from `origin` (3,); inf on a miss.

    Equals `cast` with zero z direction: a box is a rectangle if the beam height is inside its z
    extent, a vertical capsule a circle of the radius of its cross-section there, the floor is
    never reached.
    """
    z = origin[2]
    dx, dy = cos_sin[:, None, 0], cos_sin[:, None, 1]  # (R, 1)
    # Boxes: slab test in each box's frame, x and y only.
    c, s = jnp.cos(scene.box_yaw), jnp.sin(scene.box_yaw)
    rx, ry = origin[0] - scene.box_center[:, 0], origin[1] - scene.box_center[:, 1]
    ox, oy = c * rx + s * ry, -s * rx + c * ry  # (B,)
    hx, hy = scene.box_half[:, 0], scene.box_half[:, 1]
    inv_x, inv_y = _safe_inverse(c * dx + s * dy), _safe_inverse(-s * dx + c * dy)  # (R, B)
    tx1, tx2 = (-hx - ox) * inv_x, (hx - ox) * inv_x
    ty1, ty2 = (-hy - oy) * inv_y, (hy - oy) * inv_y
    near = jnp.maximum(jnp.minimum(tx1, tx2), jnp.minimum(ty1, ty2))
    far = jnp.minimum(jnp.maximum(tx1, tx2), jnp.maximum(ty1, ty2))
    level = jnp.abs(z - scene.box_center[:, 2]) <= scene.box_half[:, 2]
    hit = jnp.min(jnp.where((far >= near) & (near >= 0) & level, near, jnp.inf), axis=-1)
    if scene.capsule_xy.shape[0]:
        # Vertical capsules: a circle, shrunk above the top or below the bottom of the cylinder.
        above = jnp.maximum(jnp.maximum(scene.capsule_z[0] - z, z - scene.capsule_z[1]), 0.0)
        radius_sq = scene.capsule_radius**2 - above**2  # (C,), negative: the beam passes over or under
        ocx, ocy = origin[0] - scene.capsule_xy[:, 0], origin[1] - scene.capsule_xy[:, 1]
        b = dx * ocx + dy * ocy  # (R, C)
        disc = b**2 - (ocx**2 + ocy**2 - radius_sq)
        t = -b - jnp.sqrt(jnp.maximum(disc, 0.0))
        ok = (disc >= 0) & (t >= 0) & (radius_sq >= 0)
        hit = jnp.minimum(hit, jnp.min(jnp.where(ok, t, jnp.inf), axis=-1))
    return hit


def ranges(distances: jax.Array, lidar: LidarConfig, key: jax.Array | None = None) -> jax.Array:
    """Lidar readings (m): misses and far hits read range_max, plus noise, clipped to the range."""
    reading = jnp.where(distances <= lidar.range_max, distances, lidar.range_max)
    if key is not None and lidar.noise_std > 0:
        reading = reading + lidar.noise_std * jax.random.normal(key, reading.shape)
    return jnp.clip(reading, lidar.range_min, lidar.range_max)
