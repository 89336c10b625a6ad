"""Sweeps: many in-process runs of the closed loop from one spec, on Dask, as one table.

``arm-motion sweep SPEC.yaml --out DIR`` expands the spec into runs, runs each with the
compiled loop (``arm_loop.run_closed_loop``) on a Dask cluster (an embedded
``LocalCluster`` on 127.0.0.1, one worker process per core, or ``--scheduler tcp://HOST:PORT``),
and writes one row per run to ``DIR/results.parquet`` as tasks complete (an atomic rewrite at
most every second, so the file is always whole), plus ``DIR/spec.yaml`` as given.

The spec (SI units and radians; keys ending in ``_deg`` are degrees)::

    base:                       # every run's settings; any axis below may be set here too
      scenario: step            # name in config/scenarios/ or a file
      robot: robot.yaml         # the plant's description (default config/robot.yaml)
      controller_robot: ...     # the controller's nominal model (default: the plant's file)
      mode: lockstep            # lockstep (command_delay 0) | realtime (command_delay 1)
      points_per_segment: 10    # Cartesian via points per segment
      duration: 2.0             # s of sim time (default: the scenario's duration)
    grid:                       # full product of the lists, in this order
      kv: [20.0, 60.0, 150.0]   # a scalar applies to every joint; a list of n is per joint
      rate_hz: [250.0, 1000.0]
    sample:                     # n quasi-random points in ranges, crossed with each grid point
      {method: sobol, n: 64, seed: 1, ranges: {mass_scale: [0.7, 1.3], payload_kg: [0.0, 2.0]}}

Axes (in ``base``, as a ``grid`` list, or, for a scalar, a ``sample`` range):
``law`` (ctc | pdg); ``kp``, ``kv`` (>= 0, scalar or per joint), or ``wn`` (rad/s) and
``zeta`` giving Kp = wn^2, Kv = 2 zeta wn; ``gravity_compensation`` (PD+G's G); ``rate_hz``;
``command_delay`` (0 lockstep, 1 realtime-like); ``spline`` (clamped | natural); ``hold``
(zoh | continuous); ``substeps``; ``mass_scale`` (the controller model's error: each link's
mass and inertia tensor times this, scalar or per link); ``payload_kg`` (a mass at the flange,
F_e = [0, 0, m g, 0, 0, 0]) and ``payload_known`` (the controller's CTC is told the flange
wrench, payload and ``wrench`` together); ``wrench`` (6 values, N and N m, base frame, flange on
environment); ``disturbance`` (none | step | sine | noise) with ``disturbance_magnitude``
(N m, std dev for noise; scalar or per joint), ``disturbance_frequency`` (Hz),
``disturbance_start`` (s), ``disturbance_seed``; ``viscous``, ``coulomb`` (the plant's friction,
N m s/rad and N m, scalar or per joint; the controller's model keeps its own).

Each row: one column per grid or sample axis, ``run_index`` (position in the expansion),
``run_key`` (a hash of the run's full settings), ``steps``, ``wall_s`` (the closed loop's own
wall time), ``diverged``, ``diverged_at_s``, per joint ``rms_deg_<joint>``, ``max_deg_<joint>``,
``final_deg_<joint>``, ``max_torque_<joint>``, the flange errors ``flange_position_rms_m``,
``flange_position_max_m``, ``flange_orientation_rms_deg``, ``flange_orientation_max_deg``, and
``error`` (empty, the divergence, or the exception that ended the run).
"""
from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from arm_loop.settings import HOLDS, LoopSettings
from arm_motion.schemas import SCHEMAS
from arm_ros import contract
from arm_ros.params import ParameterError, by_name

METHODS = ("sobol", "lhs")
G = 9.81  # m/s^2, the payload's weight (as arm_sim.disturbance.FlangeWrench documents)
N_JOINTS = 6  # the spec's per-joint lists are checked against the robot's n when it loads
RESULTS = "results.parquet"
SPEC = "spec.yaml"
WRITE_EVERY_S = 1.0


