"""The paper's Euler-Lagrange model, section 3, written to read like its equations.

This is the readable reference. Every rigid body (link i, and motor i mounted on
link i-1 at the origin of frame i-1) contributes to the inertia matrix through
its linear and angular velocity Jacobians, eq. (18):

    B(q) = sum_links  Jp^T m Jp + Jo^T R I R^T Jo
         + sum_motors Jp^T m Jp + Jo^T R I_m R^T Jo

The rotor of motor i spins at w(i-1) + k_r qd_i z(i-1), so its angular Jacobian
has k_r z(i-1) in column i; its inertia tensor is I_m z zT (axial only).
C is built from Christoffel symbols of the analytic dB/dq (eq. 27-29), G from
the potential energy (eq. 29). ``arm_model.fast`` is the fast path; tests hold
the two to agreement.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arm_model.oracle import frames


@dataclass(frozen=True)
class Body:
    """One rigid body of the sum in eq. (18), as seen from the base.

    carrier: index of the DH frame the body is rigid with (0 = base).
    mass: kg. com: (3,) m in the carrier frame. inertia: (3, 3) kg m^2 about
    com in carrier axes. spin: (joint index, gear ratio) of a rotor spinning
    about z(carrier) relative to the carrier, or None.
    """

    carrier: int
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    spin: tuple[int, float] | None = None


def bodies(joints) -> list[Body]:
    """Links 1..n and motors 1..n (motor i on link i-1) of a description."""
    out = []
    for i, joint in enumerate(joints, start=1):
        out.append(Body(i, joint.link.mass, joint.link.com, joint.link.inertia))
        axial = joint.motor.rotor_inertia * np.diag([0.0, 0.0, 1.0])
        stator_mass = joint.motor.mass if i > 1 else 0.0  # motor 1 sits on the fixed base
        out.append(Body(i - 1, stator_mass, np.zeros(3), axial, (i, joint.motor.gear_ratio)))
    return out


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _body_jacobians(poses, body: Body, n: int):
    """(Jp (3, n), Jo (3, n), com (3,), inertia (3, 3)) of one body, base frame."""
    carrier = poses[body.carrier]
    rotation = carrier[:3, :3]
    com = carrier[:3, 3] + rotation @ body.com
    jp = np.zeros((3, n))
    jo = np.zeros((3, n))
    for j in range(body.carrier):  # joints j+1 <= carrier move the body
        axis = poses[j, :3, 2]
        jp[:, j] = np.cross(axis, com - poses[j, :3, 3])
        jo[:, j] = axis
    if body.spin is not None:
        joint, ratio = body.spin
        jo[:, joint - 1] += ratio * rotation[:, 2]
    return jp, jo, com, rotation @ body.inertia @ rotation.T


def inertia(dh, body_list, q) -> np.ndarray:
    """B(q), eq. (18), (n, n) kg m^2."""
    n = len(q)
    poses = frames(dh, q)
    total = np.zeros((n, n))
    for body in body_list:
        jp, jo, _, tensor = _body_jacobians(poses, body, n)
        total += body.mass * jp.T @ jp + jo.T @ tensor @ jo
    return total


def inertia_derivative(dh, body_list, q) -> np.ndarray:
    """dB/dq, (n, n, n): element [k, i, j] = d b_ij / d q_k, analytic.

    Moving joint k rotates everything carried by frames >= k about z(k-1)
    through O(k-1): d axis/dq_k = z(k-1) x axis, d point/dq_k = z(k-1) x (point - O(k-1)),
    d(R I R^T)/dq_k = S I - I S with S = skew(z(k-1)).
    """
    n = len(q)
    poses = frames(dh, q)
    axes = poses[:, :3, 2]
    origins = poses[:, :3, 3]
    out = np.zeros((n, n, n))
    for body in body_list:
        jp, jo, com, tensor = _body_jacobians(poses, body, n)
        for k in range(body.carrier):  # q_{k+1} moves the body
            u, o = axes[k], origins[k]
            d_com = np.cross(u, com - o)
            d_jp = np.zeros((3, n))
            d_jo = np.zeros((3, n))
            for j in range(body.carrier):
                axis, origin = axes[j], origins[j]
                d_axis = np.cross(u, axis) if j >= k + 1 else np.zeros(3)
                d_origin = np.cross(u, origin - o) if j >= k + 1 else np.zeros(3)
                d_jp[:, j] = np.cross(d_axis, com - origin) + np.cross(axis, d_com - d_origin)
                d_jo[:, j] = d_axis
            if body.spin is not None:
                joint, ratio = body.spin
                d_jo[:, joint - 1] += ratio * np.cross(u, axes[body.carrier])
            skew = _skew(u)
            d_tensor = skew @ tensor - tensor @ skew
            term = body.mass * d_jp.T @ jp + jo.T @ tensor @ d_jo
            out[k] += term + term.T + jo.T @ d_tensor @ jo
    return out


def coriolis(dh, body_list, q, qd) -> np.ndarray:
    """C(q, qd), (n, n), Christoffel symbols of the first kind (eq. 27-28).

    c_ij = sum_k 1/2 (d b_ij/d q_k + d b_ik/d q_j - d b_jk/d q_i) qd_k, so that
    dB/dt - 2C is skew-symmetric and C qd is the Coriolis and centrifugal torque.
    """
    d_b = inertia_derivative(dh, body_list, q)
    return 0.5 * (np.einsum("kij,k->ij", d_b, qd) + np.einsum("jik,k->ij", d_b, qd)
                  - np.einsum("ijk,k->ij", d_b, qd))


def gravity(dh, body_list, q, g) -> np.ndarray:
    """G(q), eq. (29): G_i = -sum_bodies m g^T Jp[:, i], (n,) N m; g (3,) m/s^2, base frame."""
    n = len(q)
    poses = frames(dh, q)
    total = np.zeros(n)
    for body in body_list:
        jp, _, _, _ = _body_jacobians(poses, body, n)
        total -= body.mass * jp.T @ g
    return total


def kinetic_energy(dh, body_list, q, qd) -> float:
    """K = 1/2 qd^T B(q) qd (eq. 17), J."""
    return 0.5 * float(qd @ inertia(dh, body_list, q) @ qd)


def potential_energy(dh, body_list, q, g) -> float:
    """U = -sum m g^T r_c (eq. 19-22), J, zero at the base origin."""
    poses = frames(dh, q)
    total = 0.0
    for body in body_list:
        com = poses[body.carrier, :3, 3] + poses[body.carrier, :3, :3] @ body.com
        total -= body.mass * float(g @ com)
    return total
