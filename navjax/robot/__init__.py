"""The robot: action mapping and the three dynamics (`kinematic`, `wheels`, `contact`)."""

from navjax.robot.actions import DISCRETE_ACTIONS, to_velocity, to_wheel_speeds
from navjax.robot.dynamics import ContactDynamics, KinematicDynamics, WheelDynamics, make_dynamics

__all__ = ["DISCRETE_ACTIONS", "ContactDynamics", "KinematicDynamics", "WheelDynamics", "make_dynamics", "to_velocity",
           "to_wheel_speeds"]
