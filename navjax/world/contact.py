"""The `contact` dynamics: the robot simulated in MJX among the world's walls and obstacles.

It is `navjax.robot.dynamics.WheelDynamics` on the whole scene (`navjax.world.builder`), so it
lives with the world: the robot package does not import the world (the world is built around the
robot). `make_dynamics(config)` gives any of the three dynamics.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from mujoco import mjx

from navjax.config import EnvConfig
from navjax.robot import dynamics as robot_dynamics
from navjax.robot.dynamics import KinematicDynamics, WheelDynamics, yaw_quaternion
from navjax.robot.floor import FOOTPRINT_COLLIDER
from navjax.world.builder import build_model
from navjax.world.geometry import arena_walls


@struct.dataclass
class ContactState:
    data: mjx.Data
    touched: jax.Array  # (2,) bool: the footprint collider touched (a wall, an obstacle) in the last control step


class ContactDynamics(WheelDynamics):
    """`WheelDynamics` in the world: MJX also carries the arena walls (static boxes) and every
    obstacle slot (a mocap body, posed per world from `Obstacles` before each control step, so
    movers and pedestrians move in the physics and push the robot), each with a frictionless
    contact pair with the robot's footprint collider (`navjax.robot.floor.add_footprint_collider`).
    A collision is a contact MJX reports (distance < 0) between the collider and a wall or an
    obstacle at the start of a substep or at the end of the control step."""

    contacts = True

    def __init__(self, config: EnvConfig):
        mj_model = build_model(config, lidar=False, scene=True)
        super().__init__(config, mj_model)
        slots = range(len(config.world.slots))
        self.collider = mj_model.geom(FOOTPRINT_COLLIDER).id
        self.wall_geoms = np.array([mj_model.geom(w.name).id for w in arena_walls(config.world)])
        self.obstacle_geoms = np.array([mj_model.geom(f"obstacle_{i}").id for i in slots], dtype=int)
        self.obstacle_mocap = np.array([mj_model.body_mocapid[mj_model.body(f"obstacle_{i}").id] for i in slots],
                                       dtype=int)
        self.obstacle_z = config.world.obstacle_height / 2

    def data(self, state: ContactState) -> mjx.Data:
        return state.data

    def _place(self, data: mjx.Data, obstacles) -> mjx.Data:
        """`data` with the obstacle slots' mocap bodies at the poses of `obstacles`."""
        if obstacles is None or not len(self.obstacle_mocap):
            return data
        k = len(self.obstacle_mocap)
        pos = jnp.concatenate([obstacles.pos, jnp.full((k, 1), self.obstacle_z)], axis=-1)
        return data.replace(mocap_pos=data.mocap_pos.at[self.obstacle_mocap].set(pos),
                            mocap_quat=data.mocap_quat.at[self.obstacle_mocap].set(yaw_quaternion(obstacles.yaw)))

    def gaps(self, data: mjx.Data) -> jax.Array:
        """(2,) the smallest contact distance (m) MJX found between the footprint collider and (the
        walls, the obstacles) in `data`'s contacts (computed at the positions the last step started
        from, or by `mjx.collision`); negative when they overlap, inf without obstacles."""
        contact = data._impl.contact
        first, second = contact.geom[:, 0], contact.geom[:, 1]
        other = jnp.where(first == self.collider, second, jnp.where(second == self.collider, first, -1))
        return jnp.stack([jnp.min(jnp.where(jnp.isin(other, group), contact.dist, jnp.inf))
                          for group in (self.wall_geoms, self.obstacle_geoms)])

    def touching(self, data: mjx.Data) -> jax.Array:
        """(2,) bool: the footprint collider touches (a wall, an obstacle) in `data`'s contacts."""
        return self.gaps(data) < 0

    def init(self, pose: jax.Array, perturbation=None, obstacles=None) -> ContactState:
        data = self._place(self.template.replace(qpos=self._rest_qpos(pose, perturbation)), obstacles)
        return ContactState(data=mjx.kinematics(self.model, data), touched=jnp.zeros(2, bool))

    def step(self, state: ContactState, wheel_speeds: jax.Array, perturbation=None, period=None,
             obstacles=None) -> ContactState:
        model = self._model(perturbation, period)
        data = self._place(state.data, obstacles).replace(ctrl=wheel_speeds)

        def substep(_, carry):
            d, touched = carry
            d = mjx.step(model, d)  # its contacts are those of the positions it started from
            return d, touched | self.touching(d)

        data, touched = jax.lax.fori_loop(0, self.config.substeps, substep, (data, jnp.zeros(2, bool)))
        # ... and those of where the step ended, so a touch is reported in the step that made it
        final = mjx.collision(model, mjx.kinematics(model, data))
        return ContactState(data=final, touched=touched | self.touching(final))


def make_dynamics(config: EnvConfig) -> KinematicDynamics | WheelDynamics | ContactDynamics:
    """The dynamics `config.dynamics` names."""
    if config.dynamics == "contact":
        return ContactDynamics(config)
    return robot_dynamics.make_dynamics(config)
