"""The joints' end stops: a perfectly inelastic (plastic) stop at each position limit.

At the end of a step, a joint that ended beyond a limit of its description is put back at
that limit, and when it was still moving outward the stop's impulse brings it to rest. The
impulse is a torque on the stopped joints alone, as a mechanical stop exerts it: with E the
columns of the stopped joints A, the velocities jump by qd+ = qd - B^-1 E lambda, lambda such
that qd+_A = 0, that is (B^-1)_AA lambda = qd_A. This is the projection of qd onto the
velocities with qd_A = 0 in the metric of B, so the kinetic energy drops by
1/2 qd_A^T ((B^-1)_AA)^-1 qd_A and never rises; the free joints keep what their coupling to the
stopped ones leaves them (a joint stopped alone keeps B_ii - 1 / (B^-1)_ii of its inertia's
share moving in the others). All joints at a stop in the same step are stopped together, so a
stop holds a joint that the others' impulse would pull off it (no release within the step).

Why not a spring: the RK4 step at 1 kHz keeps a stiff spring stable only while k h^2 / B_ii
is small, which on the wrist (B_66 = 0.1 kg m^2) allows k of a few 1e4 N m/rad: the limit
torque would push it centimetres past the stop. The plastic stop has no stiffness to resolve:
the joint is exactly at its limit after every step. The position put back also gives back
the potential energy the overshoot took; for a joint that crossed the limit at speed v_c
under a constant torque, the energy removed is exactly its kinetic energy 1/2 B v_c^2 at the
crossing. Where that bookkeeping leaves a surplus (a joint pressed against its stop by the
others' motion: the position put back changes B(q) and K with it), the velocities are scaled
down to remove it: the stop never adds energy. ROS-free; ``end_stops_into`` is what both the
Plant and the compiled loop call, so both stop a joint with the same bits.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from arm_model import fast, jitcache
from arm_model.fast import kernel


class StopScratch(NamedTuple):
    """Scratch of ``end_stops_into``."""
    columns: np.ndarray  # (n, n) B^-1 e_a of each stopped joint a, column by column
    system: np.ndarray   # (n, n) (B^-1)_AA, then its Cholesky factor (the m x m corner)
    impulse: np.ndarray  # (n,) lambda, the stops' impulses (N m s)
    active: np.ndarray   # (n,) int64, the joints brought to rest


@njit(cache=True)
def make_scratch(n):
    """The StopScratch of an n-joint arm."""
    return StopScratch(np.empty((n, n)), np.empty((n, n)), np.empty(n),
                       np.zeros(n, dtype=np.int64))


@kernel
def _inertia_at(model, q, data):
    """Poses (data.poses) and B(q) (data.inertia_matrix) at q."""
    fast._link_rotations_trig(model.dh, model.trig, q, data.rot, data.pos)
    fast._frames_into(data.rot, data.pos, data.poses)
    fast._inertia_into(model, data.poses, data.inertia_matrix, data.momentum, data.angular,
                       data.world_inertia, data.rotated, data.rotor_axis)


@kernel
def _kinetic(b, qd):
    """K = 1/2 qd^T B qd, J."""
    n = qd.shape[0]
    total = 0.0
    for i in range(n):
        row = 0.0
        for j in range(n):
            row += b[i, j] * qd[j]
        total += qd[i] * row
    return 0.5 * total


@kernel
def _potential(model, poses):
    """U = -sum m g . r_c of the links, J (a body carried by the base adds a constant, left
    out), at the poses (n+1, 4, 4) of ``_inertia_at``."""
    n = model.mass.shape[0]
    g = model.gravity
    total = 0.0
    for i in range(n):
        c = model.com[i]
        for r in range(3):
            x = poses[i + 1, r, 3] + poses[i + 1, r, 0] * c[0] + poses[i + 1, r, 1] * c[1] \
                + poses[i + 1, r, 2] * c[2]
            total -= model.mass[i] * g[r] * x
    return total


@njit(cache=True)
def end_stops_into(model, lower, upper, q, qd, data, scratch, hit):
    """Apply the end stops to the state (q rad, qd rad/s, (n,), changed in place) that a step
    ended in; lower, upper (n,) rad the position limits (-inf, inf where none); ``model`` and
    ``data`` as ``arm_model.fast``'s ``_into`` functions take them (data's poses, B and
    Cholesky factor are overwritten), ``scratch`` a StopScratch. ``hit`` (n,) int8 becomes +1
    for a joint at its upper stop, -1 at its lower, 0 elsewhere. Returns the number at a stop.

    The stop never adds energy: where putting a joint back at its limit gives back more
    potential (and kinetic, through B(q)) energy than its impulse takes, as for a joint that
    the others' motion keeps pressed against its stop (1e-9 J a step with the arm at 10 rad/s),
    every velocity is scaled down to leave K + U where the step left it.
    """
    n = q.shape[0]
    count = 0
    for i in range(n):
        hit[i] = 1 if q[i] > upper[i] else (-1 if q[i] < lower[i] else 0)
        if hit[i] != 0:
            count += 1
    if count == 0:
        return 0
    _inertia_at(model, q, data)
    free = _kinetic(data.inertia_matrix, qd) + _potential(model, data.poses)
    active = scratch.active
    m = 0
    for i in range(n):
        if hit[i] > 0:
            q[i] = upper[i]
        elif hit[i] < 0:
            q[i] = lower[i]
        if hit[i] * qd[i] > 0.0:  # still moving outward: the stop's impulse brings it to rest
            active[m] = i
            m += 1
    _inertia_at(model, q, data)
    b, low = data.inertia_matrix, data.cholesky
    if m > 0:
        fast.cholesky_into(b, n, low)
        columns, system, impulse = scratch.columns, scratch.system, scratch.impulse
        for c in range(m):  # B x = e_a by the two triangular solves
            a = active[c]
            for i in range(n):
                acc = 1.0 if i == a else 0.0
                for k in range(i):
                    acc -= low[i, k] * columns[k, c]
                columns[i, c] = acc / low[i, i]
            for i in range(n - 1, -1, -1):
                acc = columns[i, c]
                for k in range(i + 1, n):
                    acc -= low[k, i] * columns[k, c]
                columns[i, c] = acc / low[i, i]
        for r in range(m):
            for c in range(m):
                system[r, c] = columns[active[r], c]
        fast.cholesky_into(system, m, system)  # in place: (B^-1)_AA lambda = qd_A by its factor
        for i in range(m):
            acc = qd[active[i]]
            for k in range(i):
                acc -= system[i, k] * impulse[k]
            impulse[i] = acc / system[i, i]
        for i in range(m - 1, -1, -1):
            acc = impulse[i]
            for k in range(i + 1, m):
                acc -= system[k, i] * impulse[k]
            impulse[i] = acc / system[i, i]
        for i in range(n):
            acc = qd[i]
            for c in range(m):
                acc -= columns[i, c] * impulse[c]
            qd[i] = acc
        for c in range(m):  # at rest exactly, not to round-off
            qd[active[c]] = 0.0
    potential = _potential(model, data.poses)
    kinetic = _kinetic(b, qd)
    if kinetic + potential > free:
        room = free - potential
        scale = np.sqrt(room / kinetic) if room > 0.0 else 0.0
        for i in range(n):
            qd[i] *= scale
    return count


@njit(cache=True)
def _end_stops(params, lower, upper, q, qd, hit):
    n = q.shape[0]
    return end_stops_into(fast.unpack(params), lower, upper, q, qd, fast.make_data(n),
                          make_scratch(n), hit)


def end_stops(robot, lower: np.ndarray, upper: np.ndarray, q: np.ndarray,
              qd: np.ndarray) -> np.ndarray:
    """``end_stops_into`` for ``robot`` (an arm_model.Robot) on q (n,) rad and qd (n,) rad/s,
    both float64 arrays changed in place; returns ``hit`` (n,) int8 (+1 upper, -1 lower)."""
    hit = np.zeros(robot.n, dtype=np.int8)
    _end_stops(robot.packed_model, lower, upper, q, qd, hit)
    return hit


jitcache.track(globals(), fast)
