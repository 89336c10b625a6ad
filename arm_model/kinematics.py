"""Forward and inverse kinematics, paper section 2.

Functions take the DH table as an (n, 4) array of rows (a m, alpha rad, d m,
offset rad), so they are pure and usable without a Robot object.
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
          limits: list[tuple[float, float] | None], solver=solve_wrist_position,
          frames_of=frames) -> np.ndarray:
    """Joint vector (6,) rad reaching the flange pose (4x4, base frame), the branch nearest ``seed``.

    ``solver(dh, target, seed) -> (q1..q3, distance)`` is the wrist-position
    Newton-Raphson (this module's, or the compiled twin in arm_model.fast);
    ``frames_of(dh, q)`` gives the frames 0..len(q) (``frames`` or its compiled twin).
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
