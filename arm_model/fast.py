"""Fast path for the control loop: recursive Newton-Euler, compiled with numba.

Same physics as ``arm_model.lagrange`` (tests hold the two to 1e-10), computed
by the O(n) recursion in link frames (Siciliano et al. sec. 7.5), extended with
the geared rotors of sec. 7.3: rotor i sits on link i-1 at O(i-1), spins at
w(i-1) + k_r qd_i z(i-1) and has axial inertia I_m only. Its rate of angular
momentum is a pure moment on link i-1, and joint i carries k_r I_m times its
axial acceleration through the gear. Motor stator masses are lumped into the
link that carries them (``lumped_links``).

The inertia matrix is eq. (18) summed by composite rigid bodies (the rotors as
rank-one terms), and forward dynamics solves B qdd = tau - N by Cholesky. The
``_into`` functions at the end work in preallocated data (``make_data``, a ``Data``),
allocate nothing, and are what the compiled closed loop (``arm_sim.compiled``) calls.

The constant model is one flat vector (``pack``), built once by ``arm_model.Robot``, and
unpacked into the named arrays of ``Model`` (``unpack``) for the ``_into`` functions.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

# The pieces of one dynamics call are inlined (numba IR) into it: the call boundaries between
# them, which pass the model and data tuples of arrays, cost more than their arithmetic
# (measured: forward dynamics 2.0 us with them, 0.83 us inlined; Newton-Euler 0.18 us, 0.84 us
# behind its two wrappers). The public ``*_into`` calls stay boundaries: inlining them at the
# closed loop's nine call sites took its first compilation from 23 s to 157 s, for no gain.
kernel = njit(cache=True, inline="always")


class Model(NamedTuple):
    """The constant model of an n-joint arm as named arrays (``unpack`` builds it from
    ``pack``): numba compiles a named tuple as a plain one, so a name costs nothing. Row i
    belongs to joint i+1 and the link it moves, whose frame is DH frame i+1."""
    dh: np.ndarray        # (n, 4) [a m, alpha rad, d m, offset rad]
    mass: np.ndarray      # (n,) kg, the link with the stator of the next motor (lumped_links)
    com: np.ndarray       # (n, 3) m, in the link's frame
    inertia: np.ndarray   # (n, 3, 3) kg m^2 about the com, the link frame's axes
    rotor: np.ndarray     # (n,) kg m^2, the joint's rotor: axial inertia I_m
    ratio: np.ndarray     # (n,) its gear ratio k_r
    viscous: np.ndarray   # (n,) N m s/rad
    coulomb: np.ndarray   # (n,) N m
    gravity: np.ndarray   # (3,) m/s^2, base frame
    trig: np.ndarray      # (n, 2) cos and sin of alpha: computed once, not per call


class Data(NamedTuple):
    """Every scratch array of one ``forward_dynamics_into`` / ``inverse_dynamics_into`` call
    (``make_data`` builds it: the Data of Pinocchio's Model/Data split), with what each holds
    after a call. Rows of (n, ...) arrays are joints as in ``Model``; rows of (n+1, ...)
    arrays are DH frames 0 (the base) to n."""
    rot: np.ndarray              # (n, 3, 3) R(i, i+1) of row i
    pos: np.ndarray              # (n, 3) m, O(i) -> O(i+1) in frame i+1
    poses: np.ndarray            # (n+1, 4, 4) each frame's pose in the base frame, m
    w: np.ndarray                # (n+1, 3) rad/s, the frame's angular velocity, in it
    wd: np.ndarray               # (n+1, 3) rad/s^2, its angular acceleration, in it
    acc: np.ndarray              # (n+1, 3) m/s^2, its origin's acceleration, in it
    ac: np.ndarray               # (n, 3) m/s^2, the link's com acceleration, link frame
    spin_rate: np.ndarray        # (n,) rad/s^2, the rotor's axial angular acceleration
    rotor_moment: np.ndarray     # (n, 3) N m, the rotor's rate of angular momentum, in
                                 # frame i (of the link carrying it)
    tip_force: np.ndarray        # (3,) N, flange on environment, flange frame
    tip_moment: np.ndarray       # (3,) N m, about the flange origin, flange frame
    base_accel: np.ndarray       # (3,) m/s^2, base origin's acceleration (= -g), base frame
    flange_rotation: np.ndarray  # (3, 3) R(0, n), built joint by joint
    rotation_step: np.ndarray    # (3, 3) the next product of that chain
    zeros: np.ndarray            # (n,) must hold zeros: the qdd of the bias N
    bias: np.ndarray             # (n,) N m, N = C qd + Fv qd + Fs sgn qd + G + J^T F_e
    inertia_matrix: np.ndarray   # (n, n) kg m^2, B(q)
    cholesky: np.ndarray         # (n, n) L of B = L L^T, lower triangle
    half_solve: np.ndarray       # (n,) L^-1 (tau - N)
    net_torque: np.ndarray       # (n,) N m, tau - N
    momentum: np.ndarray         # (3, n) composite body j's momentum per unit qd_j, base frame
    angular: np.ndarray          # (3, n) its angular momentum about the base origin, likewise
    world_inertia: np.ndarray    # (3, 3) kg m^2, a link's inertia in base axes
    rotated: np.ndarray          # (3, 3) R I of that link
    rotor_axis: np.ndarray       # (n,) u of rotor k: u_j = z_k . z_j (j < k), u_k = k_r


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


@njit(cache=True)
def _link_rotations(dh, q, rot, pos):
    """rot[i] = R(i-1, i); pos[i] = O(i-1)->O(i) in frame i."""
    n = q.shape[0]
    trig = np.empty((n, 2))
    for i in range(n):
        trig[i, 0] = np.cos(dh[i, 1])
        trig[i, 1] = np.sin(dh[i, 1])
    _link_rotations_trig(dh, trig, q, rot, pos)


@kernel
def _link_rotations_trig(dh, trig, q, rot, pos):
    """``_link_rotations`` with cos and sin of each alpha given, trig (n, 2)."""
    for i in range(q.shape[0]):
        theta = q[i] + dh[i, 3]
        ct, st = np.cos(theta), np.sin(theta)
        ca, sa = trig[i, 0], trig[i, 1]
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


@kernel
def _rnea(model, data, qd, qdd, tau):
    """Newton-Euler recursion into tau (n,) N m, given the link geometry (data.rot, data.pos),
    the base origin's acceleration data.base_accel (base frame; -g for gravity) and the
    wrench the flange exerts on the environment (data.tip_force, data.tip_moment, flange
    frame)."""
    n = qd.shape[0]
    mass, com, inertia, rotor, ratio = model.mass, model.com, model.inertia, model.rotor, \
        model.ratio
    rot, pos, base_accel = data.rot, data.pos, data.base_accel
    w, wd, acc, ac = data.w, data.wd, data.acc, data.ac
    spin_rate, rotor_moment = data.spin_rate, data.rotor_moment
    # scalars and indices only: a view per vector costs more than its arithmetic
    for r in range(3):
        w[0, r] = 0.0
        wd[0, r] = 0.0
        acc[0, r] = base_accel[r]
    for i in range(n):
        s = w[i, 2] + ratio[i] * qd[i]
        spin_rate[i] = wd[i, 2] + ratio[i] * qdd[i]
        rotor_moment[i, 0] = rotor[i] * s * w[i, 1]
        rotor_moment[i, 1] = -rotor[i] * s * w[i, 0]
        rotor_moment[i, 2] = rotor[i] * spin_rate[i]
        v0 = w[i, 0]; v1 = w[i, 1]; v2 = w[i, 2] + qd[i]
        d0 = wd[i, 0] + qd[i] * w[i, 1]
        d1 = wd[i, 1] - qd[i] * w[i, 0]
        d2 = wd[i, 2] + qdd[i]
        a0 = acc[i, 0]; a1 = acc[i, 1]; a2 = acc[i, 2]
        for r in range(3):
            w[i + 1, r] = rot[i, 0, r] * v0 + rot[i, 1, r] * v1 + rot[i, 2, r] * v2
            wd[i + 1, r] = rot[i, 0, r] * d0 + rot[i, 1, r] * d1 + rot[i, 2, r] * d2
            acc[i + 1, r] = rot[i, 0, r] * a0 + rot[i, 1, r] * a1 + rot[i, 2, r] * a2
        wx, wy, wz = w[i + 1, 0], w[i + 1, 1], w[i + 1, 2]
        ax, ay, az = wd[i + 1, 0], wd[i + 1, 1], wd[i + 1, 2]
        px, py, pz = pos[i, 0], pos[i, 1], pos[i, 2]
        # tmp = w x p ; tmp2 = w x tmp ; tmp = wd x p
        t0 = wy * pz - wz * py; t1 = wz * px - wx * pz; t2 = wx * py - wy * px
        u0 = wy * t2 - wz * t1; u1 = wz * t0 - wx * t2; u2 = wx * t1 - wy * t0
        t0 = ay * pz - az * py; t1 = az * px - ax * pz; t2 = ax * py - ay * px
        acc[i + 1, 0] += t0 + u0
        acc[i + 1, 1] += t1 + u1
        acc[i + 1, 2] += t2 + u2
        cx, cy, cz = com[i, 0], com[i, 1], com[i, 2]
        t0 = wy * cz - wz * cy; t1 = wz * cx - wx * cz; t2 = wx * cy - wy * cx
        u0 = wy * t2 - wz * t1; u1 = wz * t0 - wx * t2; u2 = wx * t1 - wy * t0
        t0 = ay * cz - az * cy; t1 = az * cx - ax * cz; t2 = ax * cy - ay * cx
        ac[i, 0] = acc[i + 1, 0] + t0 + u0
        ac[i, 1] = acc[i + 1, 1] + t1 + u1
        ac[i, 2] = acc[i + 1, 2] + t2 + u2
    f0, f1, f2 = data.tip_force[0], data.tip_force[1], data.tip_force[2]
    n0, n1, n2 = data.tip_moment[0], data.tip_moment[1], data.tip_moment[2]
    for i in range(n - 1, -1, -1):
        m = mass[i]
        F0 = m * ac[i, 0]; F1 = m * ac[i, 1]; F2 = m * ac[i, 2]
        wx, wy, wz = w[i + 1, 0], w[i + 1, 1], w[i + 1, 2]
        ax, ay, az = wd[i + 1, 0], wd[i + 1, 1], wd[i + 1, 2]
        I = inertia[i]
        iw0 = I[0, 0] * wx + I[0, 1] * wy + I[0, 2] * wz
        iw1 = I[1, 0] * wx + I[1, 1] * wy + I[1, 2] * wz
        iw2 = I[2, 0] * wx + I[2, 1] * wy + I[2, 2] * wz
        M0 = wy * iw2 - wz * iw1; M1 = wz * iw0 - wx * iw2; M2 = wx * iw1 - wy * iw0
        M0 += I[0, 0] * ax + I[0, 1] * ay + I[0, 2] * az
        M1 += I[1, 0] * ax + I[1, 1] * ay + I[1, 2] * az
        M2 += I[2, 0] * ax + I[2, 1] * ay + I[2, 2] * az
        px, py, pz = pos[i, 0], pos[i, 1], pos[i, 2]
        r0 = px + com[i, 0]; r1 = py + com[i, 1]; r2 = pz + com[i, 2]
        t0 = r1 * F2 - r2 * F1; t1 = r2 * F0 - r0 * F2; t2 = r0 * F1 - r1 * F0
        u0 = py * f2 - pz * f1; u1 = pz * f0 - px * f2; u2 = px * f1 - py * f0
        M0 += t0 + n0 + u0; M1 += t1 + n1 + u1; M2 += t2 + n2 + u2
        F0 += f0; F1 += f1; F2 += f2
        if i + 1 < n:
            M0 += rotor_moment[i + 1, 0]; M1 += rotor_moment[i + 1, 1]; M2 += rotor_moment[i + 1, 2]
        tau[i] = (rot[i, 2, 0] * M0 + rot[i, 2, 1] * M1 + rot[i, 2, 2] * M2
                  + ratio[i] * rotor[i] * spin_rate[i])
        f0 = rot[i, 0, 0] * F0 + rot[i, 0, 1] * F1 + rot[i, 0, 2] * F2
        f1 = rot[i, 1, 0] * F0 + rot[i, 1, 1] * F1 + rot[i, 1, 2] * F2
        f2 = rot[i, 2, 0] * F0 + rot[i, 2, 1] * F1 + rot[i, 2, 2] * F2
        n0 = rot[i, 0, 0] * M0 + rot[i, 0, 1] * M1 + rot[i, 0, 2] * M2
        n1 = rot[i, 1, 0] * M0 + rot[i, 1, 1] * M1 + rot[i, 1, 2] * M2
        n2 = rot[i, 2, 0] * M0 + rot[i, 2, 1] * M1 + rot[i, 2, 2] * M2


@njit(cache=True)
def _tip_wrench(rot, wrench, tip_force, tip_moment):
    """Express a base-frame wrench (6,) in the flange frame."""
    _tip_wrench_into(rot, wrench, tip_force, tip_moment, np.empty((3, 3)), np.empty((3, 3)))


@kernel
def _tip_wrench_into(rot, wrench, tip_force, tip_moment, total, step):
    """``_tip_wrench`` with its two (3, 3) scratch matrices given."""
    n = rot.shape[0]
    for r in range(3):
        for c in range(3):
            total[r, c] = 1.0 if r == c else 0.0
    for i in range(n):  # R(0, n) by hand: numba's @ on 3x3 goes through BLAS, ~1 us a call
        for r in range(3):
            for c in range(3):
                step[r, c] = (total[r, 0] * rot[i, 0, c] + total[r, 1] * rot[i, 1, c]
                              + total[r, 2] * rot[i, 2, c])
        for r in range(3):
            for c in range(3):
                total[r, c] = step[r, c]
    _wrench_in_frame(total, wrench, tip_force, tip_moment)


@kernel
def _wrench_in_frame(rotation, wrench, tip_force, tip_moment):
    """R^T f, R^T m of a base-frame wrench (6,), R (3, 3) or wider the frame's orientation."""
    for r in range(3):
        tip_force[r] = (rotation[0, r] * wrench[0] + rotation[1, r] * wrench[1]
                        + rotation[2, r] * wrench[2])
        tip_moment[r] = (rotation[0, r] * wrench[3] + rotation[1, r] * wrench[4]
                         + rotation[2, r] * wrench[5])


def pack(dh, mass, com, inertia, rotor, ratio, viscous, coulomb, gravity) -> np.ndarray:
    """All constant model arrays in one flat vector: one argument to each compiled call,
    because numba's dispatch cost grows with the number of arguments."""
    return np.concatenate([np.ravel(x) for x in (dh, mass, com, inertia, rotor, ratio, viscous,
                                                 coulomb, gravity)]).astype(float)


@kernel
def _rnea_friction(model, data, qd, qdd, out):
    """Newton-Euler with gravity and the flange wrench (data.tip_force, data.tip_moment),
    plus Fv qd + Fs sgn(qd), into ``out`` (n,) N m, given the link geometry (data.rot,
    data.pos)."""
    n = qd.shape[0]
    for r in range(3):
        data.base_accel[r] = -model.gravity[r]
    _rnea(model, data, qd, qdd, out)
    for i in range(n):
        out[i] += model.viscous[i] * qd[i] + model.coulomb[i] * np.sign(qd[i])


@kernel
def _point_jacobian(poses, count, point, out):
    """Linear-velocity Jacobian columns z_j x (point - O_j) of a point moved by the first
    ``count`` joints, into out[:3, :count] (base frame)."""
    for j in range(count):
        z = poses[j, :3, 2]
        dx = point[0] - poses[j, 0, 3]
        dy = point[1] - poses[j, 1, 3]
        dz = point[2] - poses[j, 2, 3]
        out[0, j] = z[1] * dz - z[2] * dy
        out[1, j] = z[2] * dx - z[0] * dz
        out[2, j] = z[0] * dy - z[1] * dx


@kernel
def _inertia_into(model, poses, out, momentum, angular, world, tmp, u):
    """B(q) of eq. (18) by composite rigid bodies, into ``out`` (n, n) kg m^2: the bodies'
    sum of ``_inertia_into`` regrouped, ~2x fewer operations.

    Joint j turns the composite of links j..n-1 (mass M, first moment h = M c, inertia J about
    the base origin, all base frame) with the unit twist (z_j, v_j = O_j x z_j); its momentum
    is p = M v_j + z_j x h, L = h x v_j + J z_j, and b_ij = z_i . L + v_i . p for i <= j. The
    rotor k adds I_m u u^T, u_j = z_k . z_j (j < k) and u_k = k_r. Scratch: momentum, angular (3, n); world,
    tmp (3, 3); u (n,).
    """
    n = out.shape[0]
    mass, com, inertia, rotor, ratio = model.mass, model.com, model.inertia, model.rotor, \
        model.ratio
    total = 0.0
    h0 = h1 = h2 = 0.0
    j00 = j11 = j22 = j01 = j02 = j12 = 0.0
    for i in range(n - 1, -1, -1):
        p = i + 1
        c0 = poses[p, 0, 3] + poses[p, 0, 0] * com[i, 0] + poses[p, 0, 1] * com[i, 1] \
            + poses[p, 0, 2] * com[i, 2]
        c1 = poses[p, 1, 3] + poses[p, 1, 0] * com[i, 0] + poses[p, 1, 1] * com[i, 1] \
            + poses[p, 1, 2] * com[i, 2]
        c2 = poses[p, 2, 3] + poses[p, 2, 0] * com[i, 0] + poses[p, 2, 1] * com[i, 1] \
            + poses[p, 2, 2] * com[i, 2]
        for r in range(3):  # R I R^T
            for c in range(3):
                tmp[r, c] = poses[p, r, 0] * inertia[i, 0, c] + poses[p, r, 1] * inertia[i, 1, c] \
                    + poses[p, r, 2] * inertia[i, 2, c]
        for r in range(3):
            for c in range(r, 3):
                world[r, c] = tmp[r, 0] * poses[p, c, 0] + tmp[r, 1] * poses[p, c, 1] \
                    + tmp[r, 2] * poses[p, c, 2]
        m = mass[i]
        total += m
        h0 += m * c0
        h1 += m * c1
        h2 += m * c2
        square = c0 * c0 + c1 * c1 + c2 * c2  # parallel axes to the base origin
        j00 += world[0, 0] + m * (square - c0 * c0)
        j11 += world[1, 1] + m * (square - c1 * c1)
        j22 += world[2, 2] + m * (square - c2 * c2)
        j01 += world[0, 1] - m * c0 * c1
        j02 += world[0, 2] - m * c0 * c2
        j12 += world[1, 2] - m * c1 * c2
        z0, z1, z2 = poses[i, 0, 2], poses[i, 1, 2], poses[i, 2, 2]
        o0, o1, o2 = poses[i, 0, 3], poses[i, 1, 3], poses[i, 2, 3]
        v0 = o1 * z2 - o2 * z1
        v1 = o2 * z0 - o0 * z2
        v2 = o0 * z1 - o1 * z0
        momentum[0, i] = total * v0 + (z1 * h2 - z2 * h1)
        momentum[1, i] = total * v1 + (z2 * h0 - z0 * h2)
        momentum[2, i] = total * v2 + (z0 * h1 - z1 * h0)
        angular[0, i] = (h1 * v2 - h2 * v1) + (j00 * z0 + j01 * z1 + j02 * z2)
        angular[1, i] = (h2 * v0 - h0 * v2) + (j01 * z0 + j11 * z1 + j12 * z2)
        angular[2, i] = (h0 * v1 - h1 * v0) + (j02 * z0 + j12 * z1 + j22 * z2)
    for a in range(n):
        z0, z1, z2 = poses[a, 0, 2], poses[a, 1, 2], poses[a, 2, 2]
        o0, o1, o2 = poses[a, 0, 3], poses[a, 1, 3], poses[a, 2, 3]
        v0 = o1 * z2 - o2 * z1
        v1 = o2 * z0 - o0 * z2
        v2 = o0 * z1 - o1 * z0
        for b in range(a, n):  # lower triangle: row b >= column a
            out[b, a] = (z0 * angular[0, b] + z1 * angular[1, b] + z2 * angular[2, b]
                         + v0 * momentum[0, b] + v1 * momentum[1, b] + v2 * momentum[2, b])
    for k in range(n):  # rotor k spins about z of frame k (its carrier, link k-1)
        x0, x1, x2 = poses[k, 0, 2], poses[k, 1, 2], poses[k, 2, 2]
        for j in range(k):
            u[j] = x0 * poses[j, 0, 2] + x1 * poses[j, 1, 2] + x2 * poses[j, 2, 2]
        u[k] = ratio[k]
        for a in range(k + 1):
            for b in range(a + 1):
                out[a, b] += rotor[k] * u[a] * u[b]
    for a in range(n):
        for b in range(a):
            out[b, a] = out[a, b]


@njit(cache=True)
def _geometry(params, q):
    n = q.shape[0]
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    _link_rotations(params[:4 * n].reshape((n, 4)), q, rot, pos)
    return rot, pos


@njit(cache=True)
def inverse_dynamics(params, q, qd, qdd, wrench):
    """tau = B qdd + C qd + Fv qd + Fs sgn(qd) + G + J^T F_e (paper eq. 30), (n,) N m.

    params: ``pack(...)`` of the model; wrench: (6,) N, N m, base frame, exerted by
    the flange on the environment, moment about the flange origin.
    """
    n = q.shape[0]
    tau = np.empty(n)
    inverse_dynamics_into(unpack(params), q, qd, qdd, wrench, make_data(n), tau)
    return tau


@njit(cache=True)
def inertia_matrix(params, q):
    """B(q), (n, n) kg m^2 (eq. 18 with axial rotors)."""
    n = q.shape[0]
    model = unpack(params)
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    _link_rotations_trig(model.dh, model.trig, q, rot, pos)
    out = np.empty((n, n))
    _inertia_into(model, _frames_from_geometry(rot, pos), out, np.empty((3, n)),
                  np.empty((3, n)), np.empty((3, 3)), np.empty((3, 3)), np.empty(n))
    return out


@njit(cache=True)
def forward_dynamics(params, q, qd, tau, wrench):
    """qdd = B^-1 (tau - N) by Cholesky, (n,) rad/s^2 (paper eq. 32)."""
    n = q.shape[0]
    out = np.empty(n)
    forward_dynamics_into(unpack(params), q, qd, tau, wrench, make_data(n), out)
    return out


@njit(cache=True)
def frames(params, q):
    """Poses of DH frames 0..n in the base frame, (n+1, 4, 4)."""
    rot, pos = _geometry(params, q)
    return _frames_from_geometry(rot, pos)


@njit(cache=True)
def _frames_from_geometry(rot, pos):
    out = np.zeros((rot.shape[0] + 1, 4, 4))
    _frames_into(rot, pos, out)
    return out


@kernel
def _frames_into(rot, pos, out):
    """Poses of DH frames 0..n in the base frame into ``out`` (n+1, 4, 4)."""
    n = rot.shape[0]
    for r in range(4):
        for c in range(4):
            out[0, r, c] = 1.0 if r == c else 0.0
    for i in range(n):
        out[i + 1, 3, 0] = 0.0
        out[i + 1, 3, 1] = 0.0
        out[i + 1, 3, 2] = 0.0
        out[i + 1, 3, 3] = 1.0
        for r in range(3):
            for c in range(3):
                out[i + 1, r, c] = (out[i, r, 0] * rot[i, 0, c] + out[i, r, 1] * rot[i, 1, c]
                                    + out[i, r, 2] * rot[i, 2, c])
            # O_i = O_{i-1} + R_{0,i} pos_i (pos is expressed in frame i)
            out[i + 1, r, 3] = out[i, r, 3] + (out[i + 1, r, 0] * pos[i, 0]
                                               + out[i + 1, r, 1] * pos[i, 1]
                                               + out[i + 1, r, 2] * pos[i, 2])


@njit(cache=True)
def jacobian(params, q):
    """Geometric Jacobian at the flange origin, base frame, (6, n), linear rows first."""
    n = q.shape[0]
    poses = frames(params, q)
    out = np.empty((6, n))
    _point_jacobian(poses, n, poses[n, :3, 3], out)
    for j in range(n):
        out[3:, j] = poses[j, :3, 2]
    return out


@njit(cache=True)
def _wrist_centre_jacobian(params, q_arm, centre, jac):
    """Wrist centre O3 + d4 z3 (3,) m and its Jacobian in q1..q3 (3, 3), base frame."""
    n = q_arm.shape[0]
    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    _link_rotations(params[:4 * n].reshape((n, 4)), q_arm, rot, pos)
    poses = _frames_from_geometry(rot, pos)
    d4 = params[4 * 3 + 2]
    for r in range(3):
        centre[r] = poses[3, r, 3] + d4 * poses[3, r, 2]
    _point_jacobian(poses, 3, centre, jac)


@njit(cache=True)
def solve_wrist_position(params, target, seed, tolerance, max_step, max_iterations):
    """Compiled twin of ``arm_model.oracle.solve_wrist_position`` (same damped Newton-Raphson).

    Returns (q1..q3 (3,) rad, distance m of the reached wrist centre from target)."""
    q = seed.copy()
    centre = np.empty(3)
    jac = np.empty((3, 3))
    _wrist_centre_jacobian(params, q, centre, jac)
    residual = centre - target
    error = residual @ residual
    damping = 1e-9
    trial_centre = np.empty(3)
    trial_jac = np.empty((3, 3))
    for _ in range(max_iterations):
        if error < tolerance * tolerance:
            break
        jtj = jac.T @ jac
        scale = damping * ((jtj[0, 0] + jtj[1, 1] + jtj[2, 2]) / 3.0 + 1e-12)
        for r in range(3):
            jtj[r, r] += scale
        step = -np.linalg.solve(jtj, jac.T @ residual)
        norm = np.sqrt(step @ step)
        if norm > max_step:
            step *= max_step / norm
        trial = q + step
        _wrist_centre_jacobian(params, trial, trial_centre, trial_jac)
        trial_residual = trial_centre - target
        trial_error = trial_residual @ trial_residual
        if trial_error < error:
            q = trial
            jac[:, :] = trial_jac
            centre[:] = trial_centre
            residual = trial_residual
            error = trial_error
            damping = max(damping * 0.1, 1e-12)
        else:
            damping *= 10.0
            if damping > 1e6:
                break
    return q, np.sqrt(error)


@njit(cache=True)
def _cross3(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


@njit(cache=True)
def inertia_derivative(params, q):
    """dB/dq, (n, n, n): [k, i, j] = d b_ij / d q_k, from the Jacobian form of eq. (18)
    (compiled twin of ``lagrange.inertia_derivative``).

    Joint k+1 turns everything carried by frames > k about z_k through O_k: axes get
    z_k x axis, points z_k x (p - O_k), world inertias S W - W S.
    """
    n = q.shape[0]
    model = unpack(params)
    mass, com, inertia, rotor, ratio = model.mass, model.com, model.inertia, model.rotor, \
        model.ratio
    poses = frames(params, q)
    out = np.zeros((n, n, n))
    jp = np.zeros((3, n))
    jo = np.zeros((3, n))
    d_jp = np.zeros((3, n))
    d_jo = np.zeros((3, n))
    world = np.empty((3, 3))
    for i in range(n):
        pose = poses[i + 1]
        rotation = np.ascontiguousarray(pose[:3, :3])  # numba's @ wants contiguous operands
        centre = pose[:3, 3] + rotation @ np.ascontiguousarray(com[i])
        world[:, :] = rotation @ np.ascontiguousarray(inertia[i]) @ np.ascontiguousarray(rotation.T)
        jp[:, :] = 0.0
        jo[:, :] = 0.0
        for j in range(i + 1):
            jp[:, j] = _cross3(poses[j, :3, 2], centre - poses[j, :3, 3])
            jo[:, j] = poses[j, :3, 2]
        for k in range(i + 1):
            u = poses[k, :3, 2].copy()
            o = poses[k, :3, 3].copy()
            d_centre = _cross3(u, centre - o)
            d_jp[:, :] = 0.0
            d_jo[:, :] = 0.0
            for j in range(i + 1):
                axis = poses[j, :3, 2]
                if j >= k + 1:
                    d_axis = _cross3(u, axis)
                    d_origin = _cross3(u, poses[j, :3, 3] - o)
                else:
                    d_axis = np.zeros(3)
                    d_origin = np.zeros(3)
                d_jp[:, j] = _cross3(d_axis, centre - poses[j, :3, 3]) + \
                    _cross3(axis, d_centre - d_origin)
                d_jo[:, j] = d_axis
            skew = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
            d_world = skew @ world - world @ skew
            term = mass[i] * (d_jp.T @ jp) + jo.T @ world @ d_jo
            out[k] += term + term.T + jo.T @ d_world @ jo
    u_vec = np.zeros(n)
    du = np.zeros(n)
    for k in range(n):  # rotor k on frame k: B += I_m u u^T, u_j = z_k . z_j (j < k), u_k = k_r
        axis = np.ascontiguousarray(poses[k, :3, 2])
        u_vec[:] = 0.0
        for j in range(k):
            u_vec[j] = np.sum(axis * poses[j, :3, 2])
        u_vec[k] = ratio[k]
        for m in range(k):  # q_{m+1} turns frame k but, of the z_j, only those with j > m
            du[:] = 0.0
            turned = _cross3(poses[m, :3, 2], axis)
            for j in range(m + 1):
                du[j] = np.sum(turned * poses[j, :3, 2])
            out[m] += rotor[k] * (np.outer(du, u_vec) + np.outer(u_vec, du))
    return out


@njit(cache=True)
def coriolis(params, q, qd):
    """C(q, qd), (n, n): Christoffel symbols of ``inertia_derivative`` (eq. 27-28)."""
    n = q.shape[0]
    d_b = inertia_derivative(params, q)
    out = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            total = 0.0
            for k in range(n):
                total += (d_b[k, i, j] + d_b[j, i, k] - d_b[i, j, k]) * qd[k]
            out[i, j] = 0.5 * total
    return out


# ----------------------------------------------------------------------------------------------
# Allocation-free forward and inverse dynamics: the Model/Data split of Pinocchio. ``unpack``
# gives the model (constant, shared); ``make_data(n)`` the data (every scratch array of one
# call, made once and reused). The arithmetic is that of the allocating functions above,
# which call these, so both give the same bits.


@njit(cache=True)
def make_data(n):
    """The ``Data`` of ``forward_dynamics_into`` / ``inverse_dynamics_into`` for an n-joint
    model: its arrays carved from one buffer (one allocation), zeroed."""
    sizes = (9 * n, 3 * n, 16 * (n + 1), 3 * (n + 1), 3 * (n + 1), 3 * (n + 1), 3 * n, n,
             3 * n, 3, 3, 3, 9, 9, n, n, n * n, n * n, n, n, 3 * n, 3 * n, 9, 9, n)
    total = 0
    for size in sizes:
        total += size
    buffer = np.zeros(total)
    views = []
    k = 0
    for size in sizes:
        views.append(buffer[k:k + size])
        k += size
    return Data(rot=views[0].reshape((n, 3, 3)), pos=views[1].reshape((n, 3)),
                poses=views[2].reshape((n + 1, 4, 4)), w=views[3].reshape((n + 1, 3)),
                wd=views[4].reshape((n + 1, 3)), acc=views[5].reshape((n + 1, 3)),
                ac=views[6].reshape((n, 3)), spin_rate=views[7],
                rotor_moment=views[8].reshape((n, 3)), tip_force=views[9],
                tip_moment=views[10], base_accel=views[11],
                flange_rotation=views[12].reshape((3, 3)),
                rotation_step=views[13].reshape((3, 3)), zeros=views[14], bias=views[15],
                inertia_matrix=views[16].reshape((n, n)), cholesky=views[17].reshape((n, n)),
                half_solve=views[18], net_torque=views[19], momentum=views[20].reshape((3, n)),
                angular=views[21].reshape((3, n)), world_inertia=views[22].reshape((3, 3)),
                rotated=views[23].reshape((3, 3)), rotor_axis=views[24])


@njit(cache=True)
def unpack(params):
    """The ``Model`` of ``pack``'s vector, the first argument of the ``_into`` functions:
    unpacked once per loop, not per call."""
    n = (params.shape[0] - 3) // 21
    k = 0
    dh = params[k:k + 4 * n].reshape((n, 4))
    k += 4 * n
    mass = params[k:k + n]
    k += n
    com = params[k:k + 3 * n].reshape((n, 3))
    k += 3 * n
    inertia = params[k:k + 9 * n].reshape((n, 3, 3))
    k += 9 * n
    trig = np.empty((n, 2))
    for i in range(n):
        trig[i, 0] = np.cos(dh[i, 1])
        trig[i, 1] = np.sin(dh[i, 1])
    return Model(dh=dh, mass=mass, com=com, inertia=inertia, rotor=params[k:k + n],
                 ratio=params[k + n:k + 2 * n], viscous=params[k + 2 * n:k + 3 * n],
                 coulomb=params[k + 3 * n:k + 4 * n], gravity=params[k + 4 * n:k + 4 * n + 3],
                 trig=trig)


@kernel
def cholesky_into(a, m, low):
    """L L^T = a[:m, :m] (symmetric positive definite) into low's lower triangle (low may be
    a itself: each entry is read before it is written). ValueError when not positive
    definite. The factor of forward dynamics and of the end stops' impulse."""
    for i in range(m):
        for j in range(i + 1):
            acc = a[i, j]
            for k in range(j):
                acc -= low[i, k] * low[j, k]
            if i == j:
                if acc <= 0.0:
                    raise ValueError("inertia matrix is not positive definite")
                low[i, i] = np.sqrt(acc)
            else:
                low[i, j] = acc / low[j, j]


@njit(cache=True)
def forward_dynamics_into(model, q, qd, tau, wrench, data, out):
    """qdd = B^-1 (tau - N) by Cholesky into ``out`` (n,) rad/s^2 (paper eq. 32), from the
    ``unpack``-ed model with the scratch ``data`` of ``make_data``: no allocation. Raises
    ValueError if B is not positive definite."""
    n = q.shape[0]
    _link_rotations_trig(model.dh, model.trig, q, data.rot, data.pos)
    _frames_into(data.rot, data.pos, data.poses)
    # R(0, n) is the flange frame's rotation, the same product _tip_wrench forms
    _wrench_in_frame(data.poses[n], wrench, data.tip_force, data.tip_moment)
    bias, b, low = data.bias, data.inertia_matrix, data.cholesky
    y, rhs = data.half_solve, data.net_torque
    _rnea_friction(model, data, qd, data.zeros, bias)
    _inertia_into(model, data.poses, b, data.momentum, data.angular, data.world_inertia,
                  data.rotated, data.rotor_axis)
    for i in range(n):
        rhs[i] = tau[i] - bias[i]
    # Cholesky B = L L^T, then two triangular solves
    cholesky_into(b, n, low)
    for i in range(n):
        acc = rhs[i]
        for k in range(i):
            acc -= low[i, k] * y[k]
        y[i] = acc / low[i, i]
    for i in range(n - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, n):
            acc -= low[k, i] * out[k]
        out[i] = acc / low[i, i]


@njit(cache=True)
def inverse_dynamics_into(model, q, qd, qdd, wrench, data, out):
    """tau = B qdd + C qd + Fv qd + Fs sgn(qd) + G + J^T F_e into ``out`` (n,) N m
    (paper eq. 30), from the ``unpack``-ed model with the scratch ``data`` of ``make_data``:
    no allocation."""
    _link_rotations_trig(model.dh, model.trig, q, data.rot, data.pos)
    _tip_wrench_into(data.rot, wrench, data.tip_force, data.tip_moment, data.flange_rotation,
                     data.rotation_step)
    _rnea_friction(model, data, qd, qdd, out)