class SpecError(ValueError):
    """A sweep spec is invalid; the message names the file, the key and the expected value."""


# ----------------------------------------------------------------------------------------------
# The spec: axes, validation, expansion


@dataclass(frozen=True)
class Axis:
    """A sweep setting. ``parameter`` (node, name): it sets that node parameter, whose schema
    gives its default, range or choices and check (``gains``: a scalar for every joint or a
    list of n). Otherwise a setting of the sweep's own, kind: choice | number | integer |
    bool | gains | text."""

    kind: str = "parameter"
    default: Any = None
    parameter: tuple[str, str] | None = None
    choices: tuple = ()
    minimum: float | None = None
    positive: bool = False

    @property
    def param(self):
        return by_name(SCHEMAS[self.parameter[0]])[self.parameter[1]] if self.parameter else None

    def default_value(self):
        return self.param.default if self.parameter else self.default

    @property
    def numeric(self) -> bool:
        """Its values are numbers (or per-joint lists of numbers): a plot axis."""
        if self.parameter:
            return self.param.kind in ("float", "int") or self.param.per_joint
        return self.kind in ("number", "gains", "integer")


def _sets(node: str, name: str) -> Axis:
    return Axis(parameter=(node, name))


SIMULATOR, CONTROLLER, PLANNER = contract.SIMULATOR, contract.CONTROLLER, contract.PLANNER
AXES = {
    "law": _sets(CONTROLLER, "control_law"),
    "kp": _sets(CONTROLLER, "kp"),
    "kv": _sets(CONTROLLER, "kv"),
    "wn": Axis("number", None, positive=True),
    "zeta": Axis("number", None, minimum=0.0),
    "gravity_compensation": _sets(CONTROLLER, "gravity_compensation"),
    "rate_hz": _sets(SIMULATOR, "rate_hz"),
    "command_delay": Axis("integer", None, choices=(0, 1)),
    "spline": _sets(PLANNER, "spline"),
    "hold": Axis("choice", "zoh", choices=HOLDS),
    "substeps": _sets(SIMULATOR, "substeps"),
    "mass_scale": Axis("gains", 1.0, positive=True),
    "payload_kg": Axis("number", 0.0, minimum=0.0),
    "payload_known": Axis("bool", False),
    "wrench": _sets(SIMULATOR, "wrench"),
    "disturbance": _sets(SIMULATOR, "disturbance_type"),
    "disturbance_magnitude": _sets(SIMULATOR, "disturbance_magnitude"),
    "disturbance_frequency": _sets(SIMULATOR, "disturbance_frequency"),
    "disturbance_start": _sets(SIMULATOR, "disturbance_start"),
    "disturbance_seed": _sets(SIMULATOR, "disturbance_seed"),
    "viscous": Axis("gains", None, minimum=0.0),
    "coulomb": Axis("gains", None, minimum=0.0),
}
BASE_ONLY = {
    "scenario": Axis("text", by_name(SCHEMAS[PLANNER])["scenario_file"].default),
    "robot": Axis("text", None),
    "controller_robot": Axis("text", None),
    "mode": _sets(SIMULATOR, "mode"),
    "points_per_segment": _sets(PLANNER, "points_per_segment"),
    "duration": Axis("number", None, positive=True),
}
SAMPLED = {name for name, axis in AXES.items() if axis.numeric and axis.kind != "integer"
           and not (axis.parameter and axis.param.kind == "int")}


def _fail(source: str, path: str, expected: str, got: Any = None, show: bool = True):
    tail = f", got {got!r}" if show else ""
    raise SpecError(f"{source}: {path}: expected {expected}{tail}")


def _number(value, source, path, axis: Axis) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(source, path, "a number", value)
    number = float(value)
    if not math.isfinite(number):
        _fail(source, path, "a finite number", value)
    if axis.positive and number <= 0.0:
        _fail(source, path, "a number > 0", value)
    if axis.minimum is not None and number < axis.minimum:
        _fail(source, path, f"a number >= {axis.minimum:g}", value)
    return number


