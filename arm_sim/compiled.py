"""The closed loop compiled whole: plant and controller stepped in one numba function.

``run_loop`` does what ``arm_loop.run``'s Python loop (the readable reference) does, step
for step and with the same arithmetic: the controller's law (CTC eq. 42 or PD+G eq. 44, with
or without G, saturated at the controller model's effort limits), the plant's period (the
command saturated at the plant's limits plus the disturbance d(t_k), held over the period
with the flange wrench F_e(t_k); RK4 in ``substeps`` sub-steps, or the law re-evaluated at
every stage for ``continuous`` hold), the end stops (``arm_sim.stops``, the same kernel the
Plant calls), one-period command delay, and the plant's divergence checks with the same
PlantDivergence, after which the run ends or the plant freezes (``on_divergence``) as the
stepping policy says. Nothing is allocated per step: the forward and inverse dynamics run in
``arm_model.fast``'s preallocated data (``make_data``).

What is not a pure function of the step index is prepared in Python before the loop: the
times t_k (integer nanoseconds, as every node reads them) and the disturbance sequence
(``Disturbance.torques``: the very draws of its seeded generator). ROS-free.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from arm_model import fast, jitcache
from arm_sim import stops
from arm_sim.plant import PlantDivergence, seconds, step_time_ns

CTC, PDG = 0, 1
_OK, _NOT_FINITE, _TOO_FAST, _BAD_COMMAND = 0, 1, 2, 3


# What the loop takes and returns, as named tuples: numba compiles them as plain tuples.
class Trajectory(NamedTuple):
    """The controller's JointTrajectory as ``_sample`` reads it."""
    present: bool          # False: no trajectory, hold the first position
    times: np.ndarray      # (m,) s from the trajectory's time zero, the knots
    positions: np.ndarray  # (m, n) rad at the knots
    table: np.ndarray      # (max(m - 1, 1), 6, 3n) per segment, the coefficients of s^0..s^5
    #                        of q (rad), qd (rad/s), qdd (rad/s^2), s = t - times[segment]
    start: float           # s, sim time of the trajectory's time zero


class Wrench(NamedTuple):
    """A FlangeWrench: ``wrench`` from ``start`` until ``stop``."""
    wrench: np.ndarray  # (6,) N, N m, base frame, exerted by the flange on the environment
    start: float        # s
    stop: float         # s; 0: never


class CompiledPlant(NamedTuple):
    """The Plant as the loop steps it."""
    model: fast.Model
    limits: np.ndarray       # (n,) N m, the effort limits the command is saturated at
    bound: np.ndarray        # (n,) rad/s, |qd| beyond it is a divergence
    lower: np.ndarray        # (n,) rad, the lower end stops (-inf: none)
    upper: np.ndarray        # (n,) rad, the upper end stops (inf: none)
    freeze: bool             # a refused step stops the arm where it is (on_divergence freeze),
    #                          else the run ends there
    substeps: int            # RK4 steps per period
    dt: float                # s, the period
    disturbance: np.ndarray  # (steps, n) N m, d(t_k)
    disturbed: bool          # False: disturbance kind "none" (its zero rows are not added)
    wrench: Wrench


class CompiledController(NamedTuple):
    """The Controller as the loop updates it."""
    model: fast.Model      # the controller's model (it may differ from the plant's)
    law: int               # CTC or PDG
    gravity: bool          # PD+G adds G(q)
    kp: np.ndarray         # (n,) 1/s^2 for CTC's acceleration, N m/rad for PD+G
    kv: np.ndarray         # (n,) 1/s for CTC, N m s/rad for PD+G
    limits: np.ndarray     # (n,) N m, the controller model's effort limits
    trajectory: Trajectory
    knows_wrench: bool     # CTC's N includes a flange wrench, the told one
    told: "Wrench"         # the wrench CTC is told of (its own, not necessarily the plant's)


class Rows(NamedTuple):
    """The loop's record, each (steps, n), row k at t_k."""
    q: np.ndarray            # rad, the state the controller read
    qd: np.ndarray           # rad/s
    tau_applied: np.ndarray  # N m, saturated at the plant's limits, disturbance added
    tau_command: np.ndarray  # N m, the controller's output
    q_d: np.ndarray          # rad, the reference
    qd_d: np.ndarray         # rad/s
    qdd_d: np.ndarray        # rad/s^2


