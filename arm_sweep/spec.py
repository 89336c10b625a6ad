"""A sweep's spec: its axes (each a node parameter, checked by that parameter's schema, or a
setting of the sweep's own), validation with errors naming the file and key, and the
expansion into runs (the spec format: ``arm_sweep``)."""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from arm_loop.settings import HOLDS, NODE_SCHEMAS
from arm_ros import contract
from arm_ros.params import ParameterError, by_name

METHODS = ("sobol", "lhs")
N_JOINTS = 6  # the spec's per-joint lists are checked against the robot's n when it loads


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
        return by_name(NODE_SCHEMAS[self.parameter[0]])[self.parameter[1]] if self.parameter else None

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
    "effort_limits": Axis("bool", True),
}
BASE_ONLY = {
    "scenario": Axis("text", by_name(NODE_SCHEMAS[PLANNER])["scenario_file"].default),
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


