"""ROS-free model of a serial arm: DH kinematics, inverse kinematics, Euler-Lagrange dynamics."""
from arm_model.description import DH, Friction, Joint, Limits, Link, Motor
from arm_model.errors import DescriptionError, IKError
from arm_model.paths import config_dir, config_file
from arm_model.robot import Robot

__all__ = ["DH", "DescriptionError", "Friction", "IKError", "Joint", "Limits", "Link", "Motor",
           "Robot", "config_dir", "config_file"]
