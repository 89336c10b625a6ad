"""Joint-space cubic splines through via points (paper sec. 4) and their JointTrajectory form.

Every joint gets a C2 cubic spline on the common knot times (scipy ``CubicSpline``):
``natural`` is the paper's choice (second derivative zero at both ends), ``clamped`` (zero
velocity at both ends) is the default because the arm starts and ends at rest.
"""
from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from arm_control.reference import JointTrajectory
from arm_planner.errors import PathError

SPLINE_TYPES = ("clamped", "natural")


def check_spline_type(kind: str) -> str:
    """``kind`` if it is one of SPLINE_TYPES, else PathError naming the choices."""
    if kind not in SPLINE_TYPES:
        raise PathError(f"spline: expected one of {list(SPLINE_TYPES)}, got {kind!r}")
    return kind


def joint_spline(times, positions, kind: str = "clamped") -> CubicSpline:
    """Cubic spline of every joint through its via points.

    times: (m,) s, strictly increasing, m >= 2. positions: (m, n) rad.
    Returns a CubicSpline of t (s) -> (n,) rad; ``spline(t, 1)`` rad/s, ``spline(t, 2)`` rad/s^2.
    """
    check_spline_type(kind)
    times = np.asarray(times, dtype=float)
    positions = np.asarray(positions, dtype=float)
    if times.ndim != 1 or len(times) < 2:
        raise PathError(f"times: expected at least 2 knot times for a spline, got {times.shape}")
    if positions.ndim != 2 or positions.shape[0] != len(times):
        raise PathError(f"positions: expected {len(times)} knots x n joints, "
                        f"got shape {positions.shape}")
    if np.any(np.diff(times) <= 0.0):
        bad = int(np.argmax(np.diff(times) <= 0.0)) + 1
        raise PathError(f"times[{bad}]: expected strictly increasing knot times, got "
                        f"{times[bad]:.9g} s after {times[bad - 1]:.9g} s")
    return CubicSpline(times, positions, axis=0, bc_type=kind)


def to_trajectory(spline: CubicSpline, joint_names) -> JointTrajectory:
    """The spline as knots with positions, velocities and accelerations.

    A quintic Hermite through each knot's (q, qd, qdd), as the controller samples it,
    is the cubic itself (the cubic is the unique quintic matching those six values), so
    the message reproduces the spline exactly without dense sampling.
    """
    knots = np.asarray(spline.x)
    return JointTrajectory(tuple(joint_names), knots, spline(knots), spline(knots, 1),
                           spline(knots, 2))


def hold(joint_names, positions) -> JointTrajectory:
    """A single point at t = 0 s, at rest: the target is held from the start (a step)."""
    positions = np.asarray(positions, dtype=float).reshape(1, -1)
    zero = np.zeros_like(positions)
    return JointTrajectory(tuple(joint_names), np.zeros(1), positions, zero, zero.copy())