class Outcome(NamedTuple):
    """How ``_loop`` ended, and its first refused step."""
    steps: int      # periods done
    status: int     # _OK, _NOT_FINITE, _TOO_FAST (the first refused step) or _BAD_COMMAND
    joint: int      # the joint at fault (0 when _OK)
    q: float        # rad, its position after the refused step; N m, the command (_BAD_COMMAND)
    qd: float       # rad/s, its velocity after the refused step
    refused: int    # the step index k + 1 at the end of the first refused step (0: none)
    frozen: int     # the refused periods (freeze: the arm stopped where it was)


class Stages(NamedTuple):
    """RK4's stages, each (n,): accelerations a1..a4 rad/s^2, velocities v2..v4 rad/s and a
    stage's position x rad."""
    a1: np.ndarray
    a2: np.ndarray
    a3: np.ndarray
    a4: np.ndarray
    v2: np.ndarray
    v3: np.ndarray
    v4: np.ndarray
    x: np.ndarray


class ControlScratch(NamedTuple):
    """Scratch of ``_control``."""
    v: np.ndarray       # (n,) rad/s^2, CTC's commanded acceleration; N m, PD+G's G(q)
    zeros: np.ndarray   # (n,) must hold zeros: qd and qdd of G(q)
    wrench: np.ndarray  # (6,) N, N m, the wrench the law compensates, base frame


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
def _control(controller, hold_q, t, q, qd, q_d, qd_d, qdd_d, scratch, data, tau):
    """Controller.update(t, q, qd): the saturated command into tau, the reference into
    q_d, qd_d, qdd_d (n,); ``wrench`` the plant's (a Wrench), ``data`` the fast.Data of the
    controller's model."""
    n = q.shape[0]
    model, kp, kv, limits = controller.model, controller.kp, controller.kv, controller.limits
    trajectory = controller.trajectory
    if trajectory.present:
        _sample(trajectory.times, trajectory.positions, trajectory.table,
                t - trajectory.start, q_d, qd_d, qdd_d)
    else:
        for j in range(n):
            q_d[j] = hold_q[j]
            qd_d[j] = 0.0
            qdd_d[j] = 0.0
    v, zeros, w = scratch.v, scratch.zeros, scratch.wrench
    if controller.law == CTC:
        if controller.knows_wrench:
            told = controller.told
            _wrench_at(t, told.wrench, told.start, told.stop, w)
        else:
            w[:] = 0.0
        for j in range(n):
            v[j] = qdd_d[j] + kv[j] * (qd_d[j] - qd[j]) + kp[j] * (q_d[j] - q[j])
        fast.inverse_dynamics_into(model, q, qd, v, w, data, tau)
    else:
        gravity = controller.gravity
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
    """arm_sim.integrate._rk4 without allocation, into q_out, qd_out; ``stages`` its Stages."""
    half = 0.5 * h
    sixth = h / 6.0
    a1, a2, a3, a4 = stages.a1, stages.a2, stages.a3, stages.a4
    v2, v3, v4, x = stages.v2, stages.v3, stages.v4, stages.x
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
def _loop(plant, controller, delay, continuous, times, q, qd, rows):
    """The closed loop of a CompiledPlant and a CompiledController over len(times) - 1 steps
    (times (K + 1,) s) from the state (q, qd) (n,), written into ``rows`` (Rows, each
    (K, n)); ``delay`` 1 applies each command one period late, ``continuous`` re-evaluates
    the law at every RK4 stage.

    Returns the fields of an Outcome as a plain tuple (boxing a named tuple runs Python code,
    where a pending Ctrl-C raised inside numba's boxing and crashed the process); q, qd then
    hold the state the Plant would be left in (a refused step is not taken; with ``freeze`` it
    leaves the arm at rest where it was).
    """
    n = q.shape[0]
    steps = times.shape[0] - 1
    plant_model, plant_limits, bound = plant.model, plant.limits, plant.bound
    substeps, disturbance, disturbed = plant.substeps, plant.disturbance, plant.disturbed
    plant_wrench = plant.wrench
    lower, upper, freeze = plant.lower, plant.upper, plant.freeze
    out_q, out_qd, out_applied, out_command = rows.q, rows.qd, rows.tau_applied, rows.tau_command
    out_q_d, out_qd_d, out_qdd_d = rows.q_d, rows.qd_d, rows.qdd_d
    data = fast.make_data(n)
    ctl_data = fast.make_data(n)
    stages = Stages(np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n),
                    np.empty(n), np.empty(n), np.empty(n))
    scratch = ControlScratch(np.empty(n), np.zeros(n), np.zeros(6))
    hold_q = q.copy()
    tau_command = np.empty(n)
    pending = np.zeros(n)
    applied = np.empty(n)
    tau = np.empty(n)
    w = np.empty(6)
    q_new, qd_new = np.empty(n), np.empty(n)
    stop_scratch = stops.make_scratch(n)
    hit = np.zeros(n, dtype=np.int8)
    status, joint, bad_q, bad_qd, refused, frozen = _OK, 0, 0.0, 0.0, 0, 0
    # a stage's reference: the record keeps the step's only
    stage_q_d, stage_qd_d, stage_qdd_d = np.empty(n), np.empty(n), np.empty(n)
    stage_tau = np.empty(n)
    sq, sqd = np.empty(n), np.empty(n)
    h = plant.dt / substeps
    half = 0.5 * h
    sixth = h / 6.0
    a1, a2, a3, a4 = stages.a1, stages.a2, stages.a3, stages.a4
    v2, v3, v4 = stages.v2, stages.v3, stages.v4
    for k in range(steps):
        t = times[k]
        _control(controller, hold_q, t, q, qd, out_q_d[k], out_qd_d[k], out_qdd_d[k], scratch,
                 ctl_data, tau_command)
        out_q[k] = q
        out_qd[k] = qd
        out_command[k] = tau_command
        if delay:
            applied[:] = pending
            pending[:] = tau_command
        else:
            applied[:] = tau_command
        _wrench_at(t, plant_wrench.wrench, plant_wrench.start, plant_wrench.stop, w)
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
                    _control(controller, hold_q, st, sq, sqd, stage_q_d, stage_qd_d,
                             stage_qdd_d, scratch, ctl_data, stage_tau)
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
                    return (k, _BAD_COMMAND, j, applied[j], 0.0, 0, frozen)
            for j in range(n):
                tau[j] = _clip(applied[j], plant_limits[j])
                if disturbed:
                    tau[j] = tau[j] + disturbance[k, j]
            _rk4_zoh(plant_model, q, qd, tau, w, h, substeps, data, stages, q_new, qd_new)
        out_applied[k] = tau
        fault, at = _OK, 0
        for j in range(n):
            if not (np.isfinite(q_new[j]) and np.isfinite(qd_new[j])):
                fault, at = _NOT_FINITE, j
                break
        if fault == _OK:
            for j in range(n):
                if q_new[j] > upper[j] or q_new[j] < lower[j]:
                    stops.end_stops_into(plant_model, lower, upper, q_new, qd_new, data,
                                         stop_scratch, hit)
                    break
            for j in range(n):
                if abs(qd_new[j]) > bound[j]:
                    fault, at = _TOO_FAST, j
                    break
        if fault != _OK:
            if refused == 0:
                status, joint, bad_q, bad_qd, refused = fault, at, q_new[at], qd_new[at], k + 1
            if not freeze:
                return (k + 1, status, joint, bad_q, bad_qd, refused, frozen)
            frozen += 1
            out_applied[k] = 0.0  # a frozen period applies nothing, and leaves the arm at rest
            qd[:] = 0.0
            continue
        q[:] = q_new
        qd[:] = qd_new
    return (steps, status, joint, bad_q, bad_qd, refused, frozen)


