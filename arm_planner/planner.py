"""From a scenario or a Cartesian path to a JointTrajectory: IK of via points, cubic splines,
limit checks and optional uniform time scaling (paper sec. 4)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from arm_control.reference import JointTrajectory
from arm_planner.cartesian import CartesianPath, solve_via_points
from arm_planner.errors import LimitError, PathError, PlanningError
from arm_planner.limits import LimitViolation, check_limits, time_scale
from arm_planner.scenario import LimitOptions, Scenario
from arm_planner.spline import check_spline_type, hold, joint_spline, to_trajectory

DEFAULT_SPLINE = "clamped"
DEFAULT_POINTS_PER_SEGMENT = 10


@dataclass(frozen=True, eq=False)
class Plan:
    """A planned trajectory and how it was made.

    time_scale: the uniform factor (>= 1) applied to the waypoint times to fit the limits.
    duration: s, the run length: the scenario's duration stretched by time_scale.
    """

    trajectory: JointTrajectory
    time_scale: float
    duration: float


def plan(scenario: Scenario, robot, spline: str = DEFAULT_SPLINE,
         points_per_segment: int = DEFAULT_POINTS_PER_SEGMENT) -> JointTrajectory:
    """The scenario's JointTrajectory (times s from its start); see ``make_plan``."""
    return make_plan(scenario, robot, spline, points_per_segment).trajectory


def make_plan(scenario: Scenario, robot, spline: str = DEFAULT_SPLINE,
              points_per_segment: int = DEFAULT_POINTS_PER_SEGMENT) -> Plan:
    """Plan a scenario for ``robot``.

    step: one point at t = 0 holding the target (a pure step for the controller).
    joint: a spline through the joint waypoints. cartesian: every segment divided into
    ``points_per_segment`` via points, solved by IK from ``scenario.initial_positions``.
    Raises PlanningError (LimitError for limits) naming the scenario file and the waypoint.
    """
    check_spline_type(spline)
    if scenario.kind == "step":
        return Plan(hold(robot.joint_names, scenario.target), 1.0, scenario.duration)
    if scenario.kind == "joint":
        trajectory, factor = spline_trajectory(robot, scenario.times, scenario.joint_waypoints,
                                               spline, scenario.limits, scenario.source)
    else:
        trajectory, factor = plan_path(robot, scenario.path, scenario.initial_positions, spline,
                                       points_per_segment, scenario.limits, scenario.source,
                                       scenario.profile)
    return Plan(trajectory, factor, scenario.duration * factor)


def plan_path(robot, path: CartesianPath, seed, spline: str = DEFAULT_SPLINE,
              points_per_segment: int = DEFAULT_POINTS_PER_SEGMENT,
              limits: LimitOptions = LimitOptions(), source: str = "",
              profile: str = "linear") -> tuple[JointTrajectory, float]:
    """JointTrajectory through the IK of a Cartesian path's via points, and its time scale.

    seed: (n,) rad, the configuration the IK branch is chosen from (the current or the
    initial joint state). profile: see ``CartesianPath.via_points``. A path of one pose
    gives one point held from its time.
    """
    check_spline_type(spline)
    try:
        via = path.via_points(points_per_segment, profile)
    except PathError as exc:
        raise PlanningError(f"{source + ': ' if source else ''}{exc}") from None
    joints = solve_via_points(robot, via, seed, wrist_margin=limits.wrist_margin, source=source)
    return spline_trajectory(robot, via.times, joints, spline, limits, source)


# A replan whose first pose is at t = 0 must start where the flange is (within these), or the
# controller would be handed a jump; give the first pose a later time to move there instead.
START_POSITION_TOLERANCE_M = 1e-3
START_ANGLE_TOLERANCE_RAD = 1e-2


