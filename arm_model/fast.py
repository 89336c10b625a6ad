"""Fast path for the control loop: recursive Newton-Euler, compiled with numba.

Same physics as ``arm_model.lagrange`` (tests hold the two to 1e-10), computed
by the O(n) recursion in link frames (Siciliano et al. sec. 7.5), extended with
the geared rotors of sec. 7.3: rotor i sits on link i-1 at O(i-1), spins at
w(i-1) + k_r qd_i z(i-1) and has axial inertia I_m only. Its rate of angular
momentum is a pure moment on link i-1, and joint i carries k_r I_m times its
axial acceleration through the gear. Motor stator masses are lumped into the
link that carries them (``lumped_links``).

The inertia matrix is assembled from the bodies' Jacobians (eq. 18, the rotors
as rank-one terms), and forward dynamics solves B qdd = tau - N by Cholesky.

The constant model is one flat vector (``pack``), built once by ``arm_model.Robot``:
dh (n, 4) [a, alpha, d, offset]; mass (n,) kg; com (n, 3) m in frame i;
inertia (n, 3, 3) kg m^2 about com, frame-i axes; rotor (n,) kg m^2; ratio (n,);
viscous (n,) N m s/rad; coulomb (n,) N m; gravity (3,) m/s^2 base frame.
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
def _workspace(n):
    """Scratch arrays of one recursion (the per-call "data" of the Model/Data split),
    carved from one buffer because each allocation costs more than the arithmetic."""
    buffer = np.zeros(3 * (n + 1) * 3 + 3 * n + n + 3 * n + 27)
    k = 3 * (n + 1)
    w = buffer[0:k].reshape((n + 1, 3))
    wd = buffer[k:2 * k].reshape((n + 1, 3))
    acc = buffer[2 * k:3 * k].reshape((n + 1, 3))
    k0 = 3 * k
    ac = buffer[k0:k0 + 3 * n].reshape((n, 3))
    spin_rate = buffer[k0 + 3 * n:k0 + 4 * n]
    rotor_moment = buffer[k0 + 4 * n:k0 + 7 * n].reshape((n, 3))
    vectors = buffer[k0 + 7 * n:k0 + 7 * n + 27].reshape((9, 3))
    return w, wd, acc, ac, spin_rate, rotor_moment, vectors


@njit(cache=True)
def _rnea(dh, mass, com, inertia, rotor, ratio, rot, pos, qd, qdd, base_accel, tip_force,
          tip_moment, tau, work):
    """Newton-Euler recursion given precomputed rotations.

    base_accel: (3,) acceleration of the base origin, base frame (= -g for gravity).
    tip_force, tip_moment: (3,) wrench the flange exerts on the environment,
    moment about the flange origin, in the flange frame. Writes tau (n,).
    """
    n = qd.shape[0]
    w, wd, acc, ac, spin_rate, rotor_moment, vectors = work
    w[0, :] = 0.0
    wd[0, :] = 0.0
    acc[0, :] = base_accel
    tmp, tmp2, v, vd = vectors[0], vectors[1], vectors[2], vectors[3]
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

    f_next, n_next, force, moment, arm = vectors[4], vectors[5], vectors[6], vectors[7], vectors[8]
    f_next[:] = tip_force
    n_next[:] = tip_moment
    iw = tmp2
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
    _tip_wrench_into(rot, wrench, tip_force, tip_moment, np.empty((3, 3)), np.empty((3, 3)))


@njit(cache=True)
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
        total[:, :] = step
    for r in range(3):
        tip_force[r] = total[0, r] * wrench[0] + total[1, r] * wrench[1] + total[2, r] * wrench[2]
        tip_moment[r] = total[0, r] * wrench[3] + total[1, r] * wrench[4] + total[2, r] * wrench[5]


def pack(dh, mass, com, inertia, rotor, ratio, viscous, coulomb, gravity) -> np.ndarray:
    """All constant model arrays in one flat vector: one argument to each compiled call,
    because numba's dispatch cost grows with the number of arguments."""
    return np.concatenate([np.ravel(x) for x in (dh, mass, com, inertia, rotor, ratio, viscous,
                                                 coulomb, gravity)]).astype(float)


@njit(cache=True)
def _unpack(params, n):
    k = 0
    dh = params[k:k + 4 * n].reshape((n, 4))
    k += 4 * n
    mass = params[k:k + n]
    k += n
    com = params[k:k + 3 * n].reshape((n, 3))
    k += 3 * n
    inertia = params[k:k + 9 * n].reshape((n, 3, 3))
    k += 9 * n
    rotor = params[k:k + n]
    ratio = params[k + n:k + 2 * n]
    viscous = params[k + 2 * n:k + 3 * n]
    coulomb = params[k + 3 * n:k + 4 * n]
    gravity = params[k + 4 * n:k + 4 * n + 3]
    return dh, mass, com, inertia, rotor, ratio, viscous, coulomb, gravity


