"""The simulated arm (the plant): its state, one control period of motion, and divergence checks.

Pinocchio-style split: the ``Robot`` (the plant's own description) is immutable; the
``Plant`` holds the mutable state (step index k, time t, q, qd) and the plant's inputs.

One step k -> k+1 holds over the period T = 1 / rate_hz the applied torque

    tau_k = sat(command_k) + d(t_k)          (n,) N m, the tau of paper eq. (30)

and the flange wrench F_e(t_k); friction Fv qd + Fs sgn(qd) and J^T F_e act inside the
equation of motion B qdd + N = tau (N of eq. 31), so they are integrated continuously,
not held. sat() clips each joint at its effort limit where the description sets one. A
joint that ends a step beyond a position limit of its description is stopped there by a
perfectly inelastic end stop (``arm_sim.stops``). A step whose end state is not finite or
moves a joint faster than its divergence bound is not taken: it raises PlantDivergence and
leaves the state as it was (what then happens is the stepping policy's, ``arm_sim.loop``).
"""
from __future__ import annotations

import math

import numpy as np

from arm_sim.disturbance import Disturbance, FlangeWrench
from arm_sim.integrate import INTEGRATORS, dop853_step, rk4_step, rk4_step_feedback
from arm_sim.stops import end_stops

NANOSECONDS = 1_000_000_000


class PlantDivergence(RuntimeError):
    """A step would have made the plant's state non-finite or a joint far exceed its velocity
    limit: it was not taken.

    Attributes: t (s) at the end of the refused step, joint (name), reason (text).
    """

    def __init__(self, t: float, joint: str, reason: str):
        super().__init__(f"plant diverged at t = {t:.6f} s: {joint} {reason}")
        self.t = t
        self.joint = joint
        self.reason = reason


def step_time_ns(k: int, rate_hz: float) -> int:
    """Sim time of step k in integer nanoseconds (round(k / rate_hz * 1e9)).

    Every part of the loop (stamps, the controller's trajectory clock, the in-process
    runner) derives time from this one integer so DDS and in-process runs see the
    same float times to the last bit.
    """
    return int(round(k * NANOSECONDS / rate_hz))


def seconds(time_ns: int) -> float:
    """Float seconds of an integer nanosecond time, read as every node reads a ROS stamp.

    sec + nanosec / 1e9: the division is correctly rounded, so 0.5 s stays exactly 0.5.
    """
    sec, nanosec = divmod(int(time_ns), NANOSECONDS)
    return sec + nanosec / 1e9