def _wrench(wrench) -> "Wrench":
    """A FlangeWrench as the compiled loop reads it."""
    return Wrench(np.ascontiguousarray(wrench.wrench, dtype=float), float(wrench.start),
                  float(wrench.stop))


def run_loop(plant, controller, steps: int, *, command_delay: int = 0, hold: str = "zoh",
             told_wrench=None, freeze: bool = False):
    """``steps`` periods of ``plant`` (an arm_sim.plant.Plant, rk4, at its step 0) under
    ``controller`` (an arm_control.controller.Controller, its trajectory set), compiled.

    told_wrench: the FlangeWrench the controller's CTC is told of (None: none), which
    ``controller`` was built with (as ``run_closed_loop`` does). freeze: a step the plant
    refuses stops the arm where it is (at rest) and the run goes on (``on_divergence:
    freeze``), else the run ends there. Returns (t (K,), rows: q, qd, tau_applied,
    tau_command, q_d, qd_d, qdd_d each (K, n), q_final (n,), qd_final (n,), divergence: the
    first refused step's PlantDivergence or None, frozen: the refused periods), K the steps
    done. Raises ValueError for a
    non-finite command (as Plant.step does). The disturbance's generator advances by the draws
    the run used, as with the Python loop.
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
        traj = Trajectory(False, np.zeros(1), np.zeros((1, n)), np.zeros((1, 6, 3 * n)), 0.0)
    else:
        table = trajectory.segment_table
        if table.shape[0] == 0:
            table = np.zeros((1, 6, 3 * n))
        traj = Trajectory(True, np.ascontiguousarray(trajectory.times),
                          np.ascontiguousarray(trajectory.positions),
                          np.ascontiguousarray(table), float(controller.start))
    compiled_plant = CompiledPlant(
        model=fast.unpack(plant.robot.packed_model),
        limits=np.asarray(plant.effort_limits, dtype=float),
        bound=np.asarray(plant.velocity_bound, dtype=float),
        lower=np.asarray(plant.position_lower, dtype=float),
        upper=np.asarray(plant.position_upper, dtype=float), freeze=bool(freeze),
        substeps=int(plant.substeps),
        dt=float(plant.dt), disturbance=sequence, disturbed=disturbance.kind != "none",
        wrench=_wrench(plant.wrench))
    compiled_controller = CompiledController(
        model=fast.unpack(controller.robot.packed_model),
        law=CTC if controller.law == "ctc" else PDG, gravity=bool(controller.gravity),
        kp=np.asarray(controller.kp, dtype=float), kv=np.asarray(controller.kv, dtype=float),
        limits=np.asarray(controller.effort_limits, dtype=float), trajectory=traj,
        knows_wrench=told_wrench is not None,
        told=_wrench(told_wrench if told_wrench is not None else plant.wrench))
    rows = Rows(*(np.empty((steps, n)) for _ in Rows._fields))
    q = np.array(plant.q, dtype=float)
    qd = np.array(plant.qd, dtype=float)
    outcome = Outcome(*_loop(compiled_plant, compiled_controller, int(command_delay),
                             hold == "continuous", times, q, qd, rows))
    done, status, joint = outcome.steps, outcome.status, outcome.joint
    disturbance.torques(times[:done])  # the draws the run used, as the Python loop makes them
    names = plant.robot.joint_names
    if status == _BAD_COMMAND:
        raise ValueError(f"command[{joint}] ({names[joint]}): expected a finite torque, "
                         f"got {float(outcome.q)!r}")
    divergence = None
    if status != _OK:
        t_end = seconds(step_time_ns(outcome.refused, plant.rate_hz))
        if status == _NOT_FINITE:
            reason = (f"state is not finite (q = {float(outcome.q)!r} rad, "
                      f"qd = {float(outcome.qd)!r} rad/s)")
        else:
            reason = (f"velocity {outcome.qd:.6g} rad/s exceeds the divergence bound "
                      f"{plant.velocity_bound[joint]:.6g} rad/s")
        divergence = PlantDivergence(t_end, names[joint], reason)
    return (times[:done], Rows(*(row[:done] for row in rows)), q, qd, divergence,
            int(outcome.frozen))


@njit(cache=True)
def flange_errors(params, q, q_d):
    """Per sample, |p_d - p| (N,) m and the angle of R_d^T R (N,) rad of the flange (DH frame
    n, base frame): the compiled twin of ``arm_report.metrics.cartesian_errors``.
    params: ``fast.pack`` of the model; q, q_d: (N, n) rad."""
    count, n = q.shape
    model = fast.unpack(params)
    rot, pos = np.empty((n, 3, 3)), np.empty((n, 3))
    actual, wanted = np.empty((n + 1, 4, 4)), np.empty((n + 1, 4, 4))
    position = np.empty(count)
    orientation = np.empty(count)
    r = np.empty((3, 3))  # R_d^T R
    for k in range(count):
        fast._link_rotations_trig(model.dh, model.trig, q[k], rot, pos)
        fast._frames_into(rot, pos, actual)
        fast._link_rotations_trig(model.dh, model.trig, q_d[k], rot, pos)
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


jitcache.track(globals(), fast, stops)
