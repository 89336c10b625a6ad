"""The paper's control laws (sec. 5, eq. 37-44) and the checks around them.

e = q_d - q (n,) rad, de = qd_d - qd (n,) rad/s; Kp (n,) 1/s^2 and Kv (n,) 1/s for CTC
(they shape the error dynamics e'' + Kv e' + Kp e = 0, eq. 40), N m/rad and N m s/rad for
PD+G (they act on the torque directly). All torques (n,) N m.
"""
from __future__ import annotations

import numpy as np

LAWS = ("ctc", "pdg")
MODES = ("lockstep", "realtime")


class GainError(ValueError):
    """Gains are invalid; the message names the parameter and the expected value."""


def validate_gains(kp, kv, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Kp, Kv as (n,) float arrays; raises GainError naming ``kp`` or ``kv``."""
    out = []
    for name, value in (("kp", kp), ("kv", kv)):
        array = np.asarray(value, dtype=float).reshape(-1)
        if array.shape != (n,):
            raise GainError(f"{name}: expected {n} gains (one per joint), got {array.size}")
        if not np.all(np.isfinite(array)):
            raise GainError(f"{name}: expected finite gains, got {array.tolist()}")
        if np.any(array < 0.0):
            i = int(np.argmax(array < 0.0))
            raise GainError(f"{name}[{i}]: expected a gain >= 0, got {float(array[i])!r}")
        out.append(array)
    return out[0], out[1]


def computed_torque(robot, q, qd, q_d, qd_d, qdd_d, kp, kv, wrench=None) -> np.ndarray:
    """CTC, eq. (42): tau = B(q) (qdd_d + Kv de + Kp e) + N(q, qd).

    N = C qd + Fv qd + Fs sgn(qd) + G (+ J^T F_e when ``wrench``, (6,) N, N m, base frame,
    exerted by the flange, is given) from the controller's own model. B v + N is exactly
    the inverse dynamics at qdd = v, so one recursive Newton-Euler pass evaluates it.
    """
    v = qdd_d + kv * (qd_d - qd) + kp * (q_d - q)
    return robot.inverse_dynamics(q, qd, v, wrench)


def pd_gravity(robot, q, qd, q_d, qd_d, kp, kv, gravity: bool = True) -> np.ndarray:
    """PD+G, eq. (44): tau = Kp e + Kv de + G(q); ``gravity=False`` drops G (plain PD)."""
    tau = kp * (q_d - q) + kv * (qd_d - qd)
    return tau + robot.gravity(q) if gravity else tau


def saturate(tau: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """Clip each joint's torque to +-limit (inf = unlimited)."""
    return np.clip(tau, -limits, limits)


def sampled_pd_bounds(robot, q, kv, rate_hz: float, mode: str) -> list[tuple[int, float, float]]:
    """Joints whose sampled PD damping is beyond the stability bound of a zero-order hold.

    A joint of inertia B_ii under D-action Kv sampled every T, with a = Kv T / B_ii:
    in lockstep the command computed from state k acts over period k, so
    v_{k+1} = (1 - a) v_k, stable only for a < 2; in realtime it acts one period late,
    v_{k+1} = v_k - a v_{k-1}, whose roots of z^2 - z + a stay inside the unit circle
    only for a < 1. Returns [(joint index, Kv T / B_ii, bound)] of every violation.
    CTC multiplies the gains by B and is immune, so this check is for PD+G only.
    """
    bound = 2.0 if mode == "lockstep" else 1.0
    b = np.diag(robot.inertia(q))
    ratio = np.asarray(kv, dtype=float) / (rate_hz * b)
    return [(i, float(ratio[i]), bound) for i in range(len(b)) if ratio[i] >= bound]
