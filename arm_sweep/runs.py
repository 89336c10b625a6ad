"""One run of a sweep: its LoopSettings and trajectory built from a resolved run where the
spec is read (robots and trajectory by content), run on any worker, and its row."""
from __future__ import annotations

import functools
import hashlib
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml

from arm_loop.settings import LoopSettings
from arm_sweep.spec import SpecError

G = 9.81  # m/s^2, the payload's weight (as arm_sim.disturbance.FlangeWrench documents)


@dataclass(frozen=True)
class Run:
    """What a worker needs for one run, by content (no file is opened on a worker): the
    loop's settings, the trajectory planned from the scenario, and ``key``, the sha256 of
    both (a run's identity: it changes when a robot or scenario file's content does)."""

    settings: LoopSettings
    trajectory: Any
    key: str


@functools.lru_cache(maxsize=32)
def _description(path: str | None) -> tuple[str, str]:
    """(resolved path, text) of a robot description: the suite's one file rule."""
    from arm_model.paths import ConfigFileNotFound, resolve_config_path
    try:
        source = resolve_config_path(path or "", "robot.yaml")
    except ConfigFileNotFound as error:
        raise SpecError(str(error)) from None
    return str(source), source.read_text()


@functools.lru_cache(maxsize=64)
def _robot(path: str | None, mass_scale: tuple | None = None, viscous: tuple | None = None,
           coulomb: tuple | None = None, effort_limits: bool = True):
    from arm_model import Robot
    from arm_model.description import DescriptionError
    source, text = _description(path)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise DescriptionError(f"{source}: not valid YAML ({exc})".replace("\n", " ")) from None
    joints = data.get("joints", []) if isinstance(data, dict) else []
    n = len(joints)
    for name, values in (("mass_scale", mass_scale), ("viscous", viscous),
                         ("coulomb", coulomb)):
        if values is not None and len(values) not in (1, n):
            raise SpecError(f"{name}: expected one number or a list of {n} (one per joint of "
                            f"{source}), got {len(values)}")
    for i, joint in enumerate(joints):
        if mass_scale is not None:
            scale = mass_scale[0] if len(mass_scale) == 1 else mass_scale[i]
            joint["link"]["mass"] = joint["link"]["mass"] * scale
            joint["link"]["inertia"] = [x * scale for x in joint["link"]["inertia"]]
        friction = joint.setdefault("friction", {"viscous": 0.0, "coulomb": 0.0})
        if viscous is not None:
            friction["viscous"] = viscous[0] if len(viscous) == 1 else viscous[i]
        if coulomb is not None:
            friction["coulomb"] = coulomb[0] if len(coulomb) == 1 else coulomb[i]
        if not effort_limits:
            joint.setdefault("limits", {})["effort"] = None
    return Robot.from_dict(data, source)


def _tuple(value):
    if value is None:
        return None
    return tuple(value) if isinstance(value, list) else (value,)


@functools.lru_cache(maxsize=32)
def _plan(scenario: str, robot_path: str | None, spline: str, points: int):
    from arm_planner.planner import make_plan
    from arm_planner.scenario import load_scenario, resolve as resolve_scenario
    robot = _robot(robot_path)
    loaded = load_scenario(resolve_scenario(scenario), robot)
    return loaded, make_plan(loaded, robot, spline, points)


def _per_joint(value, n: int, name: str) -> list:
    values = list(value) if isinstance(value, (list, tuple)) else [float(value)] * n
    if len(values) != n:
        raise SpecError(f"{name}: expected one number or a list of {n}, got {len(values)}")
    return values


