"""Tracking metrics of a run, as the paper reports them (sec. 6), JSON-serialisable.

Joint errors e = q_d - q in degrees: RMS over the samples, max |e|, and the final (signed) error,
which for a step is the paper's "settling error". Torque: max |tau| in N m. Cartesian errors of
the flange (DH frame n, base frame): position |p_d - p| in m; orientation the angle of
R_d^T R in degrees. RMS is over samples (the suite samples at the simulator's fixed rate).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from arm_bag import BagError, join_tracking, read_bag


def _as_matrix(x, name: str, shape: tuple[int, int]) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains NaN or infinite values")
    return a


def rotation_angle(r: np.ndarray) -> float:
    """Angle (rad) of a rotation matrix, accurate near 0 where arccos((tr-1)/2) is not.

    From the axis-angle form: |vee(R - R^T)| = 2 sin(angle), tr R - 1 = 2 cos(angle).
    """
    s = math.hypot(r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1])
    return math.atan2(s, np.trace(r) - 1.0)


def _summary(x: np.ndarray) -> dict:
    """RMS, max |x| and final value of a (N,) series."""
    return {"rms": float(np.sqrt(np.mean(x ** 2))), "max": float(np.max(np.abs(x))),
            "final": float(x[-1])}


def cartesian_errors(robot, q: np.ndarray, q_d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flange errors per sample: position |p_d - p| (N,) m, orientation angle of R_d^T R (N,) rad.

    q, q_d: (N, n) rad.
    """
    position = np.empty(len(q))
    orientation = np.empty(len(q))
    for k, (qk, qdk) in enumerate(zip(q, q_d)):
        pose, desired = robot.fkine(qk), robot.fkine(qdk)
        position[k] = np.linalg.norm(desired[:3, 3] - pose[:3, 3])
        orientation[k] = rotation_angle(desired[:3, :3].T @ pose[:3, :3])
    return position, orientation


def compute_metrics(t, q, q_d, torque, robot=None, joint_names=None, flange=None) -> dict:
    """Metrics of one run from arrays.

    t: (N,) s. q: (N, n) rad actual. q_d: (N, n) rad desired. torque: (N, n) N m applied.
    robot: an arm_model.Robot for the Cartesian part (omitted: no "cartesian" key); flange:
    its errors (position (N,) m, orientation (N,) rad) when already computed (the compiled
    ``arm_sim.compiled.flange_errors``), else ``cartesian_errors``.
    Returns {"joint_names", "samples", "duration_s", "rms_error_deg", "max_abs_error_deg",
    "final_error_deg", "max_abs_torque_nm" (lists, one per joint), "cartesian":
    {"position_error_m": {"rms", "max", "final"}, "orientation_error_deg": {...}}}.
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"t: expected a non-empty (N,) array, got shape {t.shape}")
    q = np.asarray(q, dtype=float)
    n = q.shape[1] if q.ndim == 2 else -1
    shape = (t.size, n)
    q = _as_matrix(q, "q", shape)
    q_d = _as_matrix(q_d, "q_d", shape)
    torque = _as_matrix(torque, "torque", shape)
    names = list(joint_names) if joint_names is not None else (
        robot.joint_names if robot is not None else [f"joint{i + 1}" for i in range(n)])
    if len(names) != n:
        raise ValueError(f"joint_names: expected {n} names, got {len(names)}")
    error = np.degrees(q_d - q)
    out = {
        "joint_names": names,
        "samples": int(t.size),
        "duration_s": float(t[-1] - t[0]),
        "rms_error_deg": np.sqrt(np.mean(error ** 2, axis=0)).tolist(),
        "max_abs_error_deg": np.max(np.abs(error), axis=0).tolist(),
        "final_error_deg": error[-1].tolist(),
        "max_abs_torque_nm": np.max(np.abs(torque), axis=0).tolist(),
    }
    if robot is not None:
        if robot.n != n:
            raise ValueError(f"robot {robot.name} has {robot.n} joints, the arrays {n}")
        position, orientation = flange if flange is not None else cartesian_errors(robot, q,
                                                                                     q_d)
        out["cartesian"] = {"position_error_m": _summary(position),
                            "orientation_error_deg": _summary(np.degrees(orientation))}
    return out


def metrics_from_bag(bag_path: str | Path, robot=None) -> dict:
    """Metrics of a recorded run: /joint_states joined by stamp with the controller's reference.

    q and tau (effort) from /joint_states, q_d from /arm_controller/controller_state/reference,
    at the stamps present on both. Raises BagError naming the bag and topic when data is missing.
    """
    bag = read_bag(bag_path)
    tracking = join_tracking(bag)
    for name, values in (("position", tracking.q), ("effort", tracking.tau),
                         ("reference position", tracking.q_d)):
        if np.isnan(values).any():
            raise BagError(f"{bag.path}: some joint states lack their {name}")
    return compute_metrics(tracking.t, tracking.q, tracking.q_d, tracking.tau, robot,
                           tracking.joint_names)