class Plant:
    """The arm integrated at a fixed control rate with the torque held over each period.

    robot: the plant's ``arm_model.Robot``; q0 (n,) rad, qd0 (n,) rad/s initial state;
    rate_hz: control rate (one ``step`` = 1 / rate_hz s); integrator ``rk4`` (with
    ``substeps`` sub-steps per period) or ``dop853`` (reference, slow);
    velocity_factor: divergence is declared when |qd_i| > velocity_factor x the joint's
    velocity limit (or > ``velocity_cap`` rad/s for a joint without a limit). The position
    limits are end stops; ``stops`` (n,) says which joints ended the last step at one (+1
    upper, -1 lower, 0 free).
    """

    def __init__(self, robot, q0, qd0=None, *, rate_hz: float = 1000.0, integrator: str = "rk4",
                 substeps: int = 1, disturbance: Disturbance | None = None,
                 wrench: FlangeWrench | None = None, velocity_factor: float = 10.0,
                 velocity_cap: float = 1000.0):
        n = robot.n
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"rate_hz: expected a finite rate > 0 Hz, got {rate_hz!r}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator: expected one of {list(INTEGRATORS)}, got {integrator!r}")
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f"substeps: expected an integer >= 1, got {substeps!r}")
        if not (math.isfinite(velocity_factor) and velocity_factor > 1.0):
            raise ValueError(f"velocity_factor: expected a finite factor > 1, "
                             f"got {velocity_factor!r}")
        self.robot = robot
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.integrator = integrator
        self.substeps = int(substeps)
        self.disturbance = disturbance if disturbance is not None else Disturbance(n=n)
        self.wrench = wrench if wrench is not None else FlangeWrench()
        if self.disturbance.n != n:
            raise ValueError(f"disturbance: expected {n} joints, got {self.disturbance.n}")
        self.effort_limits = robot.effort_limits
        self._limited = bool(np.isfinite(self.effort_limits).any())  # skip clip() when unlimited
        limits = robot.velocity_limits
        self.velocity_bound = np.where(np.isfinite(limits), velocity_factor * limits, velocity_cap)
        positions = robot.position_limits
        self.position_lower = np.array([-np.inf if p is None else p[0] for p in positions])
        self.position_upper = np.array([np.inf if p is None else p[1] for p in positions])
        self._stopped = any(p is not None for p in positions)  # skip the stops when none
        self.k = 0
        self.last_tau = np.zeros(n)
        self.stops = np.zeros(n, dtype=np.int8)
        self.q = self._initial(q0, "initial_positions")
        outside = (self.q < self.position_lower) | (self.q > self.position_upper)
        if outside.any():
            i = int(np.argmax(outside))
            raise ValueError(f"initial_positions[{i}] ({robot.joint_names[i]}): expected a "
                             f"position within its limits [{self.position_lower[i]:g}, "
                             f"{self.position_upper[i]:g}] rad, got {self.q[i]!r}")
        self.qd = np.zeros(n) if qd0 is None else self._initial(qd0, "initial_velocities")

    def _initial(self, value, name: str) -> np.ndarray:
        array = np.array(value, dtype=float).reshape(-1)
        if array.shape != (self.robot.n,):
            raise ValueError(f"{name}: expected {self.robot.n} values (one per joint), "
                             f"got {array.size}")
        if not np.all(np.isfinite(array)):
            raise ValueError(f"{name}: expected finite values, got {array.tolist()}")
        return array

    # -- time ---------------------------------------------------------------
    @property
    def time_ns(self) -> int:
        """Sim time of the current state, integer ns."""
        return step_time_ns(self.k, self.rate_hz)

    @property
    def t(self) -> float:
        """Sim time of the current state, s."""
        return seconds(self.time_ns)

    # -- inputs -------------------------------------------------------------
    def saturates(self, command: np.ndarray) -> bool:
        """Whether ``command`` (n,) N m exceeds an effort limit (and so is clipped)."""
        return self._limited and bool((np.abs(command) > self.effort_limits).any())

    def applied_torque(self, command: np.ndarray) -> np.ndarray:
        """tau_k = sat(command) + d(t_k), (n,) N m. Advances a noise disturbance by one draw."""
        if self._limited:
            command = np.clip(command, -self.effort_limits, self.effort_limits)
        if self.disturbance.kind == "none":
            return np.array(command, dtype=float)
        return command + self.disturbance.torque(self.t)

    # -- motion -------------------------------------------------------------
    def step(self, command: np.ndarray) -> np.ndarray:
        """Apply ``command`` (n,) N m over one period from the current state; returns tau_k.

        Raises ValueError for a non-finite command (nothing happens), PlantDivergence
        (state and time left unchanged) when the new state is non-finite or a velocity far
        exceeds its limit once the end stops acted.
        """
        finite = np.isfinite(command)
        if not finite.all():
            i = int(np.argmin(finite))
            raise ValueError(f"command[{i}] ({self.robot.joint_names[i]}): expected a finite "
                             f"torque, got {float(command[i])!r}")
        tau = self.applied_torque(command)
        self.last_tau = tau  # kept for the caller's record even when the step diverges
        wrench = self.wrench.at(self.t)
        if self.integrator == "rk4":
            q, qd = rk4_step(self.robot, self.q, self.qd, tau, wrench, self.dt, self.substeps)
        else:
            q, qd = dop853_step(self.robot, self.q, self.qd, tau, wrench, self.dt)
        self._commit(q, qd)
        return tau

    def freeze(self) -> None:
        """A period in which the plant does not move: sim time advances by one period, the
        joints stay where they are and come to rest (qd = 0), and the torque applied over it
        is zero (a refused step: see ``arm_sim.loop.SteppingPolicy``)."""
        self.last_tau = np.zeros(self.robot.n)
        self.stops = np.zeros(self.robot.n, dtype=np.int8)
        self.qd = np.zeros(self.robot.n)
        self.k += 1

    def step_continuous(self, law) -> np.ndarray:
        """One period with the command re-evaluated at every RK4 stage (no hold), as a
        continuous-time controller would act: torque(s) = sat(law(s, q, qd)) + d(t_k).

        law(t s, q rad, qd rad/s) -> (n,) N m. The disturbance and wrench stay held over the
        period. Returns the applied torque at t_k. Raises PlantDivergence as ``step``.
        """
        d = self.disturbance.torque(self.t)
        limits = self.effort_limits

        def torque(s, q, qd):
            return np.clip(law(s, q, qd), -limits, limits) + d

        tau = torque(self.t, self.q, self.qd)
        self.last_tau = tau
        q, qd = rk4_step_feedback(self.robot, self.q, self.qd, torque, self.wrench.at(self.t),
                                  self.t, self.dt, self.substeps)
        self._commit(q, qd)
        return tau

    def _commit(self, q: np.ndarray, qd: np.ndarray) -> None:
        """The step's end state (q, qd fresh arrays): checked, stopped at the end stops,
        checked against the divergence bound, then made the plant's; PlantDivergence else."""
        t_end = seconds(step_time_ns(self.k + 1, self.rate_hz))
        names = self.robot.joint_names
        finite = np.isfinite(q) & np.isfinite(qd)
        if not finite.all():
            i = int(np.argmin(finite))
            raise PlantDivergence(t_end, names[i], f"state is not finite (q = {float(q[i])!r} "
                                                  f"rad, qd = {float(qd[i])!r} rad/s)")
        if self._stopped and ((q > self.position_upper).any()
                              or (q < self.position_lower).any()):
            stops = end_stops(self.robot, self.position_lower, self.position_upper, q, qd)
        else:
            stops = np.zeros(self.robot.n, dtype=np.int8)
        over = np.abs(qd) > self.velocity_bound
        if over.any():
            i = int(np.argmax(over))
            raise PlantDivergence(t_end, names[i], f"velocity {qd[i]:.6g} rad/s exceeds the "
                                                  f"divergence bound {self.velocity_bound[i]:.6g} "
                                                  f"rad/s")
        self.q, self.qd, self.stops = q, qd, stops
        self.k += 1
