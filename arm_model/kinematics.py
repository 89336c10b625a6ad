"""Inverse kinematics, paper section 2: the wrist centre by Newton-Raphson, the wrist as ZYZ
Euler angles.

The one public way to every model operation is ``arm_model.Robot`` (``robot.ikine``, which
gives this algorithm the compiled wrist solver and frames of ``arm_model.fast``). Functions
take the DH table as an (n, 4) array of rows (a m, alpha rad, d m, offset rad). The readable
numpy twins of the compiled kinematics are the tests' oracle, in ``arm_model.oracle``.
"""
from __future__ import annotations

import math

import numpy as np

from arm_model.errors import IKError

# Below this |sin q5| the wrist is singular: q4 and q6 act about the same axis.
WRIST_SINGULAR_SIN = 1e-9
POSITION_TOLERANCE_M = 1e-13
MAX_NEWTON_STEP_RAD = 0.5
MAX_NEWTON_ITERATIONS = 200


# ----------------------------------------------------------------------------
# Inverse kinematics: position of the wrist centre by Newton-Raphson (paper eq.
# 3-5), then the wrist orientation as ZYZ Euler angles (paper eq. 6-8).


def check_spherical_wrist(dh: np.ndarray) -> int:
    """Return the sign s of the wrist (R_wrist = Rz(q4) Ry(s q5) Rz(q6)); raise if not spherical."""
    if dh.shape[0] != 6:
        raise IKError(f"inverse kinematics needs 6 joints with a spherical wrist, got {dh.shape[0]}")
    a4, a5, a6 = dh[3, 0], dh[4, 0], dh[5, 0]
    alpha4, alpha5, d5 = dh[3, 1], dh[4, 1], dh[4, 2]
    if max(abs(a4), abs(a5), abs(a6), abs(d5)) > 1e-12 or \
            abs(abs(math.sin(alpha4)) - 1.0) > 1e-12 or abs(alpha4 + alpha5) > 1e-12:
        raise IKError("inverse kinematics needs a spherical wrist: a4 = a5 = a6 = 0, d5 = 0, "
                      "alpha4 = -alpha5 = +-pi/2")
    return -int(round(math.sin(alpha4)))