def gains_of(run: dict, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Kp, Kv (n,) of a run: kp/kv (the controller's parameters), or wn/zeta (Kp = wn^2,
    Kv = 2 zeta wn, zeta default 1)."""
    if run["wn"] is not None:
        zeta = 1.0 if run["zeta"] is None else run["zeta"]
        return np.full(n, run["wn"] ** 2), np.full(n, 2.0 * zeta * run["wn"])
    return (np.asarray(_per_joint(run["kp"], n, "kp")),
            np.asarray(_per_joint(run["kv"], n, "kv")))


def build(run: dict) -> Run:
    """A resolved run's LoopSettings and trajectory: every axis onto the node parameter or
    the model it names (the controller's model scaled by mass_scale, the plant's friction,
    the payload as a flange wrench the controller is told of with payload_known, both
    robots without effort limits with effort_limits false)."""
    limited = run["effort_limits"]
    plant = _robot(run["robot"], None, _tuple(run["viscous"]), _tuple(run["coulomb"]), limited)
    nominal = run["controller_robot"] or run["robot"]
    controller = _robot(nominal, _tuple(run["mass_scale"]), None, None, limited)
    scenario, plan = _plan(run["scenario"], nominal, run["spline"], run["points_per_segment"])
    n = plant.n
    kp, kv = gains_of(run, n)
    wrench = [w + (run["payload_kg"] * G if i == 2 else 0.0) for i, w in enumerate(run["wrench"])]
    simulator = {
        "rate_hz": run["rate_hz"], "substeps": run["substeps"],
        "mode": "lockstep" if run["command_delay"] == 0 else "realtime",
        "duration": run["duration"] if run["duration"] is not None else plan.duration,
        "initial_positions": [float(x) for x in scenario.initial_positions],
        "disturbance_type": run["disturbance"],
        "disturbance_magnitude": _per_joint(run["disturbance_magnitude"], n,
                                            "disturbance_magnitude"),
        "disturbance_frequency": run["disturbance_frequency"],
        "disturbance_start": run["disturbance_start"],
        "disturbance_seed": run["disturbance_seed"], "wrench": wrench,
        # a study counts a divergence and its time: the run ends there instead of freezing
        "on_divergence": "exit"}
    told = {"control_law": run["law"], "kp": kp.tolist(), "kv": kv.tolist(),
            "gravity_compensation": run["gravity_compensation"]}
    if run["payload_known"]:
        told["wrench"] = wrench
    settings = LoopSettings.from_parameters(simulator, told, hold=run["hold"],
                                            plant_robot=plant, controller_robot=controller)
    trajectory = plan.trajectory
    content = hashlib.sha256(settings.digest().encode())
    for array in (trajectory.times, trajectory.positions, trajectory.velocities,
                  trajectory.accelerations):
        content.update(b"-" if array is None else np.ascontiguousarray(array).tobytes())
    return Run(settings, trajectory, content.hexdigest()[:20])


def run_key(run: dict) -> str:
    """The identity of a resolved run: 20 hex digits of the sha256 of its settings and
    trajectory by content (see Run)."""
    return build(run).key


def simulate(item: Run):
    """The closed loop of one run: (LoopResult, wall s of the loop alone)."""
    from arm_loop.run import run_closed_loop
    start = time.perf_counter()
    result = run_closed_loop(item.settings, item.trajectory)
    return result, time.perf_counter() - start


def run_one(item: Run) -> dict:
    """One run as one row (see the module docstring). Never raises: a failure is the row's
    ``error``, with NaN metrics."""
    from arm_report.metrics import compute_metrics
    from arm_sim.compiled import flange_errors
    row = {"run_key": item.key, "steps": 0, "wall_s": 0.0, "diverged": False,
           "diverged_at_s": math.nan, "error": ""}
    try:
        result, wall = simulate(item)
    except Exception as exc:  # noqa: BLE001 - every failure becomes the row's reason
        row["error"] = f"{type(exc).__name__}: {exc}".replace("\n", " ")
        return row
    row["steps"] = int(len(result.t))
    row["wall_s"] = float(wall)
    if result.divergence is not None:
        row["diverged"] = True
        row["diverged_at_s"] = float(result.divergence.t)
        row["error"] = str(result.divergence)
    plant = item.settings.plant.robot
    flange = flange_errors(plant.packed_model, np.ascontiguousarray(result.q),
                           np.ascontiguousarray(result.q_d))
    try:
        metrics = compute_metrics(result.t, result.q, result.q_d, result.tau_applied, plant,
                                  flange=flange)
    except ValueError as exc:  # a diverged run's last torque may not be finite
        row["error"] = row["error"] or f"{type(exc).__name__}: {exc}"
        return row
    row.update(metric_columns(metrics))
    return row


# the table's columns of compute_metrics' figures: column prefix -> metrics key
JOINT_COLUMNS = {"rms_deg": "rms_error_deg", "max_deg": "max_abs_error_deg",
                 "final_deg": "final_error_deg", "max_torque": "max_abs_torque_nm"}
FLANGE_COLUMNS = {"flange_position_rms_m": ("position_error_m", "rms"),
                  "flange_position_max_m": ("position_error_m", "max"),
                  "flange_orientation_rms_deg": ("orientation_error_deg", "rms"),
                  "flange_orientation_max_deg": ("orientation_error_deg", "max")}


def metric_columns(metrics: dict) -> dict:
    """compute_metrics' figures as a row's columns: per joint ``<prefix>_<joint>``, then the
    flange's."""
    row = {f"{prefix}_{name}": float(value) for prefix, key in JOINT_COLUMNS.items()
           for name, value in zip(metrics["joint_names"], metrics[key])}
    cartesian = metrics["cartesian"]
    row.update({column: float(cartesian[kind][figure])
                for column, (kind, figure) in FLANGE_COLUMNS.items()})
    return row


@functools.lru_cache(maxsize=1)
def _warm() -> None:
    """Load the compiled loop once per process, so no run's wall_s holds numba's start-up."""
    from arm_model import Robot
    from arm_loop.run import run_closed_loop
    from arm_sim.compiled import flange_errors
    robot = Robot.default()
    run_closed_loop(LoopSettings.from_parameters({"duration": 0.002, "scenario_file": ""},
                                                 plant_robot=robot, controller_robot=robot))
    flange_errors(robot.packed_model, np.zeros((1, robot.n)), np.zeros((1, robot.n)))


def run_task(runs: list[tuple[int, Run]]) -> list[dict]:
    """One Dask task: a group of (run_index, Run); the rows, each with its run_index."""
    _warm()
    rows = []
    for index, item in runs:
        row = run_one(item)
        row["run_index"] = index
        rows.append(row)
    return rows