def _parameter_value(param, value, source: str, path: str, n: int):
    """A value of a node parameter through its schema's check; a per-joint one may be one
    number for every joint."""
    try:
        if param.per_joint and not isinstance(value, list):
            return param._item(param.kind.rstrip("[]"), value, path)
        if param.per_joint and len(value) != n:
            _fail(source, path, f"one number or a list of {n} (one per joint), got a list of "
                  f"{len(value)}", show=False)
        if param.is_array:
            return param.check(value, n)
        return param._item(param.kind, value, path)
    except ParameterError as error:
        text = str(error)
        where = text.split(": expected", 1)[0]
        path = path if where in (path, param.name) else path + where[len(param.name):]
        raise SpecError(f"{source}: {path}: expected{text.split(': expected', 1)[1]}") from None


def check_value(name: str, value, source: str, path: str, n: int = N_JOINTS):
    """One axis value, validated and normalised (floats, ints, lists of floats)."""
    axis = AXES.get(name) or BASE_ONLY[name]
    if axis.parameter:
        return _parameter_value(axis.param, value, source, path, n)
    if axis.kind == "choice":
        if value not in axis.choices:
            _fail(source, path, f"one of {list(axis.choices)}", value)
        return value
    if axis.kind == "text":
        if not isinstance(value, str) or not value:
            _fail(source, path, "a name or a file path", value)
        return value
    if axis.kind == "bool":
        if not isinstance(value, bool):
            _fail(source, path, "true or false", value)
        return value
    if axis.kind == "integer":
        if isinstance(value, bool) or not isinstance(value, int):
            _fail(source, path, "an integer", value)
        if axis.choices and value not in axis.choices:
            _fail(source, path, f"one of {list(axis.choices)}", value)
        if axis.minimum is not None and value < axis.minimum:
            _fail(source, path, f"an integer >= {axis.minimum:g}", value)
        return int(value)
    if axis.kind == "number":
        return _number(value, source, path, axis)
    # gains: one number for every joint, or a list of n
    if isinstance(value, list):
        if len(value) != n:
            _fail(source, path, f"one number or a list of {n} (one per joint), got a list of "
                  f"{len(value)}", show=False)
        return [_number(v, source, f"{path}[{k}]", axis) for k, v in enumerate(value)]
    return _number(value, source, path, axis)


@dataclass
class Spec:
    """A validated spec: base settings, grid axes (name -> values), sample settings."""

    source: str
    base: dict
    grid: dict
    sample: dict | None
    text: str

    @property
    def axes(self) -> list[str]:
        """The varying axes, the table's parameter columns, in spec order."""
        return list(self.grid) + (list(self.sample["ranges"]) if self.sample else [])

    def runs(self) -> list[dict]:
        """Every run's full settings (base, then grid point, then sample point), in order."""
        grid_names = list(self.grid)
        points = list(itertools.product(*(self.grid[name] for name in grid_names)))
        samples = [{}]
        if self.sample:
            samples = _sample_points(self.sample)
        out = []
        for point in points:
            for drawn in samples:
                run = dict(self.base)
                run.update(zip(grid_names, point))
                run.update(drawn)
                out.append(resolve(run))
        return out


def _sample_points(sample: dict) -> list[dict]:
    from scipy.stats import qmc
    names = list(sample["ranges"])
    low = [sample["ranges"][name][0] for name in names]
    high = [sample["ranges"][name][1] for name in names]
    if sample["method"] == "sobol":
        engine = qmc.Sobol(len(names), scramble=True, seed=sample["seed"])
        if sample["n"] & (sample["n"] - 1) == 0:
            unit = engine.random_base2(int(math.log2(sample["n"])))
        else:  # balance properties hold for powers of 2 only; any n is still a valid draw
            unit = engine.random(sample["n"])
    else:
        unit = qmc.LatinHypercube(len(names), seed=sample["seed"]).random(sample["n"])
    values = qmc.scale(unit, low, high)
    return [{name: float(row[i]) for i, name in enumerate(names)} for row in values]