def wrist_centre(dh: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Paper eq. (3): p_w = p_e - d6 z5, (3,) m, base frame (z5 = R[:, 2] when alpha6 = 0)."""
    alpha6, d6 = dh[5, 1], dh[5, 2]
    z5 = pose[:3, :3] @ np.array([0.0, math.sin(alpha6), math.cos(alpha6)])
    return pose[:3, 3] - d6 * z5


def _reach(solver, dh, target, seed) -> np.ndarray:
    q, distance = solver(dh, target, seed)
    if distance < 1e-9:
        return q
    raise IKError(f"wrist centre {np.round(target, 6).tolist()} m is unreachable: "
                  f"the nearest reachable wrist centre is {distance:.6g} m away")


def wrist_euler_zyz(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """ZYZ Euler angles of a 3x3 rotation with the middle angle in [0, pi], paper eq. (6)-(8).

    Returns (phi, theta, psi, sin_theta); phi and psi are meaningless alone when
    sin_theta is ~0 (only their sum or difference is defined).
    """
    r13, r23, r33 = rotation[0, 2], rotation[1, 2], rotation[2, 2]
    sin_theta = math.hypot(r13, r23)
    phi = math.atan2(r23, r13)
    theta = math.atan2(sin_theta, r33)
    psi = math.atan2(rotation[2, 1], -rotation[2, 0])
    return phi, theta, psi, sin_theta


def _nearest_turn(angle: float, seed: float, limits: tuple[float, float] | None) -> float | None:
    """angle + 2 pi k nearest ``seed`` within ``limits``; None if no turn fits."""
    turn = 2.0 * math.pi
    base = float(angle) + turn * round((float(seed) - float(angle)) / turn)
    if limits is None or limits[0] <= base <= limits[1]:
        return base
    candidates = [base + turn * k for k in (-1, 1, -2, 2) if limits[0] <= base + turn * k <= limits[1]]
    return min(candidates, key=lambda c: abs(c - seed), default=None)


def solve_wrist_orientation(dh: np.ndarray, sign: int, r36: np.ndarray, seed: np.ndarray,
                            limits: list) -> list[np.ndarray]:
    """Candidate (q4, q5, q6) for R36 = R03^T R06, nearest ``seed`` first.

    Both ZYZ branches (theta in [0, pi] and its flip); at the singularity
    q4 stays at its seed and q6 takes the whole rotation about the common axis.
    """
    alpha6 = dh[5, 1]
    rotation = r36 @ np.array([[1.0, 0.0, 0.0],
                               [0.0, math.cos(alpha6), math.sin(alpha6)],
                               [0.0, -math.sin(alpha6), math.cos(alpha6)]])  # R36 Rx(alpha6)^T
    offsets = dh[3:6, 3]
    phi, theta, psi, sin_theta = wrist_euler_zyz(rotation)
    seed_theta = seed + offsets
    if sin_theta < WRIST_SINGULAR_SIN:
        phi = seed_theta[0]
        if rotation[2, 2] > 0.0:  # theta = 0: R = Rz(phi + psi)
            psi = math.atan2(rotation[1, 0], rotation[0, 0]) - phi
            branches = [(phi, 0.0, psi)]
        else:  # theta = pi: R = Rz(phi - psi) Ry(pi)
            psi = phi - math.atan2(-rotation[1, 0], -rotation[0, 0])
            branches = [(phi, math.pi, psi), (phi, -math.pi, psi)]
    else:
        branches = [(phi, theta, psi), (phi + math.pi, -theta, psi + math.pi)]
    solutions = []
    for phi_b, theta_b, psi_b in branches:
        joint_angles = np.array([phi_b, sign * theta_b, psi_b]) - offsets
        wrapped = [_nearest_turn(x, s, lim) for x, s, lim in zip(joint_angles, seed, limits)]
        if all(w is not None for w in wrapped):
            solutions.append(np.array(wrapped))
    solutions.sort(key=lambda s: float(np.abs(s - seed).sum()))
    return solutions


# Restarts that lead Newton-Raphson from one arm branch to the others (shoulder
# and elbow flips), tried only when the branch nearest the seed breaks a limit.
_BRANCH_RESTARTS = np.array([[math.pi, 0.0, 0.0], [0.0, 0.0, math.pi], [math.pi, 0.0, math.pi],
                             [0.0, math.pi, 0.0], [math.pi, math.pi, 0.0]])


def _wrap_arm(q_arm, seed, limits):
    wrapped = [_nearest_turn(x, s, lim) for x, s, lim in zip(q_arm, seed, limits)]
    return None if any(w is None for w in wrapped) else np.array(wrapped)


def _arm_within_limits(solver, dh, target, seed, limits) -> np.ndarray:
    """q1..q3 reaching the wrist centre inside the limits, the branch nearest the seed."""
    first = _reach(solver, dh, target, seed)
    wrapped = _wrap_arm(first, seed, limits)
    if wrapped is not None:
        return wrapped
    candidates = []
    for restart in _BRANCH_RESTARTS:
        other = _wrap_arm(_reach(solver, dh, target, first + restart), seed, limits)
        if other is not None:
            candidates.append(other)
    if not candidates:
        bad = next(k for k in range(3) if _nearest_turn(first[k], seed[k], limits[k]) is None)
        raise IKError(f"joint {bad + 1} would need {first[bad]:.6g} rad, outside its limits "
                      f"{list(limits[bad])} rad, on every arm branch")
    return min(candidates, key=lambda c: float(np.abs(c - seed).sum()))


def ikine(dh: np.ndarray, pose: np.ndarray, seed: np.ndarray,
          limits: list[tuple[float, float] | None], solver, frames_of) -> np.ndarray:
    """Joint vector (6,) rad reaching the flange pose (4x4, base frame), the branch nearest ``seed``.

    ``solver(dh, target, seed) -> (q1..q3, distance)`` is the wrist-position
    Newton-Raphson (the compiled one of arm_model.fast, or the oracle's numpy twin);
    ``frames_of(dh, q)`` gives the frames 0..len(q) (likewise).
    Raises IKError when the pose is unreachable or no solution fits the joint limits.
    """
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise IKError("pose must be a finite 4x4 homogeneous transform")
    rotation = pose[:3, :3]
    if np.abs(rotation.T @ rotation - np.eye(3)).max() > 1e-6 or np.linalg.det(rotation) < 0:
        raise IKError("pose rotation is not orthonormal with determinant +1")
    sign = check_spherical_wrist(dh)
    seed = np.asarray(seed, dtype=float)
    q_arm = _arm_within_limits(solver, dh, wrist_centre(dh, pose), seed[:3], limits[:3])
    r03 = frames_of(dh, q_arm)[3, :3, :3]
    wrist = solve_wrist_orientation(dh, sign, r03.T @ rotation, seed[3:], limits[3:])
    if not wrist:
        raise IKError("no wrist solution (q4, q5, q6) fits the joint limits")
    return np.concatenate([q_arm, wrist[0]])
