"""Cartesian paths: flange poses with times, divided into via points, solved by IK (paper sec. 4).

Frames: every pose is the flange (DH frame n) in the robot's base frame; positions in m,
orientations as scipy ``Rotation`` (the paper writes them as ZYZ Euler angles).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from arm_model import IKError
from arm_planner.errors import PathError, PlanningError

# |sin q5| below sin(margin) is too close to the wrist singularity: there q4 and q6 turn about
# one axis and the joint rates needed for a small Cartesian step grow without bound.
WRIST_MARGIN_RAD = math.radians(5.0)
# Smallest singular value of the wrist-centre Jacobian (m/rad) below which the arm (shoulder
# or elbow) is called singular: a 1 mm wrist-centre step would need > 0.1 rad of joint motion.
ARM_MARGIN_M_PER_RAD = 0.01
# How the flange moves along each straight segment (see CartesianPath.via_points).
PROFILES = ("linear", "smooth")


@dataclass(frozen=True, eq=False)
class CartesianPath:
    """Flange poses at times from the path's start.

    times: (k,) s, strictly increasing, >= 0. positions: (k, 3) m, base frame.
    rotations: scipy Rotation holding k orientations (flange frame in the base frame).
    """

    times: np.ndarray
    positions: np.ndarray
    rotations: Rotation

    def __post_init__(self):
        times = np.asarray(self.times, dtype=float).reshape(-1)
        positions = np.asarray(self.positions, dtype=float)
        k = len(times)
        if k == 0:
            raise PathError("poses: expected at least one pose, got none")
        if positions.shape != (k, 3):
            raise PathError(f"positions: expected {k} poses x 3 coordinates (m), "
                            f"got shape {positions.shape}")
        if not isinstance(self.rotations, Rotation) or self.rotations.single or \
                len(self.rotations) != k:
            raise PathError(f"rotations: expected a Rotation holding {k} orientations")
        for i in range(k):
            if not math.isfinite(times[i]):
                raise PathError(f"pose {i}: time: expected a finite number of s, got {times[i]}")
            if not np.all(np.isfinite(positions[i])):
                raise PathError(f"pose {i}: position: expected finite coordinates (m), "
                                f"got {positions[i].tolist()}")
        if times[0] < 0.0:
            raise PathError(f"pose 0: time: expected a time >= 0 s, got {times[0]:.9g}")
        for i in range(1, k):
            if not times[i] > times[i - 1]:
                raise PathError(f"pose {i}: time: expected a time greater than pose {i - 1}'s "
                                f"{times[i - 1]:.9g} s (strictly increasing), got {times[i]:.9g}")
        times.setflags(write=False)
        positions.setflags(write=False)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "positions", positions)

    @classmethod
    def from_matrices(cls, times, poses) -> "CartesianPath":
        """From (k,) s and (k, 4, 4) homogeneous flange poses in the base frame."""
        poses = np.asarray(poses, dtype=float)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4):
            raise PathError(f"poses: expected k x 4 x 4 transforms, got shape {poses.shape}")
        return cls(times, poses[:, :3, 3], Rotation.from_matrix(poses[:, :3, :3]))

    def __len__(self) -> int:
        return len(self.times)

    def pose(self, i: int) -> np.ndarray:
        """4x4 flange pose of waypoint i in the base frame."""
        return _matrix(self.positions[i], self.rotations[i].as_matrix())

    def describe(self, i: int) -> str:
        """Pose i for an error message: position in m, ZYZ Euler angles in deg."""
        return describe_pose(self.positions[i], self.rotations[i])

    def via_points(self, points_per_segment: int, profile: str = "linear") -> "ViaPoints":
        """Divide every segment into ``points_per_segment`` equal time steps (paper sec. 4).

        Position moves on the straight line, orientation by slerp, both by the same fraction
        s of the segment: ``linear`` s = tau (constant speed along each segment, the paper's
        division), ``smooth`` s = 3 tau^2 - 2 tau^3 (the flange slows to rest at every
        waypoint, so corners and holds need no large joint accelerations), where tau is the
        fraction of the segment's time. A path of k poses gives (k - 1) * points_per_segment
        + 1 via points; via point ``j * points_per_segment`` is waypoint j itself.
        """
        if profile not in PROFILES:
            raise PathError(f"profile: expected one of {list(PROFILES)}, got {profile!r}")
        if isinstance(points_per_segment, bool) or not isinstance(points_per_segment,
                                                                   (int, np.integer)) \
                or points_per_segment < 1:
            raise PathError(f"points_per_segment: expected an integer >= 1, "
                            f"got {points_per_segment!r}")
        times = self.times
        if len(times) == 1:
            return ViaPoints(times.copy(), self.positions.copy(), self.rotations,
                             np.zeros(1, dtype=int), 1)
        tau = np.arange(points_per_segment) / points_per_segment
        s = tau if profile == "linear" else tau * tau * (3.0 - 2.0 * tau)
        steps = np.diff(times)[:, None]
        via_times = np.append((times[:-1, None] + steps * tau).ravel(), times[-1])
        # Where along its segment each via point is, as the time of the straight-line motion.
        along = np.append((times[:-1, None] + steps * s).ravel(), times[-1])
        positions = np.column_stack([np.interp(along, times, self.positions[:, c])
                                     for c in range(3)])
        rotations = Slerp(times, self.rotations)(along)
        segment = np.minimum(np.arange(len(via_times)) // points_per_segment, len(times) - 1)
        return ViaPoints(via_times, positions, rotations, segment, points_per_segment)


@dataclass(frozen=True, eq=False)
class ViaPoints:
    """Via points of a Cartesian path: times (m,) s, positions (m, 3) m, rotations (m orientations).

    segment[v] is the waypoint the via point v starts from (its segment is segment[v] -> +1).
    """

    times: np.ndarray
    positions: np.ndarray
    rotations: Rotation
    segment: np.ndarray
    points_per_segment: int

    def __len__(self) -> int:
        return len(self.times)

    def poses(self) -> np.ndarray:
        """(m, 4, 4) flange poses in the base frame."""
        out = np.zeros((len(self.times), 4, 4))
        out[:, :3, :3] = self.rotations.as_matrix()
        out[:, :3, 3] = self.positions
        out[:, 3, 3] = 1.0
        return out

    def label(self, v: int) -> str:
        """Where via point v lies, for an error message."""
        first = int(self.segment[v])
        step = v - first * self.points_per_segment
        where = f"waypoint {first}" if step == 0 else \
            f"segment waypoint {first} -> {first + 1}, step {step}/{self.points_per_segment}"
        return (f"{where} (via point {v}, t = {self.times[v]:.6g} s, "
                f"{describe_pose(self.positions[v], self.rotations[v])})")


def describe_pose(position, rotation: Rotation) -> str:
    """A pose for a message: position (3,) m and orientation as the paper's ZYZ angles in deg."""
    zyz = np.degrees(_zyz(rotation.as_matrix()))
    return (f"position {np.round(position, 6).tolist()} m, "
            f"zyz {np.round(zyz, 4).tolist()} deg")


