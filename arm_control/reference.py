"""The desired trajectory as the controller samples it, the way ros2_controllers'
joint_trajectory_controller does (``trajectory.cpp``):

- points with positions only: linear interpolation;
- with velocities: cubic Hermite; with velocities and accelerations: quintic Hermite;
- before the first point and from the last on: hold that point's position, at rest
  (on the first and inner knots the polynomial gives the point's own velocity and
  acceleration: always the value on the right of t, which a sampled controller holds).

``JointTrajectory`` is validated at construction (names, sizes, finite values,
strictly increasing times), each rejection with its reason, as JTC validates
incoming messages. Times are seconds from the trajectory's start.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class TrajectoryError(ValueError):
    """A trajectory is malformed; the message says which field and why."""


@dataclass(frozen=True, eq=False)
class JointTrajectory:
    """A joint-space trajectory: knots at ``times`` (m,) s from start.

    positions (m, n) rad; velocities and accelerations (m, n) or None.
    """

    joint_names: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None = None
    accelerations: np.ndarray | None = None
    _coefficients: np.ndarray = field(init=False, repr=False)
    _stacked: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        names = tuple(self.joint_names)
        if not names:
            raise TrajectoryError("joint_names: expected at least one joint name, got none")
        if len(set(names)) != len(names):
            duplicated = sorted({x for x in names if names.count(x) > 1})
            raise TrajectoryError(f"joint_names: duplicated name {duplicated[0]!r}")
        times = np.asarray(self.times, dtype=float)
        n, m = len(names), len(times)
        if m == 0:
            raise TrajectoryError("points: expected at least one point, got none")
        if not np.all(np.isfinite(times)):
            raise TrajectoryError("points[*].time_from_start: expected finite times")
        if np.any(times < 0.0):
            raise TrajectoryError("points[*].time_from_start: expected times >= 0")
        steps = np.diff(times)
        if np.any(steps <= 0.0):
            bad = int(np.argmax(steps <= 0.0)) + 1
            raise TrajectoryError(f"points[{bad}].time_from_start: expected strictly increasing "
                                  f"times, got {times[bad]:.9g} s after {times[bad - 1]:.9g} s")
        arrays = {}
        for label in ("positions", "velocities", "accelerations"):
            value = getattr(self, label)
            if value is None:
                arrays[label] = None
                continue
            value = np.asarray(value, dtype=float)
            if value.shape != (m, n):
                raise TrajectoryError(f"points[*].{label}: expected {m} points x {n} joints, "
                                      f"got shape {value.shape}")
            if not np.all(np.isfinite(value)):
                point = int(np.argmax(~np.all(np.isfinite(value), axis=1)))
                raise TrajectoryError(f"points[{point}].{label}: expected finite values")
            value.setflags(write=False)
            arrays[label] = value
        if arrays["positions"] is None:
            raise TrajectoryError("points[*].positions: expected positions for every point")
        if arrays["accelerations"] is not None and arrays["velocities"] is None:
            raise TrajectoryError("points[*].velocities: accelerations given without velocities")
        times.setflags(write=False)
        setattr_ = object.__setattr__
        setattr_(self, "joint_names", names)
        setattr_(self, "times", times)
        for label, value in arrays.items():
            setattr_(self, label, value)
        coefficients = _segment_coefficients(times, arrays["positions"], arrays["velocities"],
                                             arrays["accelerations"])
        setattr_(self, "_coefficients", coefficients)
        setattr_(self, "_stacked", _stack_derivatives(coefficients))

    @property
    def duration(self) -> float:
        """Time of the last point, s."""
        return float(self.times[-1])

    @property
    def segment_table(self) -> np.ndarray:
        """(m-1, 6, 3n): per segment, row j multiplies s^j = (t - t_k)^j to give
        [q_d | qd_d | qdd_d] (what ``sample`` evaluates; for compiled samplers)."""
        return self._stacked

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired (q_d rad, qd_d rad/s, qdd_d rad/s^2), each (n,), at ``t`` s from start."""
        times = self.times
        if t < times[0] or len(times) == 1:
            return self._hold(0)
        if t >= times[-1]:
            # from the last knot on, the hold: a sampled controller applies what it samples at
            # t over [t, t + T), so at the knot itself the right-hand limit (at rest) is meant
            return self._hold(-1)
        k = min(int(np.searchsorted(times, t, side="right")) - 1, len(times) - 2)
        s = t - times[k]
        # one product of the powers of s with the segment's [q | qd | qdd] coefficients
        # (see _stack_derivatives): ~2 us, against ~20 us for three Horner schemes on arrays
        s2 = s * s
        values = np.array((1.0, s, s2, s2 * s, s2 * s2, s2 * s2 * s)) @ self._stacked[k]
        n = len(self.joint_names)
        return values[:n], values[n:2 * n], values[2 * n:]

    def _hold(self, index: int):
        n = len(self.joint_names)
        return self.positions[index].copy(), np.zeros(n), np.zeros(n)


def _stack_derivatives(coefficients: np.ndarray) -> np.ndarray:
    """(m-1, 6, 3n): per segment, the coefficients of q, qd and qdd side by side, row j
    multiplying s^j: q = sum c_j s^j, qd = sum (j+1) c_(j+1) s^j,
    qdd = sum (j+1)(j+2) c_(j+2) s^j."""
    segments, order, n = coefficients.shape
    out = np.zeros((segments, order, 3 * n))
    j = np.arange(order, dtype=float)[:, None]
    out[:, :, :n] = coefficients
    out[:, :-1, n:2 * n] = (j[:-1] + 1) * coefficients[:, 1:]
    out[:, :-2, 2 * n:] = (j[:-2] + 1) * (j[:-2] + 2) * coefficients[:, 2:]
    return out


def _segment_coefficients(times, positions, velocities, accelerations) -> np.ndarray:
    """Polynomial coefficients (m-1, 6, n) of each segment in s = t - t_k, lowest order first."""
    m, n = positions.shape
    out = np.zeros((max(m - 1, 0), 6, n))
    for k in range(m - 1):
        h = times[k + 1] - times[k]
        p0, p1 = positions[k], positions[k + 1]
        c = out[k]
        c[0] = p0
        if velocities is None:  # linear
            c[1] = (p1 - p0) / h
            continue
        v0, v1 = velocities[k], velocities[k + 1]
        c[1] = v0
        if accelerations is None:  # cubic Hermite
            c[2] = (3 * (p1 - p0) - (2 * v0 + v1) * h) / h ** 2
            c[3] = (2 * (p0 - p1) + (v0 + v1) * h) / h ** 3
            continue
        a0, a1 = accelerations[k], accelerations[k + 1]  # quintic Hermite
        c[2] = 0.5 * a0
        c[3] = (20 * (p1 - p0) - (8 * v1 + 12 * v0) * h - (3 * a0 - a1) * h ** 2) / (2 * h ** 3)
        c[4] = (30 * (p0 - p1) + (14 * v1 + 16 * v0) * h + (3 * a0 - 2 * a1) * h ** 2) / (2 * h ** 4)
        c[5] = (12 * (p1 - p0) - 6 * (v1 + v0) * h - (a0 - a1) * h ** 2) / (2 * h ** 5)
    return out
