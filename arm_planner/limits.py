"""Joint limits of a planned spline: exact worst values, reports, and uniform time scaling.

A cubic's position extremes lie at knots or where its velocity is zero, its velocity
extremes at knots or where its acceleration is zero, and its (piecewise linear, continuous)
acceleration's extremes at knots; so the checks are exact, not sampled.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline, PPoly

# Relative margin added to the time-scale factor so the scaled trajectory fits after rounding.
_SCALE_MARGIN = 1e-9


@dataclass(frozen=True)
class LimitViolation:
    """The worst excess of one joint's limit: ``value`` at ``time`` s against ``limit``.

    quantity: "position" (rad), "velocity" (rad/s) or "acceleration" (rad/s^2);
    for velocity and acceleration, value and limit are magnitudes.
    """

    joint: str
    quantity: str
    time: float
    value: float
    limit: float

    @property
    def excess(self) -> float:
        """How far beyond the limit, in the quantity's unit (> 0)."""
        return abs(self.value - self.limit) if self.quantity == "position" else \
            self.value - self.limit

    def __str__(self) -> str:
        unit = {"position": "rad", "velocity": "rad/s", "acceleration": "rad/s^2"}[self.quantity]
        size = "" if self.quantity == "position" else "|"
        return (f"{self.joint} {self.quantity} {size}{self.value:.6g}{size} {unit} at "
                f"t = {self.time:.6g} s exceeds its limit {self.limit:.6g} {unit} "
                f"by {self.excess:.6g} {unit}")


def _worst(poly: PPoly, extrema_of: PPoly, column: int) -> tuple[np.ndarray, np.ndarray]:
    """Candidate times (knots and interior stationary points) and the values there."""
    derivative = PPoly(extrema_of.c[:, :, column], extrema_of.x)
    times = np.concatenate([poly.x, derivative.roots(extrapolate=False)])
    times = times[np.isfinite(times)]
    return times, poly(times)[:, column]


def check_limits(spline: CubicSpline, joint_names, position_limits, velocity_limits,
                 acceleration_limits=None) -> list[LimitViolation]:
    """Every joint's worst excess of each limit, in joint order (empty: within all limits).

    position_limits: list of (lower, upper) rad or None; velocity_limits: (n,) rad/s,
    inf = unlimited; acceleration_limits: (n,) rad/s^2 or None (unlimited).
    """
    velocity = spline.derivative(1)
    acceleration = spline.derivative(2)
    jerk = spline.derivative(3)
    n = len(joint_names)
    accel = np.full(n, np.inf) if acceleration_limits is None else \
        np.broadcast_to(np.asarray(acceleration_limits, dtype=float), (n,))
    out = []
    for j, name in enumerate(joint_names):
        limits = position_limits[j]
        if limits is not None:
            times, values = _worst(spline, velocity, j)
            lower, upper = limits
            k_low, k_high = int(np.argmin(values)), int(np.argmax(values))
            if values[k_low] < lower:
                out.append(LimitViolation(name, "position", float(times[k_low]),
                                          float(values[k_low]), float(lower)))
            if values[k_high] > upper:
                out.append(LimitViolation(name, "position", float(times[k_high]),
                                          float(values[k_high]), float(upper)))
        for quantity, poly, extrema_of, limit in (
                ("velocity", velocity, acceleration, float(velocity_limits[j])),
                ("acceleration", acceleration, jerk, float(accel[j]))):
            if not math.isfinite(limit):
                continue
            times, values = _worst(poly, extrema_of, j)
            k = int(np.argmax(np.abs(values)))
            if abs(values[k]) > limit:
                out.append(LimitViolation(name, quantity, float(times[k]), float(abs(values[k])),
                                          limit))
    return out


def time_scale(violations: list[LimitViolation]) -> float:
    """Uniform time-scale factor >= 1 that brings velocity and acceleration within limits.

    Stretching time by k divides velocities by k and accelerations by k^2 while the
    spline's shape in joint space stays the same (the end conditions are scale-free).
    Position excesses cannot be fixed by time and are ignored here.
    """
    factor = 1.0
    for v in violations:
        if v.quantity == "velocity":
            factor = max(factor, v.value / v.limit)
        elif v.quantity == "acceleration":
            factor = max(factor, math.sqrt(v.value / v.limit))
    return factor * (1.0 + _SCALE_MARGIN) if factor > 1.0 else 1.0
