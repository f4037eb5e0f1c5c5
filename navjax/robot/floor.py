"""The robot on a floor: the MuJoCo model its dynamics simulate, before any world is added.

`robot_on_floor(config)` is the robot's MJCF (`navjax.robot.model.robot_spec`) with the
simulation options of `EnvConfig.physics`, a floor and, per dynamics: `kinematic` swaps the free
joint for planar joints (slide x, slide y, hinge yaw) and keeps the wheels as driven-but-contactless
hinges, like the TurtleBot3 fake node; `wheels` keeps the free joint and adds explicit contact
pairs between wheels/caster/chassis and the floor, the only contacts the physics computes;
`contact` is `wheels` plus a footprint collider sphere (`add_footprint_collider`), which
`navjax.world.builder` pairs with the walls and obstacles. With `lidar`
the lidar gets one site per beam, each with a `rangefinder` sensor. The `wheels` dynamics simulate
this model; `navjax.world.builder` adds the arena, obstacles and goal around it.
"""

from __future__ import annotations

import functools
import math

import mujoco
import numpy as np

from navjax.config import EnvConfig
from navjax.robot.model import WHEELS, geometry, robot_spec


def yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def _beam_quat(angle: float) -> list[float]:
    """Quaternion turning a site's z axis (the rangefinder direction) to a horizontal bearing."""
    qy = np.array([math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])  # z -> x
    qz = np.array(yaw_quat(angle))
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, qz, qy)
    return out.tolist()


def _set_options(spec: mujoco.MjSpec, config: EnvConfig) -> None:
    # Solver settings (EnvConfig.physics), chosen for MJX speed without giving up accuracy
    # (tests/test_physics.py, benchmarks/mjx_levers.py):
    # - Euler without implicit joint damping: the wheel servo is explicit and stable, since
    #   timestep * kv / wheel inertia < 1; MJX's implicitfast would also differentiate the servo
    #   while its force is clamped (native MuJoCo skips clamped actuators), slowing MJX spin-ups.
    # - Newton stops at a relative tolerance of 1e-3 (MJX's batch iterates until every world has
    #   converged); the wheel-floor problem is nearly quadratic, so it converges in 1-2 iterations
    #   and 1 line-search refinement (MJX always runs all ls_iterations of every world in a batch).
    #   Trajectories match a fully converged solve (tests/test_physics.py).
    spec.option.timestep = config.control_dt if config.dynamics == "kinematic" else config.physics_dt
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


def robot_on_floor(config: EnvConfig, lidar: bool = True) -> mujoco.MjSpec:
    """The robot on a floor as an editable spec (see the module docstring); `lidar=False` leaves
    out the rangefinder sensors."""
    spec = robot_spec(config.robot)
    spec.modelname = "navjax_world"
    _set_options(spec, config)
    spec.add_material(name="floor", rgba=[0.85, 0.85, 0.8, 1])
    size = config.world.half_extent + config.world.wall_thickness
    spec.worldbody.add_light(pos=[0, 0, 4], dir=[0, 0, -1], diffuse=[0.7, 0.7, 0.7])
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[size + 0.5, size + 0.5, 0.05],
                            material="floor", contype=0, conaffinity=0)

    base = spec.body("base")
    if config.dynamics == "kinematic":
        spec.delete(spec.joint("root"))
        base.pos = [0, 0, geometry(config.robot).wheel_radius]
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
        # The chassis box rests on the floor when the base pitches onto it (1 cm of clearance at
        # rest), which bounds the tilt as on the real robot. Frictionless (condim 1): a chassis
        # dragging on the floor is a failure case, not one whose sliding needs to be right.
        spec.add_pair(geomname1="floor", geomname2="chassis", condim=1,
                      solref=list(spec.geom("chassis").solref), solimp=list(spec.geom("chassis").solimp))
        if config.dynamics == "contact":
            add_footprint_collider(spec)

    if lidar:
        origin = spec.site("lidar")
        for k, angle in enumerate(config.lidar.angles()):
            origin.parent.add_site(name=f"beam_{k}", pos=list(origin.pos), quat=_beam_quat(angle), size=[0.005, 0, 0])
            spec.add_sensor(name=f"range_{k}", type=mujoco.mjtSensor.mjSENS_RANGEFINDER,
                            objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"beam_{k}", intprm=[1, 0, 0])
    return spec


FOOTPRINT_COLLIDER = "footprint"
"""The geom with which the `contact` dynamics' robot touches walls and obstacles."""


def add_footprint_collider(spec: mujoco.MjSpec) -> None:
    """A massless sphere of the footprint disc's radius (`geometry(robot).radius`) at the chassis
    box's centre: walls and obstacles are vertical prisms (boxes, capsules spanning the floor to
    their tops) that span its centre's height, so they first touch it where they first touch the
    disc, which is where the geometric collision test first reports a collision. (A vertical
    capsule would be the disc over the chassis' full height, but MJX's capsule-box test misses
    about 1 % of overlaps with rotated boxes, some 1 cm deep; its sphere-box test missed none in
    tests/test_contact.py's poses.) The sphere reaches below the floor, which it has no contact pair
    with. It hangs on the lidar's body, which MuJoCo's rangefinders of that body exclude, so the
    beams do not hit it."""
    chassis, holder = spec.geom("chassis"), spec.site("lidar").parent
    offset = np.zeros(3)
    if holder.name != "base":  # the lidar's body: a child of the base, not rotated
        if holder.parent.name != "base" or not np.allclose(holder.quat, [1, 0, 0, 0]):
            raise ValueError(f"the lidar's body {holder.name!r} must be an unrotated child of 'base' "
                             f"for the contact dynamics' footprint collider")
        offset = np.asarray(holder.pos)
    half_x, half_y, half_z = chassis.size
    holder.add_geom(name=FOOTPRINT_COLLIDER, type=mujoco.mjtGeom.mjGEOM_SPHERE,
                    size=[math.hypot(half_x, half_y), 0, 0], pos=(np.asarray(chassis.pos) - offset).tolist(),
                    density=0, contype=0, conaffinity=0, rgba=[0.2, 0.6, 1.0, 0.15], group=3)


@functools.lru_cache(maxsize=16)
def resting_height(config: EnvConfig) -> float:
    """Base height (m) of the `wheels` robot at rest on the floor, its tyres slightly compressed.

    Spawning exactly at wheel radius would leave the wheels touching the floor at distance 0,
    where float32 contact detection (MJX) may miss the contact in the first substep and the robot
    drops ~2 mm; spawning at the settled height starts it at rest. Found by letting the robot
    settle for 2 s in native MuJoCo.
    """
    model = robot_on_floor(config, lidar=False).compile()
    data = mujoco.MjData(model)
    data.qpos[2] = geometry(config.robot).wheel_radius - 1e-4  # in contact from the first step
    mujoco.mj_step(model, data, nstep=int(round(2.0 / model.opt.timestep)))
    return float(data.qpos[2])
