"""Build the MuJoCo scene of a navigation task with `mujoco.MjSpec`.

The robot on its floor comes from `navjax.robot.floor.robot_on_floor` (its MJCF,
`assets/turtlebot3_burger.xml` unless the config names another file, with the dynamics' joints or
floor contacts and the lidar's rangefinders). Around it go a walled arena, one mocap body per
obstacle slot (so obstacle poses can differ per world) and a goal marker (a site: rays ignore
sites). Under the `kinematic` and `wheels` dynamics obstacle contact is detected geometrically by
the environment, which ends the episode on collision; under `contact` the robot's footprint
collider has a contact pair with every wall and obstacle slot, and MJX reports the touch.
"""

from __future__ import annotations

import mujoco
import numpy as np

from navjax.config import EnvConfig
from navjax.robot.floor import FOOTPRINT_COLLIDER, resting_height, robot_on_floor, yaw_quat
from navjax.world.geometry import arena_walls

CONTACT_CONDIM = 1
"""The `contact` dynamics' robot-world contacts are frictionless: an episode ends at the first
touch, so only the normal push (a mover shoving the robot, the robot's rebound) acts while one
lasts, and each contact costs one constraint row instead of four."""

PARKED = 100.0
"""x at which unused or not-yet-placed obstacle slots are parked, far outside any arena (m)."""


def build_spec(config: EnvConfig, lidar: bool = True, scene: bool = True) -> mujoco.MjSpec:
    """The scene as an editable spec. `lidar=False` leaves out the rangefinder sensors; `scene=False`
    leaves out walls, obstacles and goal, which take no part in the `wheels` physics (they have no
    contacts: navjax detects collisions geometrically)."""
    spec = robot_on_floor(config, lidar=lidar)
    world = config.world
    spec.add_material(name="wall", rgba=[0.6, 0.55, 0.5, 1])
    spec.add_material(name="obstacle", rgba=[0.8, 0.3, 0.2, 1])
    spec.add_material(name="goal", rgba=[0.1, 0.8, 0.2, 0.6])
    body = spec.worldbody
    for wall in arena_walls(world) if scene else ():
        body.add_geom(name=wall.name, type=mujoco.mjtGeom.mjGEOM_BOX, pos=list(wall.center), size=list(wall.half),
                      material="wall", contype=0, conaffinity=0)

    oh = world.obstacle_height / 2
    for i, obstacle in enumerate(world.slots if scene else ()):
        slot = body.add_body(name=f"obstacle_{i}", mocap=True, pos=[PARKED + 2 * i, 0, oh])
        if obstacle.kind == "box":
            slot.add_geom(name=f"obstacle_{i}", type=mujoco.mjtGeom.mjGEOM_BOX,
                          size=[obstacle.size[0], obstacle.size[1], oh], material="obstacle",
                          contype=0, conaffinity=0)
        else:
            # A vertical capsule whose cylindrical part spans the floor to the obstacle's top, so
            # a horizontal beam at lidar height sees a circle. (MJX rays do not see cylinders.)
            slot.add_geom(name=f"obstacle_{i}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                          size=[obstacle.size[0], oh, 0], material="obstacle", contype=0, conaffinity=0)

    if scene and config.dynamics == "contact":  # the robot's footprint collider touches every wall and obstacle
        for name in [wall.name for wall in arena_walls(world)] + [f"obstacle_{i}" for i in range(len(world.slots))]:
            spec.add_pair(geomname1=FOOTPRINT_COLLIDER, geomname2=name, condim=CONTACT_CONDIM)

    if scene:
        goal = body.add_body(name="goal", mocap=True, pos=[0, 0, 0.01])
        goal.add_site(name="goal", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[config.goal_radius, 0.005, 0],
                      material="goal")
    return spec


def build_model(config: EnvConfig, lidar: bool = True, scene: bool = True) -> mujoco.MjModel:
    """Compile the scene of `config` into an `MjModel` (`build_spec`'s options)."""
    return build_spec(config, lidar=lidar, scene=scene).compile()


def set_pose(model: mujoco.MjModel, data: mujoco.MjData, config: EnvConfig, x: float, y: float, yaw: float) -> None:
    """Place the robot's axle midpoint at (x, y) with heading `yaw` on the floor (zero velocity)."""
    if config.dynamics == "kinematic":
        data.qpos[:3] = [x, y, yaw]
    else:
        data.qpos[:3] = [x, y, resting_height(config)]
        data.qpos[3:7] = yaw_quat(yaw)
    data.qvel[:] = 0


def set_obstacles(model: mujoco.MjModel, data: mujoco.MjData, positions: np.ndarray, yaws: np.ndarray,
                  goal: np.ndarray | None = None) -> None:
    """Write obstacle poses (K,2), (K,) and optionally the goal (2,) into the mocap state."""
    k = len(yaws)
    data.mocap_pos[:k, :2] = positions
    for i, yaw in enumerate(yaws):
        data.mocap_quat[i] = yaw_quat(float(yaw))
    if goal is not None:
        data.mocap_pos[k, :2] = goal
