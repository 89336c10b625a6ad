"""URDF of a Robot generated from its DH table and inertial data (ROS-free).

Standard DH (paper eq. 1): T(i-1, i) = Rz(q_i + offset_i) F_i with the fixed part
F_i = Tz(d_i) Tx(a_i) Rx(alpha_i). A URDF joint is T = origin * Rot(axis, q): the motion comes
after the fixed origin and turns about an axis through the child's origin. So the fixed part of
step i goes into the origin of the *next* joint:

  base_link (= DH frame 0) --joint1: origin Rz(offset_1), axis z--> link1
  link<i-1> --joint<i>: origin F_{i-1} Rz(offset_i), axis z--> link<i>
  link<n> --flange (fixed): origin F_n--> tool0 (= DH frame n)

The frame of ``link<i>`` is DH frame i-1 turned by q_i + offset_i about its z (the frame in which
DH step i starts), and DH frame i is F_i in it. Inertials and visuals are expressed in that
frame. ``tool0`` is DH frame n, so the URDF's forward kinematics equal ``Robot.fkine``. (A link
frame equal to DH frame i itself would need the joint axis z_{i-1} to pass through O_i, false
whenever a_i != 0.)

Inertials: link i plus the stator of motor i+1 (a point mass at the origin of DH frame i), as the
model lumps them (``arm_model.fast.lumped_links``). Rotor inertias spin at the gear ratio, which a
URDF cannot express; they are left out (they matter to the dynamics, not to visualisation).
"""
from __future__ import annotations

from typing import NamedTuple
from xml.sax.saxutils import quoteattr

import numpy as np

from arm_model.fast import lumped_links

# Visual sizes: a cylinder radius for every link, in m.
_LINK_RADIUS_M = 0.03
_JOINT_RADIUS_M = 0.045
_MIN_LENGTH_M = 1e-6


def _fmt(x: float) -> str:
    return repr(float(x))