def load_spec(path: str | Path) -> Spec:
    """Read and validate a spec file; raises SpecError (one line naming file and key)."""
    from arm_model.description import DescriptionError, read_yaml_text
    try:
        text, data = read_yaml_text(path)
    except DescriptionError as error:
        raise SpecError(str(error)) from None
    return parse_spec(data, str(path), text)


def parse_spec(data, source: str = "<spec>", text: str = "") -> Spec:
    """A validated Spec of a parsed spec document; ``text``: the file's text, kept as
    DIR/spec.yaml (default: ``data`` written as YAML)."""
    text = text or yaml.safe_dump(data, sort_keys=False)
    if not isinstance(data, dict):
        _fail(source, "(top level)", "a mapping with base, grid and sample", data)
    unknown = sorted(set(data) - {"base", "grid", "sample"})
    if unknown:
        _fail(source, unknown[0], "one of the keys ['base', 'grid', 'sample'] (unknown key)",
              show=False)
    base = data.get("base") or {}
    if not isinstance(base, dict):
        _fail(source, "base", "a mapping", base)
    checked_base = {}
    for name, value in base.items():
        if name not in AXES and name not in BASE_ONLY:
            _fail(source, f"base.{name}", f"one of the settings {sorted(AXES) + sorted(BASE_ONLY)}"
                  " (unknown key)", show=False)
        checked_base[name] = check_value(name, value, source, f"base.{name}")
    grid = data.get("grid") or {}
    if not isinstance(grid, dict):
        _fail(source, "grid", "a mapping of axes to lists", grid)
    checked_grid = {}
    for name, values in grid.items():
        if name not in AXES:
            _fail(source, f"grid.{name}", f"one of the axes {sorted(AXES)} (unknown axis)",
                  show=False)
        if not isinstance(values, list) or not values:
            _fail(source, f"grid.{name}", "a non-empty list of values", values)
        checked_grid[name] = [check_value(name, v, source, f"grid.{name}[{k}]")
                              for k, v in enumerate(values)]
    sample = data.get("sample")
    checked_sample = None
    if sample is not None:
        checked_sample = _check_sample(sample, source, set(checked_grid))
    spec = Spec(source, checked_base, checked_grid, checked_sample, text)
    _check_combinations(spec)
    return spec


def _check_sample(sample, source: str, grid_axes: set) -> dict:
    if not isinstance(sample, dict):
        _fail(source, "sample", "a mapping {method, n, seed, ranges}", sample)
    unknown = sorted(set(sample) - {"method", "n", "seed", "ranges"})
    if unknown:
        _fail(source, f"sample.{unknown[0]}", "one of the keys ['method', 'n', 'ranges', "
              "'seed'] (unknown key)", show=False)
    method = sample.get("method", "sobol")
    if method not in METHODS:
        _fail(source, "sample.method", f"one of {list(METHODS)}", method)
    n = sample.get("n")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        _fail(source, "sample.n", "an integer >= 1 (points drawn)", n)
    seed = sample.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        _fail(source, "sample.seed", "an integer >= 0", seed)
    ranges = sample.get("ranges")
    if not isinstance(ranges, dict) or not ranges:
        _fail(source, "sample.ranges", "a non-empty mapping of axes to [low, high]", ranges)
    checked = {}
    for name, bounds in ranges.items():
        path = f"sample.ranges.{name}"
        if name not in AXES:
            _fail(source, path, f"one of the axes {sorted(AXES)} (unknown axis)", show=False)
        if name not in SAMPLED:
            _fail(source, path, f"a numeric axis, one of {sorted(SAMPLED)}", show=False)
        if name in grid_axes:
            _fail(source, path, "an axis not also in grid", show=False)
        if not isinstance(bounds, list) or len(bounds) != 2:
            _fail(source, path, "a list [low, high]", bounds)
        low, high = (check_value(name, b, source, f"{path}[{k}]") for k, b in enumerate(bounds))
        if isinstance(low, list) or isinstance(high, list):
            _fail(source, path, "scalar bounds [low, high]", bounds)
        if not low < high:
            _fail(source, path, "low < high", bounds)
        checked[name] = [low, high]
    return {"method": method, "n": n, "seed": seed, "ranges": checked}


