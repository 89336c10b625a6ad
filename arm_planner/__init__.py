"""ROS-free planner (paper sec. 4): Cartesian or joint via points -> joint cubic splines.

``load_scenario(path_or_name)`` reads a scenario; ``plan(scenario, robot, spline,
points_per_segment)`` turns it into the ``arm_control.reference.JointTrajectory`` the
controller samples. ``node.py`` is the only module that imports rclpy.
"""
from arm_planner.cartesian import CartesianPath, ViaPoints, solve_via_points
from arm_planner.errors import LimitError, PathError, PlanningError, ScenarioError
from arm_planner.limits import LimitViolation, check_limits, time_scale
from arm_planner.planner import (Plan, make_plan, plan, plan_from_state, plan_path,
                                 spline_trajectory)
from arm_planner.scenario import LimitOptions, Scenario, load_scenario, parse_scenario, resolve
from arm_planner.spline import SPLINE_TYPES, hold, joint_spline, to_trajectory

__all__ = ["CartesianPath", "LimitError", "LimitOptions", "LimitViolation", "PathError", "Plan",
           "PlanningError", "SPLINE_TYPES", "Scenario", "ScenarioError", "ViaPoints",
           "check_limits", "hold", "joint_spline", "load_scenario", "make_plan",
           "parse_scenario", "plan", "plan_from_state", "plan_path", "resolve", "solve_via_points",
           "spline_trajectory", "time_scale", "to_trajectory"]
