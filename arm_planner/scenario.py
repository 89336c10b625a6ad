"""Scenario files (``config/scenarios/*.yaml``): loading and validation with named errors.

Schema (SI units and radians, except keys ending in ``_deg``)::

    name: pick_place               # optional; default: the file's stem
    description: free text         # optional
    type: cartesian                # step | joint | cartesian
    duration: 7.0                  # s from the trajectory's time zero: how long a run lasts
                                   #   (>= the last waypoint's time; the rest is settling)
    limits:                        # optional
      acceleration: 20.0           # rad/s^2, one number or one per joint; default unlimited
      time_scaling: false          # true: slow the time scale uniformly until limits fit
      wrist_margin_deg: 5.0        # cartesian: least |q5| distance from the wrist singularity

    # type: step -- the paper's step test: the target is held from t = 0 (one point)
    initial_positions_deg: [...]   # or initial_positions (rad); optional, default all zero
    target_deg: [...]              # or target (rad)

    # type: joint -- joint via points; the arm starts at the first one
    waypoints:
      - {time: 0.0, positions_deg: [...]}        # or positions (rad)

    # type: cartesian -- flange poses in the base frame; the arm starts at the IK of the first
    ik_seed_deg: [...]             # or ik_seed (rad); optional (default zero): picks the branch
    profile: linear                # optional: linear (constant speed along each segment, the
                                   #   paper's division) or smooth (at rest at every waypoint)
    waypoints:
      - {time: 0.0, position: [x, y, z], zyz_deg: [phi, theta, psi]}
        # orientation: exactly one of zyz_deg, zyz (rad), quaternion_xyzw (unit, x y z w)

ZYZ angles are the paper's: R = Rz(phi) Ry(theta) Rz(psi).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from arm_model import IKError, Robot
from arm_model.paths import ConfigFileNotFound, resolve_config_path
from arm_model.yamlcheck import Reader
from arm_planner.cartesian import PROFILES, WRIST_MARGIN_RAD, CartesianPath
from arm_planner.errors import ScenarioError

SCENARIO_TYPES = ("step", "joint", "cartesian")
_TOP_KEYS = {"name", "description", "type", "duration", "limits"}
_TYPE_KEYS = {
    "step": {"initial_positions", "initial_positions_deg", "target", "target_deg"},
    "joint": {"waypoints"},
    "cartesian": {"waypoints", "ik_seed", "ik_seed_deg", "profile"},
}
_ORIENTATION_KEYS = ("zyz_deg", "zyz", "quaternion_xyzw")
# A quaternion must be a unit one to this tolerance (it is then normalised exactly).
_QUATERNION_NORM_TOLERANCE = 1e-6


@dataclass(frozen=True)
class LimitOptions:
    """Planner limit settings: acceleration (n,) rad/s^2 or None (unlimited); wrist margin rad."""

    acceleration: np.ndarray | None = None
    time_scaling: bool = False
    wrist_margin: float = WRIST_MARGIN_RAD


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario.

    kind: "step", "joint" or "cartesian". duration: s, the run length from time zero.
    initial_positions: (n,) rad, where the arm starts (the simulator's initial state).
    times: (k,) s waypoint times (a step: [0.0]).
    joint_waypoints: (k, n) rad for step (the target) and joint scenarios, else None.
    path: the CartesianPath of a cartesian scenario, else None.
    profile: how the flange moves along each segment ("linear" or "smooth", cartesian only).
    """

    name: str
    source: str
    kind: str
    duration: float
    initial_positions: np.ndarray
    times: np.ndarray
    joint_waypoints: np.ndarray | None
    path: CartesianPath | None
    limits: LimitOptions
    profile: str = "linear"

    @property
    def target(self) -> np.ndarray | None:
        """(n,) rad, the step's target; None for other kinds."""
        return self.joint_waypoints[0] if self.kind == "step" else None


def resolve(path_or_name: str | Path) -> Path:
    """The scenario file for a path or a bare name.

    ``step`` -> config/scenarios/step.yaml; a relative path resolves against config/
    (``scenarios/step.yaml``), then against the working directory; absolute paths as given.
    """
    text = str(path_or_name)
    if not text:
        raise ScenarioError("scenario: expected a file path or a scenario name, got ''")
    path = Path(text)
    if not path.is_absolute() and path.suffix == "" and len(path.parts) == 1:
        text = str(Path("scenarios") / f"{text}.yaml")
    try:
        return resolve_config_path(text)
    except ConfigFileNotFound as error:
        raise ScenarioError(f"{path_or_name}: scenario file not found (looked for "
                            f"{error.places})") from None


