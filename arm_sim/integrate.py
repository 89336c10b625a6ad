"""Fixed-step integration of the arm's equation of motion with the torque held over the step.

State x = (q, qd): q (n,) rad, qd (n,) rad/s; xdot = (qd, B^-1 (tau - N)) (paper eq. 32-33).
The torque tau (n,) N m and the flange wrench (6,) N, N m (base frame, exerted by the
flange on the environment) are constant over the step: a zero-order hold, as a digital
controller applies them. ``rk4_step`` is the fast path; ``dop853_step`` (scipy's adaptive
DOP853 at tight tolerances) is the accuracy reference the tests hold it against.
"""
from __future__ import annotations

import numpy as np
from numba import njit
from scipy.integrate import solve_ivp

from arm_model import fast, jitcache

INTEGRATORS = ("rk4", "dop853")
_NO_WRENCH = np.zeros(6)


def rk4_step(robot, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, wrench: np.ndarray | None,
             dt: float, substeps: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Advance (q, qd) by dt s with classical Runge-Kutta 4 in ``substeps`` equal sub-steps.

    Global error O(h^4) with h = dt / substeps; the arm is not stiff at control rates
    (its fastest closed-loop pole is ~Kv/2 = 30 rad/s), so an explicit fourth-order
    method is accurate to ~1e-13 rad per millisecond step. Compiled around arm_model's
    fast forward dynamics (``robot.packed_model``): the same arithmetic as
    ``rk4_step_reference``, ~1.6x faster.
    """
    return _rk4(robot.packed_model, np.ascontiguousarray(q, dtype=float),
                np.ascontiguousarray(qd, dtype=float), np.ascontiguousarray(tau, dtype=float),
                _NO_WRENCH if wrench is None else np.ascontiguousarray(wrench, dtype=float),
                float(dt), int(substeps))


@njit(cache=True)
def _rk4(params, q, qd, tau, wrench, dt, substeps):
    h = dt / substeps
    half = 0.5 * h
    for _ in range(substeps):
        a1 = fast.forward_dynamics(params, q, qd, tau, wrench)
        v2 = qd + half * a1
        a2 = fast.forward_dynamics(params, q + half * qd, v2, tau, wrench)
        v3 = qd + half * a2
        a3 = fast.forward_dynamics(params, q + half * v2, v3, tau, wrench)
        v4 = qd + h * a3
        a4 = fast.forward_dynamics(params, q + h * v3, v4, tau, wrench)
        q = q + (h / 6.0) * (qd + 2.0 * (v2 + v3) + v4)
        qd = qd + (h / 6.0) * (a1 + 2.0 * (a2 + a3) + a4)
    return q, qd


def rk4_step_reference(robot, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                       wrench: np.ndarray | None,
             dt: float, substeps: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """``rk4_step`` in plain numpy through ``robot.forward_dynamics`` (readable reference)."""
    fd = robot.forward_dynamics
    h = dt / substeps
    half = 0.5 * h
    for _ in range(substeps):
        a1 = fd(q, qd, tau, wrench)
        v2 = qd + half * a1
        a2 = fd(q + half * qd, v2, tau, wrench)
        v3 = qd + half * a2
        a3 = fd(q + half * v2, v3, tau, wrench)
        v4 = qd + h * a3
        a4 = fd(q + h * v3, v4, tau, wrench)
        q = q + (h / 6.0) * (qd + 2.0 * (v2 + v3) + v4)
        qd = qd + (h / 6.0) * (a1 + 2.0 * (a2 + a3) + a4)
    return q, qd


def rk4_step_feedback(robot, q: np.ndarray, qd: np.ndarray, torque, wrench: np.ndarray | None,
                      t: float, dt: float, substeps: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """RK4 with the torque re-evaluated at every stage: ``torque(t, q, qd)`` -> (n,) N m.

    This is continuous-time control, as the paper's Simulink model has it (no zero-order
    hold): the loop's only error is the integrator's. For studies, not for the nodes.
    """
    fd = robot.forward_dynamics
    h = dt / substeps
    half = 0.5 * h
    for i in range(substeps):
        s = t + i * h
        a1 = fd(q, qd, torque(s, q, qd), wrench)
        q2, v2 = q + half * qd, qd + half * a1
        a2 = fd(q2, v2, torque(s + half, q2, v2), wrench)
        q3, v3 = q + half * v2, qd + half * a2
        a3 = fd(q3, v3, torque(s + half, q3, v3), wrench)
        q4, v4 = q + h * v3, qd + h * a3
        # The last stage belongs to [s, s + h]: a reference that is only piecewise smooth in
        # time (a spline's end, where the hold begins) must be read from the left there, as
        # the first stage reads it from the right.
        a4 = fd(q4, v4, torque(np.nextafter(s + h, s), q4, v4), wrench)
        q = q + (h / 6.0) * (qd + 2.0 * (v2 + v3) + v4)
        qd = qd + (h / 6.0) * (a1 + 2.0 * (a2 + a3) + a4)
    return q, qd


def dop853_step(robot, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, wrench: np.ndarray | None,
                dt: float, rtol: float = 1e-12,
                atol: float = 1e-13) -> tuple[np.ndarray, np.ndarray]:
    """Advance (q, qd) by dt s with scipy's DOP853 (adaptive, 8th order) at tight tolerances."""
    n = len(q)

    def rhs(_t, x):
        return np.concatenate((x[n:], robot.forward_dynamics(x[:n], x[n:], tau, wrench)))

    solution = solve_ivp(rhs, (0.0, dt), np.concatenate((q, qd)), method="DOP853",
                         rtol=rtol, atol=atol)
    if not solution.success:
        raise RuntimeError(f"DOP853 failed: {solution.message}")
    x = solution.y[:, -1]
    return x[:n].copy(), x[n:].copy()


jitcache.track(globals(), fast)
