"""The robot dynamics behind one interface (the third, `contact`, is `navjax.world.contact`'s).

Both take wheel angular speeds as the command (and, under domain randomization, the world's
`navjax.randomization.Perturbation` and a jittered control period) and expose the planar pose of the axle midpoint,
the lidar's frame and the base tilt, so the environment never branches on the dynamics.

- `KinematicDynamics`: exact differential-drive kinematics integrated in closed form over one
  control period (a circular arc), no contacts: the TurtleBot3 fake node, and the fast choice.
- `WheelDynamics`: MJX rigid-body simulation of the MJCF robot, driven through velocity servos
  on the wheel hinges and wheel-floor friction contacts, `substeps` MuJoCo steps per control step.
- `navjax.world.contact.ContactDynamics`: `WheelDynamics` with the walls and obstacles in the MJX
  model, so that a collision is a contact MJX reports (`contacts = True`); it lives with the world,
  whose scene it simulates.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from mujoco import mjx

from navjax.config import EnvConfig
from navjax.robot.actions import from_wheel_speeds
from navjax.robot.floor import resting_height, robot_on_floor
from navjax.robot.model import WHEELS, geometry


def _rot_z(yaw: jax.Array) -> jax.Array:
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    zero, one = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack([jnp.stack([c, -s, zero]), jnp.stack([s, c, zero]), jnp.stack([zero, zero, one])])


def yaw_quaternion(yaw: jax.Array) -> jax.Array:
    """(..., 4) MuJoCo quaternion (w, x, y, z) of a turn by `yaw` (...,) about z."""
    half = jnp.asarray(yaw) / 2
    zero = jnp.zeros_like(half)
    return jnp.stack([jnp.cos(half), zero, zero, jnp.sin(half)], axis=-1)


def _lidar_offset(config: EnvConfig) -> jax.Array:
    """The `lidar` site relative to the axle midpoint, read from the MJCF."""
    return jnp.array(geometry(config.robot).lidar_offset)


@struct.dataclass
class PlanarState:
    pose: jax.Array  # (3,) axle-midpoint x, y (m) and heading (rad)
    velocity: jax.Array  # (2,) forward speed v (m/s) and yaw rate omega (rad/s)


class KinematicDynamics:
    planar = True
    """The base never tilts: lidar beams stay horizontal (`lidar.cast_planar`)."""

    def __init__(self, config: EnvConfig):
        self.config = config

    contacts = False
    """Collisions are the environment's geometric test."""

    def init(self, pose: jax.Array, perturbation=None, obstacles=None) -> PlanarState:
        return PlanarState(pose=pose, velocity=jnp.zeros(2))

    def step(self, state: PlanarState, wheel_speeds: jax.Array, perturbation=None, period=None,
             obstacles=None) -> PlanarState:
        if perturbation is not None:  # a wheel of radius r' turns at the speed computed for r
            wheel_speeds = wheel_speeds * perturbation.wheel_radius_scale
        v, omega = from_wheel_speeds(wheel_speeds, self.config.robot)
        dt = self.config.control_dt if period is None else period
        x, y, yaw = state.pose
        turn = omega * dt
        # Exact arc: the chord has length v*dt*sinc(turn/2) and points along the mid-arc heading.
        chord = v * dt * jnp.sinc(turn / (2 * jnp.pi))
        mid = yaw + turn / 2
        new_yaw = jnp.arctan2(jnp.sin(yaw + turn), jnp.cos(yaw + turn))
        pose = jnp.stack([x + chord * jnp.cos(mid), y + chord * jnp.sin(mid), new_yaw])
        return PlanarState(pose=pose, velocity=jnp.stack([v, omega]))

    def pose(self, state: PlanarState) -> jax.Array:
        return state.pose

    def velocity(self, state: PlanarState) -> jax.Array:
        return state.velocity

    def lidar_frame(self, state: PlanarState) -> tuple[jax.Array, jax.Array]:
        rot = _rot_z(state.pose[2])
        base = jnp.array([0.0, 0.0, geometry(self.config.robot).wheel_radius]) + jnp.append(state.pose[:2], 0.0)
        return base + rot @ _lidar_offset(self.config), rot

    def tilt(self, state: PlanarState) -> jax.Array:
        return jnp.zeros(())


