"""Fast path for the control loop: recursive Newton-Euler, compiled with numba.

Same physics as ``arm_model.lagrange`` (tests hold the two to 1e-10), computed
by the O(n) recursion in link frames (Siciliano et al. sec. 7.5), extended with
the geared rotors of sec. 7.3: rotor i sits on link i-1 at O(i-1), spins at
w(i-1) + k_r qd_i z(i-1) and has axial inertia I_m only. Its rate of angular
momentum is a pure moment on link i-1, and joint i carries k_r I_m times its
axial acceleration through the gear. Motor stator masses are lumped into the
link that carries them (``lumped_links``).

The inertia matrix is assembled column by column from the same recursion
(qd = 0, g = 0, qdd = e_j), and forward dynamics solves B qdd = tau - N by
Cholesky.

Array layout (the "model" of each call, built once by ``arm_model.Robot``):
dh (n, 4) [a, alpha, d, offset]; mass (n,); com (n, 3) in frame i;
inertia (n, 3, 3) about com, frame-i axes; rotor (n,) kg m^2; ratio (n,).
"""
from __future__ import annotations

import numpy as np
from numba import njit


def lumped_links(joints) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Link i plus the stator of motor i+1 (a point mass at O_i): (mass, com, inertia) arrays."""
    n = len(joints)
    mass = np.zeros(n)
    com = np.zeros((n, 3))
    tensor = np.zeros((n, 3, 3))
    for i, joint in enumerate(joints):
        stator = joints[i + 1].motor.mass if i + 1 < n else 0.0
        m_link, c_link = joint.link.mass, joint.link.com
        total = m_link + stator
        centre = m_link * c_link / total if total > 0.0 else np.zeros(3)
        shift_link, shift_stator = c_link - centre, -centre
        tensor[i] = (joint.link.inertia
                     + m_link * (shift_link @ shift_link * np.eye(3) - np.outer(shift_link, shift_link))
                     + stator * (shift_stator @ shift_stator * np.eye(3)
                                 - np.outer(shift_stator, shift_stator)))
        mass[i], com[i] = total, centre
    return mass, com, tensor


@njit(cache=True, fastmath=False)
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True)
def _link_rotations(dh, q, rot, pos):
    """rot[i] = R(i-1, i); pos[i] = O(i-1)->O(i) in frame i."""
    for i in range(q.shape[0]):
        theta = q[i] + dh[i, 3]
        ct, st = np.cos(theta), np.sin(theta)
        ca, sa = np.cos(dh[i, 1]), np.sin(dh[i, 1])
        rot[i, 0, 0] = ct
        rot[i, 0, 1] = -st * ca
        rot[i, 0, 2] = st * sa
        rot[i, 1, 0] = st
        rot[i, 1, 1] = ct * ca
        rot[i, 1, 2] = -ct * sa
        rot[i, 2, 0] = 0.0
        rot[i, 2, 1] = sa
        rot[i, 2, 2] = ca
        pos[i, 0] = dh[i, 0]
        pos[i, 1] = dh[i, 2] * sa
        pos[i, 2] = dh[i, 2] * ca


@njit(cache=True)
def _rnea(dh, mass, com, inertia, rotor, ratio, rot, pos, qd, qdd, base_accel, tip_force,
          tip_moment, tau):
    """Newton-Euler recursion given precomputed rotations.

    base_accel: (3,) acceleration of the base origin, base frame (= -g for gravity).
    tip_force, tip_moment: (3,) wrench the flange exerts on the environment,
    moment about the flange origin, in the flange frame. Writes tau (n,).
    """
    n = qd.shape[0]
    w = np.zeros((n + 1, 3))
    wd = np.zeros((n + 1, 3))
    acc = np.zeros((n + 1, 3))
    acc[0, :] = base_accel
    ac = np.zeros((n, 3))
    spin_rate = np.zeros(n)
    rotor_moment = np.zeros((n, 3))  # moment of rotor i on its carrier, frame i-1
    tmp = np.zeros(3)
    tmp2 = np.zeros(3)
    v = np.zeros(3)
    vd = np.zeros(3)
    for i in range(n):
        # rotor i on link i-1 (frame i): spin s = w.z + k qd, axial rate sd
        s = w[i, 2] + ratio[i] * qd[i]
        spin_rate[i] = wd[i, 2] + ratio[i] * qdd[i]
        rotor_moment[i, 0] = rotor[i] * s * w[i, 1]
        rotor_moment[i, 1] = -rotor[i] * s * w[i, 0]
        rotor_moment[i, 2] = rotor[i] * spin_rate[i]
        # link i: w_i = R^T (w + qd z), wd_i = R^T (wd + qdd z + qd w x z)
        v[0] = w[i, 0]
        v[1] = w[i, 1]
        v[2] = w[i, 2] + qd[i]
        vd[0] = wd[i, 0] + qd[i] * w[i, 1]
        vd[1] = wd[i, 1] - qd[i] * w[i, 0]
        vd[2] = wd[i, 2] + qdd[i]
        for r in range(3):
            w[i + 1, r] = rot[i, 0, r] * v[0] + rot[i, 1, r] * v[1] + rot[i, 2, r] * v[2]
            wd[i + 1, r] = rot[i, 0, r] * vd[0] + rot[i, 1, r] * vd[1] + rot[i, 2, r] * vd[2]
            acc[i + 1, r] = (rot[i, 0, r] * acc[i, 0] + rot[i, 1, r] * acc[i, 1]
                             + rot[i, 2, r] * acc[i, 2])
        # origin acceleration: a_i = R^T a + wd x p + w x (w x p)
        _cross(w[i + 1], pos[i], tmp)
        _cross(w[i + 1], tmp, tmp2)
        _cross(wd[i + 1], pos[i], tmp)
        for r in range(3):
            acc[i + 1, r] += tmp[r] + tmp2[r]
        _cross(w[i + 1], com[i], tmp)
        _cross(w[i + 1], tmp, tmp2)
        _cross(wd[i + 1], com[i], tmp)
        for r in range(3):
            ac[i, r] = acc[i + 1, r] + tmp[r] + tmp2[r]

    f_next = np.empty(3)
    n_next = np.empty(3)
    f_next[:] = tip_force
    n_next[:] = tip_moment
    force = np.zeros(3)
    moment = np.zeros(3)
    arm = np.zeros(3)
    iw = np.zeros(3)
    for i in range(n - 1, -1, -1):
        m = mass[i]
        for r in range(3):
            force[r] = m * ac[i, r]
            iw[r] = inertia[i, r, 0] * w[i + 1, 0] + inertia[i, r, 1] * w[i + 1, 1] \
                + inertia[i, r, 2] * w[i + 1, 2]
        _cross(w[i + 1], iw, moment)
        for r in range(3):
            moment[r] += inertia[i, r, 0] * wd[i + 1, 0] + inertia[i, r, 1] * wd[i + 1, 1] \
                + inertia[i, r, 2] * wd[i + 1, 2]
            arm[r] = pos[i, r] + com[i, r]
        # about O(i-1): N + (p + c) x F + n_next + p x f_next + rotor i+1 moment
        _cross(arm, force, tmp)
        _cross(pos[i], f_next, tmp2)
        for r in range(3):
            moment[r] += tmp[r] + n_next[r] + tmp2[r]
            force[r] += f_next[r]
        if i + 1 < n:
            for r in range(3):
                moment[r] += rotor_moment[i + 1, r]
        # joint axis z(i-1) in frame i is R^T e3 = row 2 of R
        tau[i] = (rot[i, 2, 0] * moment[0] + rot[i, 2, 1] * moment[1] + rot[i, 2, 2] * moment[2]
                  + ratio[i] * rotor[i] * spin_rate[i])
        for r in range(3):
            f_next[r] = rot[i, r, 0] * force[0] + rot[i, r, 1] * force[1] + rot[i, r, 2] * force[2]
            n_next[r] = rot[i, r, 0] * moment[0] + rot[i, r, 1] * moment[1] \
                + rot[i, r, 2] * moment[2]


@njit(cache=True)
def _tip_wrench(rot, wrench, tip_force, tip_moment):
    """Express a base-frame wrench (6,) in the flange frame."""
    n = rot.shape[0]
    total = np.eye(3)
    for i in range(n):
        total = total @ rot[i]
    for r in range(3):
        tip_force[r] = total[0, r] * wrench[0] + total[1, r] * wrench[1] + total[2, r] * wrench[2]
        tip_moment[r] = total[0, r] * wrench[3] + total[1, r] * wrench[4] + total[2, r] * wrench[5]


@njit(cache=True)
def _inertia_columns(dh, mass, com, inertia, rotor, ratio, rot, pos, out):
    n = out.shape[0]
    zero3 = np.zeros(3)
    zero = np.zeros(n)
    unit = np.zeros(n)
    column = np.zeros(n)
    for j in range(n):
        unit[:] = 0.0
        unit[j] = 1.0
        _rnea(dh, mass, com, inertia, rotor, ratio, rot, pos, zero, unit, zero3, zero3, zero3,
              column)
        out[:, j] = column
    # symmetrise the round-off so Cholesky sees an exactly symmetric matrix
    for i in range(n):
        for j in range(i):
            avg = 0.5 * (out[i, j] + out[j, i])
            out[i, j] = avg
            out[j, i] = avg


@njit(cache=True)
def inverse_dynamics(dh, mass, com, inertia, rotor, ratio, viscous, coulomb, gravity,
                     q, qd, qdd, wrench):
    """tau = B qdd + C qd + Fv qd + Fs sgn(qd) + G + J^T F_e (paper eq. 30), (n,) N m.

    gravity: (3,) m/s^2 base frame; wrench: (6,) N, N m, base frame, exerted by the
    flange on the environment, moment about the flange origin.
    """
    n = q.shape[0]
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    _link_rotations(dh, q, rot, pos)
    tip_force = np.zeros(3)
    tip_moment = np.zeros(3)
    _tip_wrench(rot, wrench, tip_force, tip_moment)
    tau = np.empty(n)
    _rnea(dh, mass, com, inertia, rotor, ratio, rot, pos, qd, qdd, -gravity, tip_force,
          tip_moment, tau)
    for i in range(n):
        tau[i] += viscous[i] * qd[i] + coulomb[i] * np.sign(qd[i])
    return tau


@njit(cache=True)
def inertia_matrix(dh, mass, com, inertia, rotor, ratio, q):
    """B(q), (n, n) kg m^2."""
    n = q.shape[0]
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    _link_rotations(dh, q, rot, pos)
    out = np.empty((n, n))
    _inertia_columns(dh, mass, com, inertia, rotor, ratio, rot, pos, out)
    return out


@njit(cache=True)
def forward_dynamics(dh, mass, com, inertia, rotor, ratio, viscous, coulomb, gravity,
                     q, qd, tau, wrench):
    """qdd = B^-1 (tau - N) by Cholesky, (n,) rad/s^2 (paper eq. 32)."""
    n = q.shape[0]
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    _link_rotations(dh, q, rot, pos)
    tip_force = np.zeros(3)
    tip_moment = np.zeros(3)
    _tip_wrench(rot, wrench, tip_force, tip_moment)
    bias = np.empty(n)
    _rnea(dh, mass, com, inertia, rotor, ratio, rot, pos, qd, np.zeros(n), -gravity, tip_force,
          tip_moment, bias)
    b = np.empty((n, n))
    _inertia_columns(dh, mass, com, inertia, rotor, ratio, rot, pos, b)
    rhs = np.empty(n)
    for i in range(n):
        rhs[i] = tau[i] - bias[i] - viscous[i] * qd[i] - coulomb[i] * np.sign(qd[i])
    # Cholesky B = L L^T, then two triangular solves
    low = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            acc = b[i, j]
            for k in range(j):
                acc -= low[i, k] * low[j, k]
            if i == j:
                if acc <= 0.0:
                    raise ValueError("inertia matrix is not positive definite")
                low[i, i] = np.sqrt(acc)
            else:
                low[i, j] = acc / low[j, j]
    y = np.empty(n)
    for i in range(n):
        acc = rhs[i]
        for k in range(i):
            acc -= low[i, k] * y[k]
        y[i] = acc / low[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, n):
            acc -= low[k, i] * x[k]
        x[i] = acc / low[i, i]
    return x
