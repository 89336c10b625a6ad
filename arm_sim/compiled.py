"""The closed loop compiled whole: plant and controller stepped in one numba function.

``run_loop`` does what ``arm_loop.run``'s Python loop (the readable reference) does, step
for step and with the same arithmetic: the controller's law (CTC eq. 42 or PD+G eq. 44, with
or without G, saturated at the controller model's effort limits), the plant's period (the
command saturated at the plant's limits plus the disturbance d(t_k), held over the period
with the flange wrench F_e(t_k); RK4 in ``substeps`` sub-steps, or the law re-evaluated at
every stage for ``continuous`` hold), one-period command delay, and the plant's divergence
checks with the same PlantDivergence. Nothing is allocated per step: the forward and inverse
dynamics run in ``arm_model.fast``'s preallocated data (``make_data``).

What is not a pure function of the step index is prepared in Python before the loop: the
times t_k (integer nanoseconds, as every node reads them) and the disturbance sequence
(``Disturbance.torques``: the very draws of its seeded generator). ROS-free.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from arm_model import fast, jitcache
from arm_sim.plant import PlantDivergence, seconds, step_time_ns

CTC, PDG = 0, 1
_OK, _NOT_FINITE, _TOO_FAST, _BAD_COMMAND = 0, 1, 2, 3


def step_times(count: int, rate_hz: float) -> np.ndarray:
    """t_k = seconds(step_time_ns(k, rate_hz)) for k = 0..count-1, (count,) s, vectorised:
    k * 1e9 / rate_hz is exact in float64 as the Python ints are below 2^53."""
    k = np.arange(count, dtype=np.int64)
    nanoseconds = np.rint(k.astype(float) * 1e9 / rate_hz).astype(np.int64)
    whole, rest = np.divmod(nanoseconds, 1_000_000_000)
    return whole.astype(float) + rest.astype(float) / 1e9


@fast.kernel
def _clip(x, limit):
    if x > limit:
        return limit
    if x < -limit:
        return -limit
    return x


@fast.kernel
def _sample(times, positions, table, t, q_d, qd_d, qdd_d):
    """JointTrajectory.sample at t s from its start into q_d, qd_d, qdd_d (n,)."""
    m = times.shape[0]
    n = positions.shape[1]
    if t < times[0] or m == 1 or t >= times[m - 1]:
        index = 0 if (t < times[0] or m == 1) else m - 1
        for j in range(n):
            q_d[j] = positions[index, j]
            qd_d[j] = 0.0
            qdd_d[j] = 0.0
        return
    low, high = 0, m - 1  # the last knot <= t (searchsorted right, minus one)
    while high - low > 1:
        middle = (low + high) // 2
        if times[middle] <= t:
            low = middle
        else:
            high = middle
    k = min(low, m - 2)
    s = t - times[k]
    s2 = s * s
    p1, p2, p3, p4, p5 = s, s2, s2 * s, s2 * s2, s2 * s2 * s
    for j in range(3 * n):
        value = (table[k, 0, j] + p1 * table[k, 1, j] + p2 * table[k, 2, j]
                 + p3 * table[k, 3, j] + p4 * table[k, 4, j] + p5 * table[k, 5, j])
        if j < n:
            q_d[j] = value
        elif j < 2 * n:
            qd_d[j - n] = value
        else:
            qdd_d[j - 2 * n] = value


@fast.kernel
def _wrench_at(t, wrench, start, stop, out):
    """FlangeWrench.at(t) into out (6,)."""
    on = not (t < start or (stop != 0.0 and t >= stop))
    for r in range(6):
        out[r] = wrench[r] if on else 0.0


@njit(cache=True)
def _control(model, law, gravity, kp, kv, limits, traj, hold_q, known, wrench, t, q, qd,
             q_d, qd_d, qdd_d, scratch, data, tau):
    """Controller.update(t, q, qd): the saturated command into tau, the reference into
    q_d, qd_d, qdd_d. traj = (has trajectory, times, positions, table, start)."""
    n = q.shape[0]
    has_trajectory, times, positions, table, start = traj
    if has_trajectory:
        _sample(times, positions, table, t - start, q_d, qd_d, qdd_d)
    else:
        for j in range(n):
            q_d[j] = hold_q[j]
            qd_d[j] = 0.0
            qdd_d[j] = 0.0
    v, zeros, w = scratch
    if law == CTC:
        if known:
            _wrench_at(t, wrench[0], wrench[1], wrench[2], w)
        else:
            w[:] = 0.0
        for j in range(n):
            v[j] = qdd_d[j] + kv[j] * (qd_d[j] - qd[j]) + kp[j] * (q_d[j] - q[j])
        fast.inverse_dynamics_into(model, q, qd, v, w, data, tau)
    else:
        if gravity:
            w[:] = 0.0
            fast.inverse_dynamics_into(model, q, zeros, zeros, w, data, v)
        for j in range(n):
            tau[j] = kp[j] * (q_d[j] - q[j]) + kv[j] * (qd_d[j] - qd[j])
            if gravity:
                tau[j] = tau[j] + v[j]
    for j in range(n):
        tau[j] = _clip(tau[j], limits[j])


@njit(cache=True)
def _rk4_zoh(model, q, qd, tau, wrench, h, substeps, data, stages, q_out, qd_out):
    """arm_sim.integrate._rk4 without allocation, into q_out, qd_out."""
    half = 0.5 * h
    sixth = h / 6.0
    a1, a2, a3, a4, v2, v3, v4, x = stages
    n = q.shape[0]
    q_out[:] = q
    qd_out[:] = qd
    for _ in range(substeps):
        fast.forward_dynamics_into(model, q_out, qd_out, tau, wrench, data, a1)
        for j in range(n):
            v2[j] = qd_out[j] + half * a1[j]
            x[j] = q_out[j] + half * qd_out[j]
        fast.forward_dynamics_into(model, x, v2, tau, wrench, data, a2)
        for j in range(n):
            v3[j] = qd_out[j] + half * a2[j]
            x[j] = q_out[j] + half * v2[j]
        fast.forward_dynamics_into(model, x, v3, tau, wrench, data, a3)
        for j in range(n):
            v4[j] = qd_out[j] + h * a3[j]
            x[j] = q_out[j] + h * v3[j]
        fast.forward_dynamics_into(model, x, v4, tau, wrench, data, a4)
        for j in range(n):
            q_out[j] = q_out[j] + sixth * (qd_out[j] + 2.0 * (v2[j] + v3[j]) + v4[j])
            qd_out[j] = qd_out[j] + sixth * (a1[j] + 2.0 * (a2[j] + a3[j]) + a4[j])


@njit(cache=True)
def _loop(plant_model, plant_limits, bound, substeps, dt, times, disturbance, disturbed,
          plant_wrench, ctl_model, law, gravity, kp, kv, ctl_limits, traj, known, told, delay,
          continuous, q, qd, rows):
    """The closed loop over len(times) - 1 steps from the state (q, qd), written into
    ``rows`` = (q, qd, tau_applied, tau_command, q_d, qd_d, qdd_d), each (K, n).

    Returns (steps done, status, joint, q value, qd value): status 0, or 1 (state not
    finite), 2 (velocity beyond bound), 3 (non-finite command) at that joint; q, qd then
    hold the state before the failed step (as the Plant leaves it).
    """
    n = q.shape[0]
    steps = times.shape[0] - 1
    out_q, out_qd, out_applied, out_command, out_q_d, out_qd_d, out_qdd_d = rows
    data = fast.make_data(n)
    ctl_data = fast.make_data(n)
    stages = (np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n),
              np.empty(n), np.empty(n))
    scratch = (np.empty(n), np.zeros(n), np.zeros(6))
    hold_q = q.copy()
    tau_command = np.empty(n)
    pending = np.zeros(n)
    applied = np.empty(n)
    tau = np.empty(n)
    w = np.empty(6)
    q_new, qd_new = np.empty(n), np.empty(n)
    ref = (np.empty(n), np.empty(n), np.empty(n))
    stage_tau = np.empty(n)
    sq, sqd = np.empty(n), np.empty(n)
    h = dt / substeps
    half = 0.5 * h
    sixth = h / 6.0
    a1, a2, a3, a4, v2, v3, v4, x = stages
    for k in range(steps):
        t = times[k]
        _control(ctl_model, law, gravity, kp, kv, ctl_limits, traj, hold_q, known, told,
                 t, q, qd, out_q_d[k], out_qd_d[k], out_qdd_d[k], scratch, ctl_data, tau_command)
        out_q[k] = q
        out_qd[k] = qd
        out_command[k] = tau_command
        if delay:
            applied[:] = pending
            pending[:] = tau_command
        else:
            applied[:] = tau_command
        _wrench_at(t, plant_wrench[0], plant_wrench[1], plant_wrench[2], w)
        if continuous:
            # torque(s, q, qd) = sat(law(s, q, qd)) + d(t_k), re-evaluated at every RK4 stage
            for j in range(n):
                tau[j] = _clip(tau_command[j], plant_limits[j]) + disturbance[k, j]
            q_new[:] = q
            qd_new[:] = qd
            for i in range(substeps):
                s = t + i * h
                for stage in range(4):
                    if stage == 0:
                        sq[:] = q_new
                        sqd[:] = qd_new
                        st = s
                    elif stage == 1:
                        for j in range(n):
                            sq[j] = q_new[j] + half * qd_new[j]
                            sqd[j] = qd_new[j] + half * a1[j]
                        st = s + half
                    elif stage == 2:
                        for j in range(n):
                            sq[j] = q_new[j] + half * v2[j]
                            sqd[j] = qd_new[j] + half * a2[j]
                        st = s + half
                    else:
                        for j in range(n):
                            sq[j] = q_new[j] + h * v3[j]
                            sqd[j] = qd_new[j] + h * a3[j]
                        # the last stage reads a piecewise-smooth reference from the left
                        st = np.nextafter(s + h, s)
                    _control(ctl_model, law, gravity, kp, kv, ctl_limits, traj, hold_q, known,
                             told, st, sq, sqd, ref[0], ref[1], ref[2], scratch,
                             ctl_data, stage_tau)
                    for j in range(n):
                        stage_tau[j] = _clip(stage_tau[j], plant_limits[j]) + disturbance[k, j]
                    a = a1 if stage == 0 else (a2 if stage == 1 else (a3 if stage == 2 else a4))
                    fast.forward_dynamics_into(plant_model, sq, sqd, stage_tau, w, data, a)
                    if stage == 1:
                        v2[:] = sqd
                    elif stage == 2:
                        v3[:] = sqd
                    elif stage == 3:
                        v4[:] = sqd
                for j in range(n):
                    q_new[j] = q_new[j] + sixth * (qd_new[j] + 2.0 * (v2[j] + v3[j]) + v4[j])
                    qd_new[j] = qd_new[j] + sixth * (a1[j] + 2.0 * (a2[j] + a3[j]) + a4[j])
        else:
            for j in range(n):
                if not np.isfinite(applied[j]):
                    return k, _BAD_COMMAND, j, applied[j], 0.0
            for j in range(n):
                tau[j] = _clip(applied[j], plant_limits[j])
                if disturbed:
                    tau[j] = tau[j] + disturbance[k, j]
            _rk4_zoh(plant_model, q, qd, tau, w, h, substeps, data, stages, q_new, qd_new)
        out_applied[k] = tau
        for j in range(n):
            if not (np.isfinite(q_new[j]) and np.isfinite(qd_new[j])):
                return k + 1, _NOT_FINITE, j, q_new[j], qd_new[j]
        for j in range(n):
            if abs(qd_new[j]) > bound[j]:
                return k + 1, _TOO_FAST, j, q_new[j], qd_new[j]
        q[:] = q_new
        qd[:] = qd_new
    return steps, _OK, 0, 0.0, 0.0


def _wrench_triple(wrench) -> tuple:
    """A FlangeWrench as the compiled loop reads it: (wrench (6,), start s, stop s)."""
    return (np.ascontiguousarray(wrench.wrench, dtype=float), float(wrench.start),
            float(wrench.stop))


def run_loop(plant, controller, steps: int, *, command_delay: int = 0, hold: str = "zoh",
             told_wrench=None):
    """``steps`` periods of ``plant`` (an arm_sim.plant.Plant, rk4, at its step 0) under
    ``controller`` (an arm_control.controller.Controller, its trajectory set), compiled.

    told_wrench: the FlangeWrench the controller's CTC is told of (None: none), which
    ``controller`` was built with (as ``run_closed_loop`` does). Returns (t (K,), rows: q, qd,
    tau_applied, tau_command, q_d, qd_d, qdd_d each (K, n), q_final (n,), qd_final (n,),
    divergence PlantDivergence | None), K the steps done. Raises ValueError for a non-finite
    command (as Plant.step does). The disturbance's generator advances by the draws the run
    used, as with the Python loop.
    """
    if plant.integrator != "rk4":
        raise ValueError(f"integrator: the compiled loop runs rk4 only, got {plant.integrator!r}")
    if plant.k != 0:
        raise ValueError(f"plant: expected a plant at step 0, got step {plant.k}")
    n = plant.robot.n
    times = step_times(steps + 1, plant.rate_hz)
    # the controller's first update (its output is step 0's, recomputed in the loop) settles
    # what it defers to the first state: the held position, a start "now" and the like
    controller.update(times[0], plant.q, plant.qd)
    disturbance = plant.disturbance
    sequence = disturbance.torques(times[:steps], advance=False)
    trajectory = controller.trajectory
    if trajectory is None:
        traj = (False, np.zeros(1), np.zeros((1, n)), np.zeros((1, 6, 3 * n)), 0.0)
    else:
        table = trajectory.segment_table
        if table.shape[0] == 0:
            table = np.zeros((1, 6, 3 * n))
        traj = (True, np.ascontiguousarray(trajectory.times),
                np.ascontiguousarray(trajectory.positions), np.ascontiguousarray(table),
                float(controller.start))
    plant_wrench = _wrench_triple(plant.wrench)
    told = _wrench_triple(told_wrench if told_wrench is not None else plant.wrench)
    rows = tuple(np.empty((steps, n)) for _ in range(7))
    q = np.array(plant.q, dtype=float)
    qd = np.array(plant.qd, dtype=float)
    done, status, joint, q_bad, qd_bad = _loop(
        fast.unpack(plant.robot.packed_model), np.asarray(plant.effort_limits, dtype=float),
        np.asarray(plant.velocity_bound, dtype=float), int(plant.substeps), float(plant.dt),
        times, sequence, disturbance.kind != "none", plant_wrench,
        fast.unpack(controller.robot.packed_model), CTC if controller.law == "ctc" else PDG,
        bool(controller.gravity), np.asarray(controller.kp, dtype=float),
        np.asarray(controller.kv, dtype=float), np.asarray(controller.effort_limits, dtype=float),
        traj, told_wrench is not None, told, int(command_delay), hold == "continuous", q, qd,
        rows)
    disturbance.torques(times[:done])  # the draws the run used, as the Python loop makes them
    names = plant.robot.joint_names
    if status == _BAD_COMMAND:
        raise ValueError(f"command[{joint}] ({names[joint]}): expected a finite torque, "
                         f"got {float(q_bad)!r}")
    divergence = None
    if status != _OK:
        t_end = seconds(step_time_ns(done, plant.rate_hz))
        if status == _NOT_FINITE:
            reason = (f"state is not finite (q = {float(q_bad)!r} rad, qd = {float(qd_bad)!r} "
                      f"rad/s)")
        else:
            reason = (f"velocity {qd_bad:.6g} rad/s exceeds the divergence bound "
                      f"{plant.velocity_bound[joint]:.6g} rad/s")
        divergence = PlantDivergence(t_end, names[joint], reason)
    return (times[:done], tuple(row[:done] for row in rows), q, qd, divergence)


@njit(cache=True)
def flange_errors(params, q, q_d):
    """Per sample, |p_d - p| (N,) m and the angle of R_d^T R (N,) rad of the flange (DH frame
    n, base frame): the compiled twin of ``arm_motion.metrics.cartesian_errors``.
    params: ``fast.pack`` of the model; q, q_d: (N, n) rad."""
    count, n = q.shape
    model = fast.unpack(params)
    rot, pos = np.empty((n, 3, 3)), np.empty((n, 3))
    actual, wanted = np.empty((n + 1, 4, 4)), np.empty((n + 1, 4, 4))
    position = np.empty(count)
    orientation = np.empty(count)
    r = np.empty((3, 3))  # R_d^T R
    for k in range(count):
        fast._link_rotations_trig(model[0], model[9], q[k], rot, pos)
        fast._frames_into(rot, pos, actual)
        fast._link_rotations_trig(model[0], model[9], q_d[k], rot, pos)
        fast._frames_into(rot, pos, wanted)
        pose, desired = actual[n], wanted[n]
        dx = desired[0, 3] - pose[0, 3]
        dy = desired[1, 3] - pose[1, 3]
        dz = desired[2, 3] - pose[2, 3]
        position[k] = np.sqrt(dx * dx + dy * dy + dz * dz)
        for i in range(3):
            for j in range(3):
                r[i, j] = (desired[0, i] * pose[0, j] + desired[1, i] * pose[1, j]
                           + desired[2, i] * pose[2, j])
        s = np.sqrt((r[2, 1] - r[1, 2]) ** 2 + (r[0, 2] - r[2, 0]) ** 2
                    + (r[1, 0] - r[0, 1]) ** 2)
        orientation[k] = np.arctan2(s, r[0, 0] + r[1, 1] + r[2, 2] - 1.0)
    return position, orientation


jitcache.track(globals(), fast)
