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
        setattr_(self, "_coefficients", _segment_coefficients(times, arrays["positions"],
                                                              arrays["velocities"],
                                                              arrays["accelerations"]))

    @property
    def duration(self) -> float:
        """Time of the last point, s."""
        return float(self.times[-1])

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
        c = self._coefficients[k]
        s = t - times[k]
        q = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))))
        qd = c[1] + s * (2 * c[2] + s * (3 * c[3] + s * (4 * c[4] + s * 5 * c[5])))
        qdd = 2 * c[2] + s * (6 * c[3] + s * (12 * c[4] + s * 20 * c[5]))
        return q, qd, qdd

    def _hold(self, index: int):
        n = len(self.joint_names)
        return self.positions[index].copy(), np.zeros(n), np.zeros(n)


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
