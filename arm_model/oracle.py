"""The readable numpy twins of ``arm_model.fast``'s kinematics (paper eq. 1-5): the tests'
oracle for the compiled code, and the frames of the Euler-Lagrange reference
(``arm_model.lagrange``). Not a second way for callers: use ``arm_model.Robot``.

Functions take the DH table as an (n, 4) array of rows (a m, alpha rad, d m, offset rad).
"""
from __future__ import annotations

import math

import numpy as np

from arm_model.kinematics import MAX_NEWTON_ITERATIONS, MAX_NEWTON_STEP_RAD, POSITION_TOLERANCE_M


def dh_transform(a: float, alpha: float, d: float, theta: float) -> np.ndarray:
    """Paper eq. (1): T(i-1, i) = Rz(theta) Tz(d) Tx(a) Rx(alpha), 4x4."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct],
                     [st, ct * ca, -ct * sa, a * st],
                     [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])


def frames(dh: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Poses of DH frames 0..k in the base frame, (k+1, 4, 4), for the first k = len(q) joints."""
    out = np.empty((len(q) + 1, 4, 4))
    out[0] = np.eye(4)
    for i, qi in enumerate(q):
        a, alpha, d, offset = dh[i]
        out[i + 1] = out[i] @ dh_transform(a, alpha, d, qi + offset)
    return out


def fkine(dh: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Pose of the flange (DH frame n) in the base frame, 4x4 (paper eq. 2)."""
    return frames(dh, q)[-1]


def jacobian(dh: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Geometric Jacobian at the flange origin, base frame, (6, n), linear rows first."""
    poses = frames(dh, q)
    tip = poses[-1, :3, 3]
    axes = poses[:-1, :3, 2]
    origins = poses[:-1, :3, 3]
    return np.vstack([np.cross(axes, tip - origins).T, axes.T])


def _wrist_position(dh: np.ndarray, q_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Wrist centre (3,) and its analytic Jacobian (3, 3) in q1..q3, base frame."""
    poses = frames(dh[:3], q_arm)
    centre = poses[3, :3, 3] + dh[3, 2] * poses[3, :3, 2]
    axes = poses[:3, :3, 2]
    jac = np.cross(axes, centre - poses[:3, :3, 3]).T
    return centre, jac


def solve_wrist_position(dh: np.ndarray, target: np.ndarray,
                         seed: np.ndarray) -> tuple[np.ndarray, float]:
    """Newton-Raphson for q1..q3 placing the wrist centre at ``target`` (3,) m.

    Paper eq. (4), q <- q - J^-1 f, made robust by Levenberg-Marquardt damping and
    a bounded step so it converges from far seeds and stops at the closest point
    when the target is outside the workspace. Returns (q1..q3 rad, distance m left).
    """
    q = np.array(seed, dtype=float)
    centre, jac = _wrist_position(dh, q)
    residual = centre - target
    error = float(residual @ residual)
    damping = 1e-9
    for _ in range(MAX_NEWTON_ITERATIONS):
        if error < POSITION_TOLERANCE_M ** 2:
            break
        jtj = jac.T @ jac
        step = -np.linalg.solve(jtj + damping * (np.trace(jtj) / 3.0 + 1e-12) * np.eye(3),
                                jac.T @ residual)
        norm = float(np.linalg.norm(step))
        if norm > MAX_NEWTON_STEP_RAD:
            step *= MAX_NEWTON_STEP_RAD / norm
        trial = q + step
        trial_centre, trial_jac = _wrist_position(dh, trial)
        trial_residual = trial_centre - target
        trial_error = float(trial_residual @ trial_residual)
        if trial_error < error:
            q, jac, residual, error = trial, trial_jac, trial_residual, trial_error
            damping = max(damping * 0.1, 1e-12)
        else:
            damping *= 10.0
            if damping > 1e6:
                break
    return q, math.sqrt(error)
