"""Build the MuJoCo scene of a navigation task with `mujoco.MjSpec`.

The robot comes from its MJCF (`navjax.robot.model.robot_spec`: `assets/turtlebot3_burger.xml`
unless the config names another file). Around it go a walled arena, one mocap body
per obstacle slot (so obstacle poses can differ per world), a goal marker (a site: rays ignore
sites), and the lidar: one site per beam on the lidar body, each with a `rangefinder` sensor.

`kinematic` dynamics swap the free joint for planar joints (slide x, slide y, hinge yaw) and keep
the wheels as driven-but-contactless hinges, like the TurtleBot3 fake node. `wheels` dynamics keep
the free joint and add explicit contact pairs between wheels/caster and the floor: the only
contacts the physics computes. Obstacle contact is detected geometrically by the environment,
which ends the episode on collision.
"""

from __future__ import annotations

import functools
import math

import mujoco
import numpy as np

from navjax.config import EnvConfig
from navjax.robot.model import WHEELS, robot_spec
from navjax.world.geometry import arena_walls

PARKED = 100.0
"""x at which unused or not-yet-placed obstacle slots are parked, far outside any arena (m)."""


def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def _beam_quat(angle: float) -> list[float]:
    """Quaternion turning a site's z axis (the rangefinder direction) to a horizontal bearing."""
    qy = np.array([math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])  # z -> x
    qz = np.array(_yaw_quat(angle))
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, qz, qy)
    return out.tolist()


def build_spec(config: EnvConfig, lidar: bool = True, scene: bool = True) -> mujoco.MjSpec:
    """The scene as an editable spec. `lidar=False` leaves out the rangefinder sensors; `scene=False`
    leaves out walls, obstacles and goal, which take no part in the physics (they have no contacts:
    navjax detects collisions geometrically), so the `wheels` dynamics simulate robot and floor only."""
    spec = robot_spec(config.robot)
    spec.modelname = "navjax_world"
    world = config.world
    spec.option.timestep = config.physics_dt if config.dynamics == "wheels" else config.control_dt
    # Solver settings (EnvConfig.physics), chosen for MJX speed without giving up accuracy
    # (tests/test_physics.py, benchmarks/mjx_levers.py):
    # - Euler without implicit joint damping: the wheel servo is explicit and stable, since
    #   timestep * kv / wheel inertia < 1; MJX's implicitfast would also differentiate the servo
    #   while its force is clamped (native MuJoCo skips clamped actuators), slowing MJX spin-ups.
    # - Newton stops at a relative tolerance of 1e-3 (MJX's batch iterates until every world has
    #   converged); the wheel-floor problem is nearly quadratic, so it converges in 1-2 iterations
    #   and 1 line-search refinement (MJX always runs all ls_iterations of every world in a batch).
    #   Trajectories match a fully converged solve (tests/test_physics.py).
    physics = config.physics
    if physics.integrator == "euler":
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
        spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    else:
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.solver = {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "cg": mujoco.mjtSolver.mjSOL_CG}[physics.solver]
    spec.option.cone = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}[physics.cone]
    spec.option.iterations = physics.solver_iterations
    spec.option.ls_iterations = physics.ls_iterations
    spec.option.tolerance = physics.tolerance

    spec.add_material(name="floor", rgba=[0.85, 0.85, 0.8, 1])
    spec.add_material(name="wall", rgba=[0.6, 0.55, 0.5, 1])
    spec.add_material(name="obstacle", rgba=[0.8, 0.3, 0.2, 1])
    spec.add_material(name="goal", rgba=[0.1, 0.8, 0.2, 0.6])
    body = spec.worldbody
    size = world.half_extent + world.wall_thickness
    body.add_light(pos=[0, 0, 4], dir=[0, 0, -1], diffuse=[0.7, 0.7, 0.7])
    body.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[size + 0.5, size + 0.5, 0.05],
                  material="floor", contype=0, conaffinity=0)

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

    if scene:
        goal = body.add_body(name="goal", mocap=True, pos=[0, 0, 0.01])
        goal.add_site(name="goal", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[config.goal_radius, 0.005, 0],
                      material="goal")

    base = spec.body("base")
    if config.dynamics == "kinematic":
        spec.delete(spec.joint("root"))
        base.pos = [0, 0, config.robot.geometry.wheel_radius]
        base.add_joint(name="x", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0])
        base.add_joint(name="y", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 1, 0])
        base.add_joint(name="yaw", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1])
        spec.option.gravity = [0, 0, 0]
    else:
        wheel_geoms = [g for name in WHEELS for g in spec.joint(name).parent.geoms]
        casters = [g for g in base.geoms if g.name.startswith("caster")]
        for geom in wheel_geoms + casters:
            mu, spin, roll = geom.friction
            spec.add_pair(geomname1="floor", geomname2=geom.name, condim=geom.condim,
                          friction=[mu, mu, spin, roll, roll], solref=list(geom.solref), solimp=list(geom.solimp))

    if lidar:
        origin = spec.site("lidar")
        for k, angle in enumerate(config.lidar.angles()):
            origin.parent.add_site(name=f"beam_{k}", pos=list(origin.pos), quat=_beam_quat(angle), size=[0.005, 0, 0])
            spec.add_sensor(name=f"range_{k}", type=mujoco.mjtSensor.mjSENS_RANGEFINDER,
                            objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"beam_{k}", intprm=[1, 0, 0])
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
        data.qpos[3:7] = _yaw_quat(yaw)
    data.qvel[:] = 0


@functools.lru_cache(maxsize=16)
def resting_height(config: EnvConfig) -> float:
    """Base height (m) of the `wheels` robot at rest on the floor, its tyres slightly compressed.

    Spawning exactly at wheel radius would leave the wheels touching the floor at distance 0,
    where float32 contact detection (MJX) may miss the contact in the first substep and the robot
    drops ~2 mm; spawning at the settled height starts it at rest. Found by letting the robot
    settle for 2 s in native MuJoCo.
    """
    model = build_model(config, lidar=False)
    data = mujoco.MjData(model)
    data.qpos[2] = config.robot.geometry.wheel_radius - 1e-4  # in contact from the first step
    mujoco.mj_step(model, data, nstep=int(round(2.0 / model.opt.timestep)))
    return float(data.qpos[2])


def set_obstacles(model: mujoco.MjModel, data: mujoco.MjData, positions: np.ndarray, yaws: np.ndarray,
                  goal: np.ndarray | None = None) -> None:
    """Write obstacle poses (K,2), (K,) and optionally the goal (2,) into the mocap state."""
    k = len(yaws)
    data.mocap_pos[:k, :2] = positions
    for i, yaw in enumerate(yaws):
        data.mocap_quat[i] = _yaw_quat(float(yaw))
    if goal is not None:
        data.mocap_pos[k, :2] = goal