@njit(cache=True)
def _bias(params, q, qd, wrench, rot, pos, work, out):
    """N(q, qd) = C qd + Fv qd + Fs sgn(qd) + G + J^T F_e into ``out``."""
    n = q.shape[0]
    _bias_into(params, q, qd, wrench, rot, pos, work, out, np.empty(3), np.empty(3),
               np.empty((3, 3)), np.empty((3, 3)), np.zeros(n), np.empty(3))


@njit(cache=True)
def _bias_into(params, q, qd, wrench, rot, pos, work, out, tip_force, tip_moment, total, step,
               zeros, base_accel):
    """``_bias`` with its scratch given: tip_force, tip_moment, base_accel (3,), total,
    step (3, 3), zeros (n,) (must hold zeros: the qdd of the bias)."""
    n = q.shape[0]
    dh, mass, com, inertia, rotor, ratio, viscous, coulomb, gravity = _unpack(params, n)
    _tip_wrench_into(rot, wrench, tip_force, tip_moment, total, step)
    for r in range(3):
        base_accel[r] = -gravity[r]
    _rnea(dh, mass, com, inertia, rotor, ratio, rot, pos, qd, zeros, base_accel, tip_force,
          tip_moment, out, work)
    for i in range(n):
        out[i] += viscous[i] * qd[i] + coulomb[i] * np.sign(qd[i])


@njit(cache=True)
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


@njit(cache=True)
def _inertia_from_frames(params, poses, out):
    """B(q) = sum over lumped links of m Jp^T Jp + Jo^T (R I R^T) Jo, plus for each rotor
    I_m u u^T with u_j = z_k . z_j (j < k) and u_k = k_r (eq. 18 with axial rotors)."""
    n = out.shape[0]
    _inertia_into(params, poses, out, np.empty((3, n)), np.empty((3, n)), np.empty(3),
                  np.empty((3, 3)), np.empty((3, 3)), np.empty(n))


@njit(cache=True)
def _inertia_into(params, poses, out, jp, jo, centre, world, tmp, u):
    """``_inertia_from_frames`` with its scratch given: jp, jo (3, n), centre (3,),
    world, tmp (3, 3), u (n,)."""
    n = out.shape[0]
    _, mass, com, inertia, rotor, ratio, _, _, _ = _unpack(params, n)
    out[:, :] = 0.0
    for i in range(n):
        pose = poses[i + 1]
        for r in range(3):
            centre[r] = pose[r, 3] + pose[r, 0] * com[i, 0] + pose[r, 1] * com[i, 1] \
                + pose[r, 2] * com[i, 2]
        for r in range(3):  # R I R^T
            for c in range(3):
                tmp[r, c] = pose[r, 0] * inertia[i, 0, c] + pose[r, 1] * inertia[i, 1, c] \
                    + pose[r, 2] * inertia[i, 2, c]
        for r in range(3):
            for c in range(3):
                world[r, c] = tmp[r, 0] * pose[c, 0] + tmp[r, 1] * pose[c, 1] + tmp[r, 2] * pose[c, 2]
        _point_jacobian(poses, i + 1, centre, jp)
        for j in range(i + 1):
            jo[:, j] = poses[j, :3, 2]
        m = mass[i]
        for a in range(i + 1):
            iw0 = world[0, 0] * jo[0, a] + world[0, 1] * jo[1, a] + world[0, 2] * jo[2, a]
            iw1 = world[1, 0] * jo[0, a] + world[1, 1] * jo[1, a] + world[1, 2] * jo[2, a]
            iw2 = world[2, 0] * jo[0, a] + world[2, 1] * jo[1, a] + world[2, 2] * jo[2, a]
            for b in range(a + 1):
                value = m * (jp[0, a] * jp[0, b] + jp[1, a] * jp[1, b] + jp[2, a] * jp[2, b]) \
                    + iw0 * jo[0, b] + iw1 * jo[1, b] + iw2 * jo[2, b]
                out[a, b] += value
    for k in range(n):  # rotor k spins about z of frame k (its carrier, link k-1)
        axis = poses[k, :3, 2]
        for j in range(k):
            u[j] = axis[0] * poses[j, 0, 2] + axis[1] * poses[j, 1, 2] + axis[2] * poses[j, 2, 2]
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
    inverse_dynamics_into(params, q, qd, qdd, wrench, make_data(n), tau)
    return tau


@njit(cache=True)
def inertia_matrix(params, q):
    """B(q), (n, n) kg m^2."""
    n = q.shape[0]
    out = np.empty((n, n))
    _inertia_from_frames(params, frames(params, q), out)
    return out


