"""The paper's control laws (sec. 5, eq. 37-44) and the checks around them.

e = q_d - q (n,) rad, de = qd_d - qd (n,) rad/s; Kp (n,) 1/s^2 and Kv (n,) 1/s for CTC
(they shape the error dynamics e'' + Kv e' + Kp e = 0, eq. 40), N m/rad and N m s/rad for
PD+G (they act on the torque directly). All torques (n,) N m.
"""
from __future__ import annotations

import numpy as np

LAWS = ("ctc", "pdg")
# how a sampled loop applies the command that answers state k: over period k (lockstep) or
# one period late (realtime); the simulator's modes, and what the stability checks assume
MODES = ("lockstep", "realtime")
# The paper's gains (sec. 5): Kp = w^2, Kv = 2 w with w = 30 rad/s, critically damped
KP_PAPER = 900.0
KV_PAPER = 60.0
# Documented upper ranges of the gains (the parameter schema's): far above any useful value
# at the rates the suite runs; within them, the sampled-stability check decides.
KP_MAX = 1e6
KV_MAX = 1e4
# a spectral radius of exactly 1 (Kp = 0: the position drifts) computes to 1 +- 1e-16
MARGINAL = 1e-9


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


def sampled_spectral_radius(kp, kv, inertia, rate_hz: float, mode: str) -> np.ndarray:
    """Per joint, the spectral radius of the sampled closed loop; > 1 means it diverges (= 1:
    marginal, as with Kp = 0, where the position is left to drift).

    Each joint is the double integrator m x'' = u under u = -(Kp x + Kv x') held over each
    period T = 1 / rate_hz (x = -e). m = B_ii for PD+G (its gains act on the torque); m = 1
    for CTC, whose B(q) multiplies the gains away when the model is exact. Lockstep: the
    command from state k acts over period k; realtime: over period k + 1 (one period of
    delay, the previous command kept as a third state). For Kp = 0 this reduces to the
    bounds of ``sampled_pd_bounds`` (Kv T / m < 2, < 1).
    """
    period = 1.0 / rate_hz
    a = np.array([[1.0, period], [0.0, 1.0]])
    b = np.array([period * period / 2.0, period])
    radii = []
    for p, d, m in zip(np.asarray(kp, float), np.asarray(kv, float), np.asarray(inertia, float)):
        gain = np.array([p, d]) / m
        if mode == "lockstep":
            closed = a - np.outer(b, gain)
        else:  # z = [x, x', u_{k-1}]: x_{k+1} = A x_k + b u_{k-1}, u_k = -K x_k
            closed = np.zeros((3, 3))
            closed[:2, :2] = a
            closed[:2, 2] = b
            closed[2, :2] = -gain
        radii.append(float(np.max(np.abs(np.linalg.eigvals(closed)))))
    return np.array(radii)


def unstable_joints(robot, law: str, kp, kv, rate_hz: float, mode: str, q=None) -> list[tuple[int, float]]:
    """[(joint index, spectral radius)] of every joint whose sampled loop diverges under these
    gains (see ``sampled_spectral_radius``; PD+G with B_ii of the controller's model at q,
    default zeros)."""
    if law == "ctc":
        inertia = np.ones(robot.n)
    else:
        inertia = np.diag(robot.inertia(np.zeros(robot.n) if q is None else q))
    radii = sampled_spectral_radius(kp, kv, inertia, rate_hz, mode)
    return [(i, float(r)) for i, r in enumerate(radii) if r > 1.0 + MARGINAL]


def sampling_problems(robot, law: str, kp, kv, rate_hz: float, mode: str) -> list[str]:
    """Why these gains make the sampled loop diverge at ``rate_hz`` in ``mode`` (lockstep |
    realtime), one text per joint ([] = they do not): PD+G's Kv T / B_ii bound
    (``sampled_pd_bounds``), then the exact spectral radius (``unstable_joints``), B_ii of
    the controller's ``robot`` at zero. What the controller checks at start and on every
    set, and what the in-process runner checks before it runs."""
    names = robot.joint_names
    pd_bounds = sampled_pd_bounds(robot, np.zeros(robot.n), kv, rate_hz, mode) \
        if law == "pdg" else []
    texts = [f"kv[{i}]: {names[i]} has Kv T / B_ii = {ratio:.3g} >= {bound:g} at {rate_hz:g} Hz "
             f"{mode}: sampled PD+G will diverge on this joint (lower kv, raise the rate, or "
             f"use ctc)" for i, ratio, bound in pd_bounds]
    flagged = {i for i, _, _ in pd_bounds}
    texts += [f"kp, kv[{i}]: {names[i]}'s sampled {law} loop has spectral radius {radius:.4g} "
              f"> 1 at {rate_hz:g} Hz {mode} (kp {kp[i]:g}, kv {kv[i]:g}): it would diverge"
              for i, radius in unstable_joints(robot, law, kp, kv, rate_hz, mode)
              if i not in flagged]
    return texts