def _zyz(matrix: np.ndarray) -> np.ndarray:
    """ZYZ Euler angles (rad), the middle one in [0, pi] (paper eq. 6-8); at gimbal lock phi = 0."""
    r13, r23, r33 = matrix[0, 2], matrix[1, 2], matrix[2, 2]
    sin_theta = math.hypot(r13, r23)
    if sin_theta < 1e-12:  # gimbal lock: only phi +- psi is defined; report it all in psi
        theta = 0.0 if r33 > 0 else math.pi
        psi = math.atan2(matrix[1, 0], matrix[0, 0]) if r33 > 0 else \
            math.atan2(matrix[1, 0], -matrix[0, 0])
        return np.array([0.0, theta, psi])
    return np.array([math.atan2(r23, r13), math.atan2(sin_theta, r33),
                     math.atan2(matrix[2, 1], -matrix[2, 0])])


def _matrix(position, rotation_matrix) -> np.ndarray:
    """4x4 homogeneous transform of a (3,) m position and a 3x3 rotation."""
    pose = np.eye(4)
    pose[:3, :3] = rotation_matrix
    pose[:3, 3] = position
    return pose


def arm_jacobians(robot, q: np.ndarray) -> np.ndarray:
    """(m, 3, 3) m/rad Jacobians of the wrist centre (base frame) in q1..q3, for q (m, n) rad.

    The wrist centre is DH frame 4's origin (spherical wrist: a4 = a5 = 0, d5 = 0), so only
    joints 1-4 place it; all m configurations at once (paper eq. 1 for each joint).
    """
    q = np.atleast_2d(q)
    m = len(q)
    pose = np.broadcast_to(np.eye(4), (m, 4, 4))
    axes, origins = [], []
    for i in range(4):
        a, alpha, d, offset = robot.dh[i]
        theta = q[:, i] + offset
        ct, st = np.cos(theta), np.sin(theta)
        ca, sa = math.cos(alpha), math.sin(alpha)
        link = np.zeros((m, 4, 4))
        link[:, 0, 0], link[:, 0, 1], link[:, 0, 2], link[:, 0, 3] = ct, -st * ca, st * sa, a * ct
        link[:, 1, 0], link[:, 1, 1], link[:, 1, 2], link[:, 1, 3] = st, ct * ca, -ct * sa, a * st
        link[:, 2, 1], link[:, 2, 2], link[:, 2, 3] = sa, ca, d
        link[:, 3, 3] = 1.0
        if i < 3:
            axes.append(pose[:, :3, 2])
            origins.append(pose[:, :3, 3])
        pose = pose @ link
    centre = pose[:, :3, 3]
    # columns z_i x (p - o_i), i = 0..2
    return np.stack([np.cross(z, centre - o) for z, o in zip(axes, origins)], axis=2)