@njit(cache=True)
def forward_dynamics(params, q, qd, tau, wrench):
    """qdd = B^-1 (tau - N) by Cholesky, (n,) rad/s^2 (paper eq. 32)."""
    n = q.shape[0]
    out = np.empty(n)
    forward_dynamics_into(params, q, qd, tau, wrench, make_data(n), out)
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


@njit(cache=True)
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
    """Compiled twin of ``kinematics.solve_wrist_position`` (same damped Newton-Raphson).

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
    """dB/dq, (n, n, n): [k, i, j] = d b_ij / d q_k, from the same Jacobian form as
    ``_inertia_from_frames`` (compiled twin of ``lagrange.inertia_derivative``).

    Joint k+1 turns everything carried by frames > k about z_k through O_k: axes get
    z_k x axis, points z_k x (p - O_k), world inertias S W - W S.
    """
    n = q.shape[0]
    _, mass, com, inertia, rotor, ratio, _, _, _ = _unpack(params, n)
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
# Allocation-free forward and inverse dynamics: the Model/Data split of Pinocchio. ``params``
# is the model (constant, shared); ``make_data(n)`` the data (every scratch array of one call,
# made once and reused). The arithmetic is that of the allocating functions above, which call
# these, so both give the same bits.


@njit(cache=True)
def make_data(n):
    """Scratch of ``forward_dynamics_into`` / ``inverse_dynamics_into`` for an n-joint model:
    a tuple of arrays carved from one buffer (one allocation)."""
    sizes = (9 * n, 3 * n, 16 * (n + 1), 3, 3, 3, 9, 9, n, n, n * n, n * n, n, n, 3 * n,
             3 * n, 3, 9, 9, n)
    total = 0
    for size in sizes:
        total += size
    buffer = np.zeros(total)
    views = []
    k = 0
    for size in sizes:
        views.append(buffer[k:k + size])
        k += size
    rot = views[0].reshape((n, 3, 3))
    pos = views[1].reshape((n, 3))
    poses = views[2].reshape((n + 1, 4, 4))
    tip_force, tip_moment, base_accel = views[3], views[4], views[5]
    total3, step3 = views[6].reshape((3, 3)), views[7].reshape((3, 3))
    zeros, bias = views[8], views[9]
    b, low = views[10].reshape((n, n)), views[11].reshape((n, n))
    y, rhs = views[12], views[13]
    jp, jo = views[14].reshape((3, n)), views[15].reshape((3, n))
    centre, world, tmp = views[16], views[17].reshape((3, 3)), views[18].reshape((3, 3))
    u = views[19]
    return (rot, pos, poses, _workspace(n), tip_force, tip_moment, base_accel, total3, step3,
            zeros, bias, b, low, y, rhs, jp, jo, centre, world, tmp, u)


@njit(cache=True)
def forward_dynamics_into(params, q, qd, tau, wrench, data, out):
    """qdd = B^-1 (tau - N) by Cholesky into ``out`` (n,) rad/s^2 (paper eq. 32), with the
    scratch ``data`` of ``make_data``: no allocation. Raises ValueError if B is not positive
    definite."""
    n = q.shape[0]
    (rot, pos, poses, work, tip_force, tip_moment, base_accel, total3, step3, zeros, bias, b,
     low, y, rhs, jp, jo, centre, world, tmp, u) = data
    _link_rotations(params[:4 * n].reshape((n, 4)), q, rot, pos)
    _bias_into(params, q, qd, wrench, rot, pos, work, bias, tip_force, tip_moment, total3, step3,
               zeros, base_accel)
    _frames_into(rot, pos, poses)
    _inertia_into(params, poses, b, jp, jo, centre, world, tmp, u)
    for i in range(n):
        rhs[i] = tau[i] - bias[i]
    # Cholesky B = L L^T, then two triangular solves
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
def inverse_dynamics_into(params, q, qd, qdd, wrench, data, out):
    """tau = B qdd + C qd + Fv qd + Fs sgn(qd) + G + J^T F_e into ``out`` (n,) N m
    (paper eq. 30), with the scratch ``data`` of ``make_data``: no allocation."""
    n = q.shape[0]
    dh, mass, com, inertia, rotor, ratio, viscous, coulomb, gravity = _unpack(params, n)
    rot, pos, work, tip_force, tip_moment, base_accel = (data[0], data[1], data[3], data[4],
                                                         data[5], data[6])
    total3, step3 = data[7], data[8]
    _link_rotations(params[:4 * n].reshape((n, 4)), q, rot, pos)
    _tip_wrench_into(rot, wrench, tip_force, tip_moment, total3, step3)
    for r in range(3):
        base_accel[r] = -gravity[r]
    _rnea(dh, mass, com, inertia, rotor, ratio, rot, pos, qd, qdd, base_accel, tip_force,
          tip_moment, out, work)
    for i in range(n):
        out[i] += viscous[i] * qd[i] + coulomb[i] * np.sign(qd[i])
