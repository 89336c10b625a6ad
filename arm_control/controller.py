"""The controller core (no ROS): its model, law, gains and current trajectory, one update per state.

``Controller.update(t, q, qd)`` returns the saturated torque and the reference and error it
came from. Before any trajectory it holds the first position it measured (at rest). A
trajectory is given with the absolute sim time of its time zero (``start``, s), with
joint_trajectory_controller's semantics: start 0 means "now" (the latest state's time, or
the next one's when none came yet); a trajectory whose end is already past is rejected, and so
is one that starts more than STAMP_HORIZON after now (a stamp of another clock); one
that started in the past is followed from its current sample, with a warning; when its first
point lies after its time zero, the measured state is put before it (JTC does the same), so
the arm moves there from where it is. It replaces the current one whole (no splicing as JTC
does), and is sampled at t - start.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from arm_control.laws import (KP_PAPER, KV_PAPER, LAWS, GainError, computed_torque,
                              pd_gravity, saturate, validate_gains)
from arm_control.reference import JointTrajectory, TrajectoryError

START_POLICIES = ("accept", "reject")
# s: the farthest after the current sim time a trajectory's stamp may lie. Farther, it cannot
# be meant for this clock: a wall-clock stamp (ros2 topic pub's "now", time.time()) is decades
# ahead of a simulation's time and would park the trajectory for as long.
STAMP_HORIZON = 3600.0


def stamp_seconds(sec: int, nanosec: int) -> float:
    """A ROS time (sec, nanosec) as float seconds; nanosec / 1e9 is correctly rounded."""
    return sec + nanosec / 1e9


@dataclass
class Output:
    """One update: tau (n,) N m after saturation, tau_raw before it, the reference
    (q_d rad, qd_d rad/s, qdd_d rad/s^2) and the error (e = q_d - q rad, de = qd_d - qd rad/s)."""

    tau: np.ndarray
    tau_raw: np.ndarray
    q_d: np.ndarray
    qd_d: np.ndarray
    qdd_d: np.ndarray
    e: np.ndarray
    de: np.ndarray


def _from_state(trajectory: JointTrajectory, q, qd=None) -> JointTrajectory:
    """The trajectory with the measured state (q rad, qd rad/s, at rest in acceleration) put
    before its first point, at its time zero, as JTC does when the first point is later."""
    n = len(trajectory.joint_names)

    def first(values, extra):
        return None if values is None else np.vstack([extra, values])

    velocity = np.zeros(n) if qd is None else np.asarray(qd, dtype=float)
    return JointTrajectory(trajectory.joint_names, np.concatenate([[0.0], trajectory.times]),
                           first(trajectory.positions, np.asarray(q, dtype=float)),
                           first(trajectory.velocities, velocity),
                           first(trajectory.accelerations, np.zeros(n)))


def reorder(trajectory: JointTrajectory, joint_names) -> JointTrajectory:
    """The trajectory with its columns in ``joint_names`` order; TrajectoryError naming an
    unknown or missing joint (duplicates are rejected by JointTrajectory itself)."""
    names = list(joint_names)
    given = list(trajectory.joint_names)
    unknown = [x for x in given if x not in names]
    if unknown:
        raise TrajectoryError(f"joint_names: unknown joint {unknown[0]!r}, expected the "
                              f"controller's joints {names}")
    missing = [x for x in names if x not in given]
    if missing:
        raise TrajectoryError(f"joint_names: missing joint {missing[0]!r}, expected all of {names}")
    if given == names:
        return trajectory
    order = [given.index(x) for x in names]
    pick = (lambda a: None if a is None else a[:, order])
    return JointTrajectory(names, trajectory.times, pick(trajectory.positions),
                           pick(trajectory.velocities), pick(trajectory.accelerations))


class Controller:
    """CTC or PD+G on the controller's own model ``robot`` (an ``arm_model.Robot``).

    law: ``ctc`` or ``pdg``; kp, kv (n,) gains (see ``laws``); gravity: PD+G's G term on/off;
    wrench: (6,) N, N m, base frame, flange on environment, that CTC's N includes
    (None = the controller is not told of any), given as a function of t or an array;
    start_tolerance (rad) and on_start_error (``accept`` with a warning, or ``reject``) for a
    trajectory whose first point is far from the measured position.
    """

    def __init__(self, robot, law: str = "ctc", kp=None, kv=None, *, gravity: bool = True,
                 wrench=None, start_tolerance: float = 0.1, on_start_error: str = "accept"):
        self.robot = robot
        self.n = robot.n
        self.joint_names = list(robot.joint_names)
        self.set_law(law)
        self.set_gains(np.full(self.n, KP_PAPER) if kp is None else kp,
                       np.full(self.n, KV_PAPER) if kv is None else kv)
        self.gravity = bool(gravity)
        self._wrench = wrench if wrench is None or callable(wrench) else (lambda t, w=np.asarray(
            wrench, dtype=float): w)
        if not start_tolerance >= 0.0:  # inf = no check
            raise ValueError(f"start_tolerance: expected an angle >= 0 rad (inf = no check), "
                             f"got {start_tolerance!r}")
        if on_start_error not in START_POLICIES:
            raise ValueError(f"on_start_error: expected one of {list(START_POLICIES)}, "
                             f"got {on_start_error!r}")
        self.start_tolerance = float(start_tolerance)
        self.on_start_error = on_start_error
        self.effort_limits = robot.effort_limits
        self._limited = bool(np.isfinite(self.effort_limits).any())  # skip clip() when unlimited
        self.trajectory: JointTrajectory | None = None
        self.start = 0.0
        self._start_now = False  # the trajectory's start is the next update's time
        self._hold: np.ndarray | None = None
        self._zero = np.zeros(self.n)

    # -- configuration --------------------------------------------------------
    def set_law(self, law: str) -> None:
        if law not in LAWS:
            raise GainError(f"control_law: expected one of {list(LAWS)}, got {law!r}")
        self.law = law

    def set_gains(self, kp, kv) -> None:
        """Validated (GainError naming kp or kv); the old gains stay on error."""
        self.kp, self.kv = validate_gains(kp, kv, self.n)

    def set_trajectory(self, trajectory: JointTrajectory, start: float,
                       q: np.ndarray | None = None, now: float | None = None,
                       qd: np.ndarray | None = None) -> str | None:
        """Follow ``trajectory`` from absolute sim time ``start`` s (0 = now).

        now: sim time s of the latest measured state (None: none yet, then "now" is the next
        update's time); q rad, qd rad/s (n,): that state. Raises TrajectoryError (the current
        trajectory stays) for unknown or missing joints, a trajectory that ends before ``now``,
        one that starts more than STAMP_HORIZON s after ``now``, or a first point farther than start_tolerance from the measured ``q`` when the policy
        is ``reject``; returns a warning text when it is far and accepted, or started in the
        past.
        """
        if not math.isfinite(start):
            raise TrajectoryError(f"header.stamp: expected a finite time, got {start!r}")
        trajectory = reorder(trajectory, self.joint_names)
        warnings = []
        if start == 0.0 and now is not None:
            start = now
        elif now is not None and start - now > STAMP_HORIZON:
            raise TrajectoryError(
                f"header.stamp: sim time {start:.6f} s is {start - now:.6g} s after the current "
                f"sim time {now:.6f} s, more than the {STAMP_HORIZON:g} s a stamp of this clock "
                f"may lie ahead: a wall-clock stamp? (stamps are sim time, as /clock and "
                f"/joint_states carry it; stamp 0 = start now)")
        elif now is not None and start < now:
            end = start + trajectory.duration
            if end < now:
                raise TrajectoryError(f"header.stamp: the trajectory ends at sim time {end:.6f} s, "
                                      f"before the current {now:.6f} s (stamp 0 = start now)")
            warnings.append(f"header.stamp: started {now - start:.6g} s before the current sim "
                            f"time {now:.6f} s; followed from its sample at {now - start:.6g} s")
        if q is None:
            q = self._hold
        if q is not None and trajectory.times[0] <= 0.0:  # a later first point is reached from q
            gap = np.abs(trajectory.positions[0] - q)
            i = int(np.argmax(gap))
            if gap[i] > self.start_tolerance:
                text = (f"points[0].positions: {self.joint_names[i]} is {gap[i]:.6g} rad from the "
                        f"measured position (start_tolerance {self.start_tolerance:g} rad)")
                if self.on_start_error == "reject":
                    raise TrajectoryError(text + "; rejected (on_start_error = reject)")
                warnings.append(text + "; accepted: expect a step in the torque")
        self.trajectory = trajectory
        self.start = float(start)
        self._start_now = start == 0.0 and now is None
        if trajectory.times[0] > 0.0 and not self._start_now and q is not None:
            self.trajectory = _from_state(trajectory, q, qd)
        return "; ".join(warnings) or None

    @property
    def starts_on_next_update(self) -> bool:
        """The trajectory was stamped 0 before any state: its time zero is the next update's."""
        return self._start_now

    def restart(self) -> None:
        """Forget the held position (the plant restarted): the next state sets it again."""
        self._hold = None

    # -- one cycle --------------------------------------------------------------
    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_d rad, qd_d rad/s, qdd_d rad/s^2) at sim time t s."""
        if self.trajectory is None:
            return self._hold, self._zero, self._zero
        return self.trajectory.sample(t - self.start)

    def update(self, t: float, q: np.ndarray, qd: np.ndarray) -> Output:
        """The command for the measured state (q rad, qd rad/s, each (n,)) at sim time t s."""
        if self._hold is None:
            self._hold = np.array(q, dtype=float)
        if self._start_now:  # a trajectory stamped 0 before any state: it starts now
            self._start_now = False
            self.start = t
            if self.trajectory.times[0] > 0.0:
                self.trajectory = _from_state(self.trajectory, q, qd)
        q_d, qd_d, qdd_d = self.reference(t)
        if self.law == "ctc":
            wrench = None if self._wrench is None else self._wrench(t)
            tau_raw = computed_torque(self.robot, q, qd, q_d, qd_d, qdd_d, self.kp, self.kv, wrench)
        else:
            tau_raw = pd_gravity(self.robot, q, qd, q_d, qd_d, self.kp, self.kv, self.gravity)
        tau = saturate(tau_raw, self.effort_limits) if self._limited else tau_raw
        return Output(tau, tau_raw, q_d, qd_d, qdd_d, q_d - q, qd_d - qd)