class WheelDynamics:
    planar = False
    contacts = False
    """Collisions are the environment's geometric test (`navjax.world.contact`: MJX contacts)."""

    def __init__(self, config: EnvConfig, mj_model=None):
        self.config = config
        # Robot and floor only: the lidar is cast once per control step by navjax.sensors, and walls
        # and obstacles have no contacts (collisions are geometric), so MJX need not carry them
        # through every substep (`contact` carries them: see benchmarks/env_throughput.py).
        self.mj_model = robot_on_floor(config, lidar=False).compile() if mj_model is None else mj_model
        self.model = mjx.put_model(self.mj_model)
        self.template = mjx.make_data(self.mj_model)
        self.base = self.mj_model.body("base").id
        wheel_bodies = [self.mj_model.jnt_bodyid[self.mj_model.joint(name).id] for name in WHEELS]
        self.wheel_geoms = np.flatnonzero(np.isin(self.mj_model.geom_bodyid, wheel_bodies))
        self.wheel_bodies = np.asarray(wheel_bodies)
        self.caster_geoms = np.array([g for g in range(self.mj_model.ngeom)
                                      if self.mj_model.geom_bodyid[g] == self.base
                                      and self.mj_model.geom(g).name.startswith("caster")], dtype=int)
        self.spawn_height = resting_height(config)

    def init(self, pose: jax.Array, perturbation=None, obstacles=None) -> mjx.Data:
        """The robot at rest at `pose` (axle x, y, heading); with a `perturbation`, at the resting
        height of its wheel radius and mass: the axle one true radius up, less the tyre sink, which
        grows in proportion to the mass scale (the contact solver's regularisation is fixed when
        the model compiles, so a heavier robot presses the tyres in further). `obstacles` is
        unused: walls and obstacles are not in this model."""
        return mjx.kinematics(self.model, self.template.replace(qpos=self._rest_qpos(pose, perturbation)))

    def _rest_qpos(self, pose: jax.Array, perturbation) -> jax.Array:
        x, y, yaw = pose
        height = self.spawn_height
        if perturbation is not None:
            radius = geometry(self.config.robot).wheel_radius
            height = radius * perturbation.wheel_radius_scale - (radius - height) * perturbation.mass_scale
        quat = yaw_quaternion(yaw)
        # Kinematics only (`init`), not a full forward pass: until the first step only the base's
        # frame (xpos, xmat) is read, and `mjx.step` recomputes everything else from qpos, qvel and
        # ctrl, so the trajectories are bit-identical. A reset without the contact solver compiles
        # about 3x faster, and every auto-resetting program (training, evaluation) holds one.
        return self.template.qpos.at[:3].set(jnp.stack([x, y, jnp.full_like(x, height)])).at[3:7].set(quat)

    def step(self, data: mjx.Data, wheel_speeds: jax.Array, perturbation=None, period=None,
             obstacles=None) -> mjx.Data:
        model = self._model(perturbation, period)
        data = data.replace(ctrl=wheel_speeds)
        return jax.lax.fori_loop(0, self.config.substeps, lambda _, d: mjx.step(model, d), data)

    def _model(self, perturbation, period) -> mjx.Model:
        model = self.model if perturbation is None else self.perturbed_model(perturbation)
        if period is not None:
            model = model.replace(opt=model.opt.replace(timestep=period / self.config.substeps))
        return model

    def perturbed_model(self, p) -> mjx.Model:
        """The MJX model with this world's wheel radius and robot mass and inertia scales.

        A wheel radius r' edits the model as the static `wheel_radius` override does
        (`navjax.robot.model`): the wheel spheres grow to r', the casters move down by r' - r so
        that they keep touching the floor while the axle rides r' up (`init` spawns it there), and
        each wheel's inertia, MuJoCo's from the sphere at a fixed mass, scales by (r'/r)^2."""
        m, wheels, casters = self.model, self.wheel_geoms, self.caster_geoms
        scale = p.wheel_radius_scale
        rise = (scale - 1.0) * geometry(self.config.robot).wheel_radius
        robot = jnp.arange(m.body_mass.shape[0]) > 0  # every body but the world
        mass = jnp.where(robot, p.mass_scale, 1.0)
        wheel_inertia = jnp.ones(m.body_mass.shape[0]).at[self.wheel_bodies].set(scale**2)
        return m.replace(
            geom_size=m.geom_size.at[wheels, 0].multiply(scale),
            geom_rbound=m.geom_rbound.at[wheels].multiply(scale),
            geom_pos=m.geom_pos.at[casters, 2].add(-rise),
            body_mass=m.body_mass * mass, body_inertia=m.body_inertia * (mass * wheel_inertia)[:, None])

    def data(self, state) -> mjx.Data:
        """The MJX data of a state of this dynamics."""
        return state

    def _rotation(self, data: mjx.Data) -> jax.Array:
        return data.xmat[self.base]

    def pose(self, state) -> jax.Array:
        data = self.data(state)
        rot = self._rotation(data)
        return jnp.stack([data.qpos[0], data.qpos[1], jnp.arctan2(rot[1, 0], rot[0, 0])])

    def velocity(self, state) -> jax.Array:
        data = self.data(state)
        rot = self._rotation(data)
        # Free joint: linear velocity in the world frame, angular velocity in the body frame.
        return jnp.stack([rot[:, 0] @ data.qvel[:3], data.qvel[5]])

    def lidar_frame(self, state) -> tuple[jax.Array, jax.Array]:
        data = self.data(state)
        rot = self._rotation(data)
        return data.xpos[self.base] + rot @ _lidar_offset(self.config), rot

    def tilt(self, state) -> jax.Array:
        return jnp.arccos(jnp.clip(self._rotation(self.data(state))[2, 2], -1.0, 1.0))


def make_dynamics(config: EnvConfig) -> KinematicDynamics | WheelDynamics:
    """The `kinematic` or `wheels` dynamics of `config` (`contact`, the robot in the world's
    physics, is `navjax.world.contact.make_dynamics`'s)."""
    if config.dynamics == "contact":
        raise ValueError("dynamics='contact' simulates the world too: build it with navjax.world.contact.make_dynamics")
    return KinematicDynamics(config) if config.dynamics == "kinematic" else WheelDynamics(config)