def _check_combinations(spec: Spec) -> None:
    present = set(spec.base) | set(spec.grid) | set(spec.sample["ranges"] if spec.sample else ())
    for gains, natural in (("kp", "wn"), ("kv", "wn"), ("kv", "zeta")):
        if gains in present and natural in present:
            _fail(spec.source, natural, f"either kp/kv or wn/zeta, not both ({gains} is set)",
                  show=False)
    if "zeta" in present and "wn" not in present:
        _fail(spec.source, "zeta", "wn as well (Kp = wn^2, Kv = 2 zeta wn)", show=False)
    if "mode" in spec.base and "command_delay" in present:
        _fail(spec.source, "base.mode", "mode or command_delay, not both", show=False)


def resolve(run: dict) -> dict:
    """A run's settings with every default filled in (the table's axis columns)."""
    out = {name: axis.default_value() for name, axis in BASE_ONLY.items()}
    out.update({name: axis.default_value() for name, axis in AXES.items()})
    out.update(run)
    if out["command_delay"] is None:
        out["command_delay"] = 0 if out["mode"] == "lockstep" else 1
    out.pop("mode")
    return out


# ----------------------------------------------------------------------------------------------
# One run: its LoopSettings and trajectory, built where the spec is read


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
           coulomb: tuple | None = None):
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
    the payload as a flange wrench the controller is told of with payload_known)."""
    plant = _robot(run["robot"], None, _tuple(run["viscous"]), _tuple(run["coulomb"]))
    nominal = run["controller_robot"] or run["robot"]
    controller = _robot(nominal, _tuple(run["mass_scale"]))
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
        "disturbance_seed": run["disturbance_seed"], "wrench": wrench}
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
    from arm_motion.metrics import compute_metrics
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


# ----------------------------------------------------------------------------------------------
# The table


class Table:
    """The rows of a sweep, kept in memory and rewritten atomically to DIR/results.parquet."""

    def __init__(self, path: Path, spec: Spec, runs: list[dict], existing=None):
        self.path = path
        self.axes = spec.axes
        self.runs = runs
        self.list_axes = {name for name in self.axes
                          if any(isinstance(run[name], list) for run in runs)}
        self.rows: list[dict] = []
        self.existing = existing  # a pyarrow table read for --resume, or None
        self._written = 0.0

    def add(self, rows: list[dict]) -> None:
        for row in rows:
            run = self.runs[row["run_index"]]
            for name in self.axes:
                value = run[name]
                if name in self.list_axes and not isinstance(value, list):
                    value = [float(value)] * N_JOINTS
                row[name] = value
            self.rows.append(row)

    def due(self) -> bool:
        return time.monotonic() - self._written >= WRITE_EVERY_S

    def write(self, final: bool = False) -> None:
        import pyarrow.parquet as pq
        table = self.arrow()
        if final:
            table = table.sort_by("run_index")
        partial = self.path.with_name(self.path.name + ".partial")
        pq.write_table(table, partial)
        os.replace(partial, self.path)
        self._written = time.monotonic()

    def arrow(self):
        import pyarrow as pa
        columns = self.column_order()
        new = pa.Table.from_pylist(self.rows, schema=self.schema(columns)) if self.rows else \
            self.schema(columns).empty_table()
        if self.existing is not None and self.existing.num_rows:
            return pa.concat_tables([self.existing.select(columns).cast(new.schema), new])
        return new

    def column_order(self) -> list[str]:
        first = ["run_index", "run_key"] + self.axes
        sample = self.rows[0] if self.rows else {}
        if not sample and self.existing is not None:
            return self.existing.column_names
        rest = [c for c in sample if c not in first and c != "error"]
        return first + rest + ["error"]

    def schema(self, columns):
        import pyarrow as pa
        types = {"run_index": pa.int64(), "run_key": pa.string(), "steps": pa.int64(),
                 "diverged": pa.bool_(), "error": pa.string()}
        fields = []
        for name in columns:
            if name in types:
                kind = types[name]
            elif name in self.list_axes:
                kind = pa.list_(pa.float64())
            elif name in self.axes:
                kind = _column_type(AXES[name])
            else:
                kind = pa.float64()
            fields.append(pa.field(name, kind))
        return pa.schema(fields)


def _column_type(axis: Axis):
    import pyarrow as pa
    kind = axis.param.kind if axis.parameter else axis.kind
    if kind in ("choice", "str"):
        return pa.string()
    if kind == "bool":
        return pa.bool_()
    if axis.parameter and axis.param.length:  # a wrench
        return pa.list_(pa.float64())
    return pa.float64()


def read_results(out: str | Path):
    """DIR/results.parquet as a pyarrow Table."""
    import pyarrow.parquet as pq
    return pq.read_table(Path(out) / RESULTS)


# ----------------------------------------------------------------------------------------------
# The sweep


def group_runs(todo: list[tuple[int, dict]], workers: int, steps_per_task: int = 300_000,
               least_steps: int = 30_000):
    """Runs in tasks of about ``steps_per_task`` plant steps at most (a few seconds of work),
    smaller while that leaves fewer than 16 tasks per worker (so the last tasks balance
    across workers), but on average not under ``least_steps`` (~0.2 s at 170,000 steps/s:
    Dask's ~5 ms per task is then ~3 %, see bench/sweep.py). The task count is a multiple of
    ``workers`` and the runs, in order, are cut into tasks of equal cost to within one run:
    with 13 equal tasks on 2 workers one would do 7 while the other waits."""
    def cost(run):
        duration = run["duration"] or 6.0
        return duration * run["rate_hz"] * run["substeps"] * (4 if run["hold"] == "continuous"
                                                               else 1)
    if not todo:
        return []
    costs = [cost(run) for _, run in todo]
    total = sum(costs)
    target = max(min(steps_per_task, total / (16 * workers)), least_steps)
    count = min(workers * max(1, int(total // (target * workers))), len(todo))
    tasks = [[] for _ in range(count)]
    done = 0.0
    for item, run_cost in zip(todo, costs):
        middle = done + 0.5 * run_cost  # a run goes where the middle of its cost falls
        tasks[min(int(middle / total * count), count - 1)].append(item)
        done += run_cost
    return [task for task in tasks if task]


@dataclass
class SweepSummary:
    out: Path
    total: int
    done: int
    skipped: int
    diverged: int
    failed: int
    tasks: int
    interrupted: bool = False


def _build_all(runs: list[dict]) -> list[Run]:
    """Every run's Run, here where the spec is read: each robot file loaded and each
    scenario planned once (a bad file or scenario is the user's one-line error, exit 2,
    not a failed row per run); the workers then open no file."""
    from arm_loop.settings import SettingsError
    from arm_planner.errors import ScenarioError
    try:
        return [build(run) for run in runs]
    except (SettingsError, ScenarioError) as error:
        raise SpecError(str(error)) from None


def _prepare_out(spec: Spec, out: Path, resume: bool):
    import pyarrow.parquet as pq
    out.mkdir(parents=True, exist_ok=True)
    results = out / RESULTS
    copy = out / SPEC
    existing = None
    if results.exists():
        if not resume:
            raise SpecError(f"{results}: exists already: pass --resume to go on with it, or "
                            f"choose another --out")
        if copy.exists() and copy.read_text() != spec.text:
            raise SpecError(f"{copy}: differs from {spec.source}: --resume needs the same spec")
        existing = pq.read_table(results)
    if not copy.exists() or copy.read_text() != spec.text:
        copy.write_text(spec.text)
    return existing


def sweep(spec: str | Path | Spec, out: str | Path, *, client=None, workers: int | None = None,
          resume: bool = False, progress: bool = True,
          steps_per_task: int = 300_000) -> SweepSummary:
    """Run a sweep (see the module docstring). spec: a spec file or a ``Spec``
    (``load_spec``, ``parse_spec``). client: a ``distributed.Client`` of the caller's
    cluster, used and left open (None: a LocalCluster of ``workers`` processes on 127.0.0.1,
    default one per core, closed at the end; ``workers=0``: serially in this process,
    without Dask). A run carries its robots and trajectory by content, so any worker of any
    cluster that has the package can run it. --resume runs again every run whose key (its
    content) is not in the table. Ctrl-C writes the rows done so far and re-raises
    KeyboardInterrupt."""
    spec = spec if isinstance(spec, Spec) else load_spec(spec)
    out = Path(out)
    runs = spec.runs()
    items = _build_all(runs)
    existing = _prepare_out(spec, out, resume)
    if existing is not None:  # rows of runs whose content has changed since are stale
        import pyarrow as pa
        import pyarrow.compute as pc
        existing = existing.filter(pc.is_in(existing.column("run_key"),
                                            value_set=pa.array([item.key for item in items])))
    done_keys = set(existing.column("run_key").to_pylist()) if existing is not None else set()
    todo = [(i, run) for i, run in enumerate(runs) if items[i].key not in done_keys]
    table = Table(out / RESULTS, spec, runs, existing)
    if workers is None:
        workers = os.cpu_count() or 1
    if client is not None:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
    grouped = group_runs(todo, 1 if workers == 0 else workers, steps_per_task)
    tasks = [[(i, items[i]) for i, _ in task] for task in grouped]
    summary = SweepSummary(out, len(runs), 0, len(runs) - len(todo), 0, 0, len(tasks))
    from tqdm import tqdm
    bar = tqdm(total=len(todo), unit="run", disable=not progress, desc="sweep", leave=True)
    try:
        for rows in _execute(tasks, client, workers):
            table.add(rows)
            bar.update(len(rows))
            summary.done += len(rows)
            summary.diverged += sum(row["diverged"] for row in rows)
            summary.failed += sum(bool(row["error"]) and not row["diverged"] for row in rows)
            if table.due():
                table.write()
    except KeyboardInterrupt:
        summary.interrupted = True
        table.write()
        bar.close()
        raise
    bar.close()
    table.write(final=True)
    return summary


def local_cluster(workers: int):
    """A Dask LocalCluster of ``workers`` processes of one thread, every server of it (the
    scheduler, the workers, their HTTP endpoints) on 127.0.0.1 and free ports."""
    import dask
    from dask.distributed import LocalCluster
    # the workers' statistical profiler samples their stacks every 10 ms: 2-3 % of a
    # sweep's time (bench/sweep.py), for a profile that nobody reads here
    with dask.config.set({"distributed.worker.profile.enabled": False}):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            host="127.0.0.1", scheduler_port=0, dashboard_address="127.0.0.1:0",
                            worker_dashboard_address="127.0.0.1:0", silence_logs=50)


def _task_key(task) -> str:
    text = json.dumps([[index, item.key] for index, item in task])
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def _execute(tasks, client, workers: int):
    """Yield each task's rows as it completes: serially, on the caller's client, or on a
    LocalCluster of ``workers`` made here."""
    if not tasks:
        return
    if client is None and workers == 0:
        for task in tasks:
            yield run_task(task)
        return
    from dask.distributed import Client, as_completed
    cluster = None
    if client is None:
        cluster = local_cluster(workers)
        own = client = Client(cluster)
    else:
        own = None
    try:
        # a task's key names its content: the same runs give the same rows on any worker
        futures = [client.submit(run_task, task, key=f"arm-motion-sweep-{_task_key(task)}")
                   for task in tasks]
        try:
            for future in as_completed(futures):
                yield future.result()
        finally:
            client.cancel(futures)
    finally:
        if own is not None:
            own.close()
        if cluster is not None:
            cluster.close()


# ----------------------------------------------------------------------------------------------
# Report


def report(out: str | Path) -> list[Path]:
    """Plots of a sweep's table (PNG) in DIR, and DIR/report.md; returns the figure paths."""
    from arm_motion import sweep_plots
    return sweep_plots.report(Path(out))