def load_scenario(path_or_name: str | Path, robot: Robot | None = None) -> Scenario:
    """Read and validate a scenario file for ``robot`` (default: the paper's arm).

    Raises ScenarioError naming the file, the key path (with the waypoint index) and the
    expected value. For a cartesian scenario, initial_positions = robot.ikine(first pose,
    ik_seed): the arm starts on the path.
    """
    path = resolve(path_or_name)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read file ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: not valid YAML ({exc})".replace("\n", " ")) from None
    return parse_scenario(data, robot or Robot.default(), str(path), default_name=path.stem)


def start_positions(path_or_name: str | Path, robot: Robot) -> list[float]:
    """Joint positions rad where a scenario starts: where the simulator starts the arm for the
    planner's scenario. Raises ScenarioError as load_scenario does."""
    return [float(x) for x in load_scenario(path_or_name, robot).initial_positions]


def parse_scenario(data: Any, robot: Robot, source: str = "<scenario>",
                   default_name: str = "scenario") -> Scenario:
    """Validate a parsed scenario document (see the module docstring for the schema)."""
    r = _Reader(source)
    if not isinstance(data, dict):
        r.fail("(top level)", "a mapping", data)
    kind = data.get("type")
    if kind not in SCENARIO_TYPES:
        r.fail("type", f"one of {list(SCENARIO_TYPES)}", kind)
    r.keys(data, "(top level)", _TOP_KEYS | _TYPE_KEYS[kind])
    name = data.get("name", default_name)
    if not isinstance(name, str) or not name:
        r.fail("name", "a non-empty string", name)
    if "duration" not in data:
        r.fail("duration", "the run length in s (key 'duration' is required)", show_got=False)
    duration = r.number(data["duration"], "duration", positive=True)
    limits = _limits(r, data.get("limits", {}), robot.n)

    path = None
    profile = data.get("profile", "linear")
    if profile not in PROFILES:
        r.fail("profile", f"one of {list(PROFILES)}", profile)
    if kind == "step":
        initial = r.angles(data, "initial_positions", robot.n, default=np.zeros(robot.n))
        target = r.angles(data, "target", robot.n)
        times, joints = np.zeros(1), target[None, :]
        for label, q in (("initial_positions", initial), ("target", target)):
            _within_position_limits(r, label, q, robot)
    else:
        waypoints = data.get("waypoints")
        if not isinstance(waypoints, list) or not waypoints:
            r.fail("waypoints", "a non-empty list of waypoints", waypoints)
        times = _times(r, waypoints)
        if kind == "joint":
            joints = np.array([r.angles(r.mapping(w, f"waypoints[{i}]", {"time"},
                                                  {"positions", "positions_deg"}),
                                        "positions", robot.n, prefix=f"waypoints[{i}].")
                               for i, w in enumerate(waypoints)])
            for i, q in enumerate(joints):
                _within_position_limits(r, f"waypoints[{i}].positions", q, robot)
            initial = joints[0].copy()
        else:
            joints = None
            path = CartesianPath(times, *_poses(r, waypoints))
            seed = r.angles(data, "ik_seed", robot.n, default=np.zeros(robot.n))
            try:
                initial = robot.ikine(path.pose(0), seed)
            except IKError as exc:
                r.fail("waypoints[0]", f"a reachable pose ({path.describe(0)}: {exc})",
                       show_got=False)
    if duration < times[-1]:
        r.fail("duration", f"a run length >= the last waypoint's time {times[-1]:.6g} s",
               duration)
    for array in (times, initial, joints):
        if array is not None:
            array.setflags(write=False)
    return Scenario(name, source, kind, duration, initial, times, joints, path, limits, profile)