def _rpy(r: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw (fixed X, then Y, then Z: R = Rz(y) Ry(p) Rx(r)) of a rotation."""
    pitch = np.arctan2(-r[2, 0], np.hypot(r[0, 0], r[1, 0]))
    if np.hypot(r[0, 0], r[1, 0]) < 1e-12:  # gimbal lock: put all of it in yaw
        return 0.0, float(pitch), float(np.arctan2(-r[0, 1], r[1, 1]))
    return (float(np.arctan2(r[2, 1], r[2, 2])), float(pitch),
            float(np.arctan2(r[1, 0], r[0, 0])))


def _origin(t: np.ndarray) -> str:
    roll, pitch, yaw = _rpy(t[:3, :3])
    xyz = " ".join(_fmt(v) for v in t[:3, 3])
    return f'<origin xyz="{xyz}" rpy="{_fmt(roll)} {_fmt(pitch)} {_fmt(yaw)}"/>'


def _rot_z(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    return t


def fixed_part(a: float, alpha: float, d: float) -> np.ndarray:
    """Tz(d) Tx(a) Rx(alpha), 4x4: the part of a DH step after the joint rotation."""
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0.0, 0.0, a], [0.0, ca, -sa, 0.0], [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])


def _cylinder(start: np.ndarray, end: np.ndarray, radius: float) -> str:
    """A cylinder from start to end (3,) m in the link frame, or '' when they coincide."""
    axis = end - start
    length = float(np.linalg.norm(axis))
    if length < _MIN_LENGTH_M:
        return ""
    z = axis / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    pose[:3, 3] = 0.5 * (start + end)
    return (f'    <visual>{_origin(pose)}<geometry><cylinder radius="{_fmt(radius)}" '
            f'length="{_fmt(length)}"/></geometry><material name="link"/></visual>\n')


def _inertial(mass: float, com: np.ndarray, tensor: np.ndarray, frame: np.ndarray) -> str:
    """Inertial block of a URDF link: mass kg, com (3,) m and tensor (3, 3) kg m^2 about the com,
    both in DH frame i; ``frame`` (4x4) is the pose of DH frame i in the URDF link's frame.
    """
    rot = frame[:3, :3]
    c = rot @ com + frame[:3, 3]
    i = rot @ tensor @ rot.T
    # URDF needs a positive mass; a massless link gets a negligible one so parsers accept it.
    m = mass if mass > 0.0 else 1e-9
    return (f'    <inertial><origin xyz="{" ".join(_fmt(v) for v in c)}" rpy="0 0 0"/>'
            f'<mass value="{_fmt(m)}"/><inertia ixx="{_fmt(i[0, 0])}" ixy="{_fmt(i[0, 1])}" '
            f'ixz="{_fmt(i[0, 2])}" iyy="{_fmt(i[1, 1])}" iyz="{_fmt(i[1, 2])}" '
            f'izz="{_fmt(i[2, 2])}"/></inertial>\n')


def link_names(n: int) -> list[str]:
    """base_link, link1 .. link<n>, tool0."""
    return ["base_link", *[f"link{i}" for i in range(1, n + 1)], "tool0"]


class JointTransform(NamedTuple):
    """One URDF joint's transform at a configuration: T(parent <- child), 4x4, m."""

    joint: str
    parent: str
    child: str
    transform: np.ndarray


def joint_origins(robot) -> list[np.ndarray]:
    """The fixed origins (4x4) of the URDF's joints: n revolute joints, then the flange.

    Joint i's origin is F_{i-1} Rz(offset_i) (F_0 = I), the flange's is F_n (module docstring).
    """
    dh = np.asarray(robot.dh)
    fixed = [fixed_part(a, alpha, d) for a, alpha, d, _ in dh]
    origins = [(fixed[i - 1] if i > 0 else np.eye(4)) @ _rot_z(dh[i, 3]) for i in range(robot.n)]
    return origins + [fixed[-1]]


def joint_transforms(robot, q) -> list[JointTransform]:
    """What robot_state_publisher publishes for ``robot_urdf(robot)`` at joint angles q (n,) rad:
    one transform per URDF joint (joint1 .. joint<n>, then the fixed ``flange``), each
    T(parent <- child) = origin Rz(q_i), parent and child named as in the URDF (base_link ..
    tool0). Their product from base_link to tool0 is ``robot.fkine(q)``.
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (robot.n,):
        raise ValueError(f"joint_transforms: expected {robot.n} joint angles, got shape {q.shape}")
    names = link_names(robot.n)
    origins = joint_origins(robot)
    out = [JointTransform(robot.joints[i].name, names[i], names[i + 1],
                          origins[i] @ _rot_z(q[i])) for i in range(robot.n)]
    out.append(JointTransform("flange", names[robot.n], names[robot.n + 1], origins[-1]))
    return out


def robot_urdf(robot) -> str:
    """URDF (string) of ``robot``: revolute joints named as the robot's, ``tool0`` = DH frame n.

    Joint i turns about z of DH frame i-1, limits from the description (position rad, velocity
    rad/s, effort N m). A joint without position limits is ``continuous``; an unlimited velocity
    or effort is written 0, as URDF has no "unlimited" (robot_state_publisher and RViz ignore
    both; a simulator reading the URDF would need real values).
    """
    dh = np.asarray(robot.dh)
    n = robot.n
    mass, com, tensor = lumped_links(robot.joints)
    names = link_names(n)
    # fixed[i] = the fixed part of DH step i+1, T(frame i+1 <- intermediate frame of link i+1).
    fixed = [fixed_part(a, alpha, d) for a, alpha, d, _ in dh]
    origins = joint_origins(robot)
    lines = [f'<?xml version="1.0"?>\n<robot name={quoteattr(robot.name)}>\n',
             '  <material name="link"><color rgba="0.9 0.5 0.1 1"/></material>\n',
             '  <material name="joint"><color rgba="0.2 0.2 0.2 1"/></material>\n',
             '  <link name="base_link"/>\n']
    for i in range(n):
        joint = robot.joints[i]
        parent = names[i]
        # Joint i+1 rotates about z of DH frame i = z of the parent's frame after the parent's
        # fixed part; joint 1's parent is base_link = DH frame 0 itself.
        origin = origins[i]
        limits = joint.limits
        kind = "revolute" if limits.position is not None else "continuous"
        lower, upper = limits.position if limits.position is not None else (0.0, 0.0)
        effort, velocity = _fmt(limits.effort or 0.0), _fmt(limits.velocity or 0.0)
        limit = (f'<limit lower="{_fmt(lower)}" upper="{_fmt(upper)}" effort="{effort}" '
                 f'velocity="{velocity}"/>'
                 if kind == "revolute" or limits.effort or limits.velocity else "")
        lines.append(f'  <joint name={quoteattr(joint.name)} type="{kind}">'
                     f'<parent link="{parent}"/><child link="{names[i + 1]}"/>{_origin(origin)}'
                     f'<axis xyz="0 0 1"/>{limit}</joint>\n')
        # Link i+1's frame: z along joint i+1's axis; DH frame i+1 is at fixed[i] in it.
        body = [f'  <link name="{names[i + 1]}">\n',
                _inertial(mass[i], com[i], tensor[i], fixed[i]),
                _cylinder(np.zeros(3), np.array([0.0, 0.0, dh[i, 2]]), _LINK_RADIUS_M),
                _cylinder(np.array([0.0, 0.0, dh[i, 2]]), fixed[i][:3, 3], _LINK_RADIUS_M),
                _joint_visual(), '  </link>\n']
        lines += body
    lines.append(f'  <joint name="flange" type="fixed"><parent link="{names[n]}"/>'
                 f'<child link="tool0"/>{_origin(origins[n])}</joint>\n')
    lines.append('  <link name="tool0"/>\n</robot>\n')
    return "".join(lines)


def _joint_visual() -> str:
    """A short dark cylinder along the joint axis (z of the link frame) at the link origin."""
    return (f'    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder '
            f'radius="{_fmt(_JOINT_RADIUS_M)}" length="{_fmt(2 * _JOINT_RADIUS_M)}"/></geometry>'
            f'<material name="joint"/></visual>\n')
