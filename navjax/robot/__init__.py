"""The robot: action mapping and its dynamics (`kinematic`, `wheels`; `contact` is `navjax.world.contact`)."""

from navjax.robot.actions import DISCRETE_ACTIONS, to_velocity, to_wheel_speeds
from navjax.robot.dynamics import KinematicDynamics, WheelDynamics, make_dynamics

__all__ = ["DISCRETE_ACTIONS", "KinematicDynamics", "WheelDynamics", "make_dynamics", "to_velocity",
           "to_wheel_speeds"]