def plan_from_state(robot, path: CartesianPath, q_now, spline: str = DEFAULT_SPLINE,
                    points_per_segment: int = DEFAULT_POINTS_PER_SEGMENT,
                    limits: LimitOptions = LimitOptions(), profile: str = "linear",
                    source: str = "") -> tuple[JointTrajectory, float]:
    """Plan a Cartesian path from the arm's current joint state q_now (n,) rad, at rest.

    The path's times are s from the new trajectory's start. If the first pose is at
    t > 0, the arm moves there from q_now in joint space (q_now is the knot at t = 0);
    if it is at t = 0 it must be the current flange pose within
    START_POSITION_TOLERANCE_M and START_ANGLE_TOLERANCE_RAD, else PlanningError.
    """
    prefix = f"{source}: " if source else ""
    check_spline_type(spline)
    q_now = np.asarray(q_now, dtype=float)
    try:
        via = path.via_points(points_per_segment, profile)
    except PathError as exc:
        raise PlanningError(f"{prefix}{exc}") from None
    if path.times[0] == 0.0:
        current = robot.fkine(q_now)
        distance = float(np.linalg.norm(current[:3, 3] - path.positions[0]))
        angle = float((Rotation.from_matrix(current[:3, :3]).inv() * path.rotations[0])
                      .magnitude())
        if distance > START_POSITION_TOLERANCE_M or angle > START_ANGLE_TOLERANCE_RAD:
            raise PlanningError(
                f"{prefix}pose 0 at t = 0 s is {distance:.4g} m and {np.degrees(angle):.4g} deg "
                f"from the current flange pose (tolerance {START_POSITION_TOLERANCE_M:g} m, "
                f"{np.degrees(START_ANGLE_TOLERANCE_RAD):.3g} deg): give it a time > 0 s so "
                f"the arm can move there")
        joints = solve_via_points(robot, via, q_now, wrist_margin=limits.wrist_margin,
                                  source=source)
        times = via.times
    else:
        joints = np.vstack([q_now, solve_via_points(robot, via, q_now,
                                                    wrist_margin=limits.wrist_margin,
                                                    source=source)])
        times = np.concatenate([[0.0], via.times])
    return spline_trajectory(robot, times, joints, spline, limits, source)


def spline_trajectory(robot, times, joints, spline: str, limits: LimitOptions,
                      source: str = "") -> tuple[JointTrajectory, float]:
    """Cubic spline through (m,) s, (m, n) rad knots, checked against the robot's limits.

    Returns the trajectory and the time-scale factor used (1 unless limits.time_scaling
    had to slow it). Raises LimitError listing every excess that remains.
    """
    prefix = f"{source}: " if source else ""
    # Knots on whole nanoseconds: a message's time_from_start (sec, nanosec) then carries them
    # exactly and the controller's polynomials are the spline's own.
    times = _nanoseconds(times)
    joints = np.asarray(joints, dtype=float)
    if len(times) == 1:
        violations = _position_violations(robot, times[0], joints[0])
        if violations:
            raise _limit_error(prefix, violations, 1.0)
        return JointTrajectory(tuple(robot.joint_names), times, joints, np.zeros_like(joints),
                               np.zeros_like(joints)), 1.0
    try:
        curve = joint_spline(times, joints, spline)
    except PathError as exc:
        raise PlanningError(f"{prefix}{exc}") from None
    violations = check_limits(curve, robot.joint_names, robot.position_limits,
                              robot.velocity_limits, limits.acceleration)
    factor = 1.0
    if violations and limits.time_scaling and \
            not any(v.quantity == "position" for v in violations):
        factor = time_scale(violations)
        # Stretch about the first knot so a path that starts at t0 > 0 still starts there.
        curve = joint_spline(_nanoseconds(times[0] + (times - times[0]) * factor), joints,
                             spline)
        violations = check_limits(curve, robot.joint_names, robot.position_limits,
                                  robot.velocity_limits, limits.acceleration)
    if violations:
        raise _limit_error(prefix, violations, factor)
    return to_trajectory(curve, robot.joint_names), factor


def _nanoseconds(times) -> np.ndarray:
    """(m,) s rounded to whole nanoseconds."""
    return np.round(np.asarray(times, dtype=float) * 1e9) / 1e9


def _position_violations(robot, time: float, q: np.ndarray) -> list[LimitViolation]:
    out = []
    for name, value, limits in zip(robot.joint_names, q, robot.position_limits):
        if limits is None:
            continue
        if value < limits[0]:
            out.append(LimitViolation(name, "position", float(time), float(value), limits[0]))
        elif value > limits[1]:
            out.append(LimitViolation(name, "position", float(time), float(value), limits[1]))
    return out


def _limit_error(prefix: str, violations: list[LimitViolation], factor: float) -> LimitError:
    hint = "" if factor > 1.0 or any(v.quantity == "position" for v in violations) else \
        f" (limits.time_scaling: true would slow it by {time_scale(violations):.4g}x)"
    scaled = f" after slowing by {factor:.4g}x" if factor > 1.0 else ""
    return LimitError(f"{prefix}trajectory exceeds joint limits{scaled}: "
                      + "; ".join(str(v) for v in violations) + hint, violations)