def _limits(r: "_Reader", value: Any, n: int) -> LimitOptions:
    raw = r.mapping(value, "limits", set(), {"acceleration", "time_scaling", "wrist_margin_deg"})
    acceleration = raw.get("acceleration")
    if acceleration is not None:
        if isinstance(acceleration, (list, tuple)):
            acceleration = r.vector(acceleration, "limits.acceleration", n, positive=True)
        else:
            acceleration = np.full(n, r.number(acceleration, "limits.acceleration",
                                               positive=True))
    scaling = raw.get("time_scaling", False)
    if not isinstance(scaling, bool):
        r.fail("limits.time_scaling", "true or false", scaling)
    margin = r.number(raw.get("wrist_margin_deg", math.degrees(WRIST_MARGIN_RAD)),
                      "limits.wrist_margin_deg", minimum=0.0)
    if margin >= 90.0:
        r.fail("limits.wrist_margin_deg", "an angle below 90 deg", margin)
    return LimitOptions(acceleration, scaling, math.radians(margin))


def _times(r: "_Reader", waypoints: list) -> np.ndarray:
    times = []
    for i, w in enumerate(waypoints):
        if not isinstance(w, dict):
            r.fail(f"waypoints[{i}]", "a mapping with 'time' and the waypoint's values", w)
        if "time" not in w:
            r.fail(f"waypoints[{i}]", "key 'time' (s from the start)", show_got=False)
        t = r.number(w["time"], f"waypoints[{i}].time", minimum=0.0)
        if times and not t > times[-1]:
            r.fail(f"waypoints[{i}].time", f"a time greater than waypoints[{i - 1}].time = "
                   f"{times[-1]:.9g} s (strictly increasing)", w["time"])
        times.append(t)
    return np.array(times)


def _poses(r: "_Reader", waypoints: list) -> tuple[np.ndarray, Rotation]:
    positions, quaternions = [], []
    for i, w in enumerate(waypoints):
        path = f"waypoints[{i}]"
        r.mapping(w, path, {"time", "position"}, set(_ORIENTATION_KEYS))
        positions.append(r.vector(w["position"], f"{path}.position", 3))
        given = [k for k in _ORIENTATION_KEYS if k in w]
        if len(given) != 1:
            r.fail(path, f"exactly one orientation key of {list(_ORIENTATION_KEYS)}",
                   _Said(given or "none"))
        key = given[0]
        if key == "quaternion_xyzw":
            q = r.vector(w[key], f"{path}.{key}", 4)
            norm = float(np.linalg.norm(q))
            if abs(norm - 1.0) > _QUATERNION_NORM_TOLERANCE:
                r.fail(f"{path}.{key}", f"a unit quaternion (norm 1 +- "
                       f"{_QUATERNION_NORM_TOLERANCE:g})", _Said(f"{w[key]} with norm {norm:.9g}"))
            quaternions.append(q / norm)
        else:
            angles = r.vector(w[key], f"{path}.{key}", 3)
            rotation = Rotation.from_euler("ZYZ", angles, degrees=key.endswith("_deg"))
            quaternions.append(rotation.as_quat())
    return np.array(positions), Rotation.from_quat(quaternions)


def _within_position_limits(r: "_Reader", path: str, q: np.ndarray, robot: Robot) -> None:
    for j, (value, limits) in enumerate(zip(q, robot.position_limits)):
        if limits is not None and not limits[0] <= value <= limits[1]:
            r.fail(f"{path}[{j}] ({robot.joint_names[j]})",
                   f"a position within the joint limits [{limits[0]:.6g}, {limits[1]:.6g}] rad",
                   _Said(f"{value:.6g} rad ({math.degrees(value):.6g} deg)"))


class _Said(str):
    """A description of what was found, shown as is (a user's value is shown by its repr)."""

    def __repr__(self) -> str:
        return str(self)


class _Reader(Reader):
    """The project's YAML validator with the scenario's joint-angle keys (rad or _deg)."""

    def __init__(self, source: str):
        super().__init__(source, ScenarioError)

    def angles(self, data: dict, key: str, n: int, *, default: np.ndarray | None = None,
               prefix: str = "") -> np.ndarray:
        """Joint angles (n,) rad under ``key`` (rad) or ``key_deg`` (deg), exactly one of them."""
        given = [k for k in (key, f"{key}_deg") if k in data]
        if len(given) > 1:
            self.fail(f"{prefix}{key}", f"only one of '{key}' (rad) and '{key}_deg' (deg)",
                      show_got=False)
        if not given:
            if default is None:
                self.fail(f"{prefix}{key}", f"key '{key}' (rad) or '{key}_deg' (deg) with "
                          f"{n} joint angles", show_got=False)
            return default.copy()
        values = self.vector(data[given[0]], f"{prefix}{given[0]}", n)
        return np.radians(values) if given[0].endswith("_deg") else values