def solve_via_points(robot, via: ViaPoints, seed: np.ndarray, *,
                     wrist_margin: float = WRIST_MARGIN_RAD,
                     arm_margin: float = ARM_MARGIN_M_PER_RAD,
                     source: str = "") -> np.ndarray:
    """Joint angles (m, n) rad of every via point by ``robot.ikine``, each seeded with the last.

    seed: (n,) rad, the configuration the path starts from (it picks the IK branch).
    Raises PlanningError naming the first bad via point, its pose and the reason: the pose
    is unreachable, within ``wrist_margin`` (rad) of the wrist singularity or ``arm_margin``
    (m/rad) of an arm singularity, or the branch (sign of sin q5, of the arm Jacobian's
    determinant) changes from the previous via point. The result is unwrapped along the path
    so no joint takes a 2 pi detour.
    """
    prefix = f"{source}: " if source else ""
    poses = via.poses()
    out = np.empty((len(via), robot.n))
    previous = np.asarray(seed, dtype=float)
    before = previous
    for v in range(len(via)):
        if v > 0 and np.array_equal(poses[v], poses[v - 1]):
            out[v] = previous  # a hold: the same pose from the same seed has the same solution
            before = previous
            continue
        # Seeded with the previous solution, extrapolated along the path: the branch nearest
        # it is the one the path is on, and Newton-Raphson starts closer to the answer.
        seed_v = previous if v < 2 else 2.0 * previous - before
        try:
            q = robot.ikine(poses[v], seed_v)
        except IKError as exc:
            # a singularity or branch jump before this via point is the better explanation
            _check_conditioning(robot, via, out[:v], wrist_margin, arm_margin, prefix)
            raise PlanningError(f"{prefix}{via.label(v)}: no IK solution: {exc}") from None
        if v > 0:  # no 2 pi detours: each joint stays within pi of its previous value
            q = previous + np.remainder(q - previous + math.pi, 2.0 * math.pi) - math.pi
        out[v] = q
        before, previous = previous, q
    _check_conditioning(robot, via, out, wrist_margin, arm_margin, prefix)
    return out


def _check_conditioning(robot, via: ViaPoints, joints: np.ndarray, wrist_margin: float,
                        arm_margin: float, prefix: str) -> None:
    """PlanningError at the first via point that is singular or on another branch."""
    if len(joints) == 0:
        return
    sin_q5 = np.sin(joints[:, 4] + robot.dh[4, 3])
    jac = arm_jacobians(robot, joints)
    sigma_min = np.linalg.svd(jac, compute_uv=False)[:, -1]
    signs = np.column_stack([np.sign(np.linalg.det(jac)), np.sign(sin_q5)])
    wrist_bad = np.abs(sin_q5) < math.sin(wrist_margin)
    arm_bad = sigma_min < arm_margin
    jump = np.zeros((len(joints), 2), dtype=bool)
    jump[1:] = signs[1:] != signs[:-1]
    bad = wrist_bad | arm_bad | jump.any(axis=1)
    if not bad.any():
        return
    v = int(np.argmax(bad))
    where = f"{prefix}{via.label(v)}"
    if wrist_bad[v]:
        raise PlanningError(
            f"{where}: singular: q5 = {math.degrees(joints[v, 4]):.4g} deg is within "
            f"{math.degrees(wrist_margin):.4g} deg of the wrist singularity "
            f"(sin q5 = 0, q4 and q6 align)")
    if arm_bad[v]:
        raise PlanningError(
            f"{where}: singular: the wrist-centre Jacobian's smallest singular value is "
            f"{sigma_min[v]:.4g} m/rad, below {arm_margin:.4g} m/rad (shoulder or elbow "
            f"singularity)")
    part = "arm (shoulder/elbow)" if jump[v, 0] else "wrist (sign of q5)"
    raise PlanningError(
        f"{where}: branch jump: the {part} solution changed from the previous via point "
        f"(q {np.round(np.degrees(joints[v - 1]), 3).tolist()} deg -> "
        f"{np.round(np.degrees(joints[v]), 3).tolist()} deg)")
