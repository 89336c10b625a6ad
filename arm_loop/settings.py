"""One closed-loop run's settings as one frozen value, ROS-free: ``LoopSettings``.

Everything that changes what the closed loop computes, and nothing else: the plant's side
(``PlantSettings``: the loop parameters of ``arm_simulator``'s schema) and the controller's
side (``ControllerSettings``: those of ``arm_controller``'s), plus how the command is held
over a period. The two sides' fields are generated from the node schemas
(``arm_sim.parameters``, ``arm_control.parameters``: every ``Param`` with ``loop=True``), so
a setting has one name, one default, one range and one check wherever it travels: a node
parameter, ``arm-motion run``, ``run_closed_loop`` and a sweep axis. Names shared by the two
nodes with different meanings are told apart by the side they sit on: ``plant.wrench`` is
the wrench the flange exerts, ``controller.wrench`` the one CTC is told of.

A file parameter becomes content here: the robot descriptions are ``arm_model.Robot``
values (never paths) and the plant's ``scenario_file`` is resolved into its
``initial_positions``, so a settings value means the same on any machine of a cluster and
``digest()`` changes when a file's content does. The trajectory to follow is not a setting:
it enters ``run_closed_loop`` beside the settings.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import Any

import numpy as np

from arm_control.laws import sampling_problems
from arm_control.parameters import SCHEMA as CONTROLLER_SCHEMA
from arm_planner.parameters import SCHEMA as PLANNER_SCHEMA
from arm_ros import contract
from arm_ros.params import ParameterError, Param, Schema, by_name, defaults
from arm_sim.parameters import SCHEMA as SIMULATOR_SCHEMA

# the schemas of the nodes of the loop and of what it follows, by node name
NODE_SCHEMAS: dict[str, Schema] = {contract.PLANNER: PLANNER_SCHEMA,
                                   contract.CONTROLLER: CONTROLLER_SCHEMA,
                                   contract.SIMULATOR: SIMULATOR_SCHEMA}

# zoh: the command held over each period, as the nodes do; continuous: the law re-evaluated
# at every integrator stage, the paper's continuous-time Simulink set-up (in process only)
HOLDS = ("zoh", "continuous")
# file parameters: resolved into content by from_parameters, not fields of the value
_FILES = {"robot_description_file", "scenario_file"}
# the controller's copies of the loop's rate and mode, for its sampled-stability check: in a
# run they follow the plant's (one setting, one value), so the value holds them once
_FOLLOWERS = {p.name for p in CONTROLLER_SCHEMA if p.follows.startswith("arm_simulator.")}


def follow(parameters: dict) -> list[tuple[str, str]]:
    """Give every follower (``Param.follows``) its leader's value in ``parameters``
    ({node name: {parameter: value}}), in place: one setting has one value across the nodes
    of a run. Returns the (node, parameter) of the followers whose value changed."""
    changed = []
    for node, schema in NODE_SCHEMAS.items():
        for param in schema:
            if param.follows and node in parameters:
                leader, name = param.follows.split(".")
                value = parameters[leader][name]
                if parameters[node].get(param.name) != value:
                    changed.append((node, param.name))
                parameters[node][param.name] = value
    return changed


class SettingsError(ValueError):
    """Settings that cannot run: the message names the setting (``plant.x``/``controller.x``)
    and what was expected."""


def _frozen(value):
    return tuple(value) if isinstance(value, list) else value


def _side(name: str, schema: Schema, skip: set, doc: str):
    """A frozen dataclass with a ``robot`` and one field per loop parameter of ``schema``
    (its default the schema's, arrays as tuples); its values are checked by the schema."""
    fields = [("robot", Any)]
    fields += [(p.name, Any, dataclasses.field(default=_frozen(p.default)))
               for p in schema if p.loop and p.name not in skip]
    cls = dataclasses.make_dataclass(name, fields, frozen=True, namespace={
        "__doc__": doc, "__post_init__": _check_side, "_schema": by_name(schema)})
    # pickled by reference, as a class written here would be (a Dask task carries settings)
    cls.__module__ = __name__
    return cls


def _check_side(self) -> None:
    """Every field through its parameter's check (sized by the robot's joints); a per-joint
    field left at the six-joint default of the schema is taken per joint for any n."""
    n = self.robot.n
    side = type(self).__name__.removesuffix("Settings").lower()
    for f in dataclasses.fields(self):
        if f.name == "robot":
            continue
        param: Param = self._schema[f.name]
        value = getattr(self, f.name)
        if isinstance(value, np.ndarray):
            value = tuple(value.tolist())
        if param.per_joint and value == _frozen(param.default) and len(value) not in (0, n) \
                and len(set(value)) == 1:
            value = (value[0],) * n
        try:
            checked = param.check(list(value) if isinstance(value, tuple) else value, n)
        except ParameterError as error:
            raise SettingsError(f"{side}.{error}") from None
        object.__setattr__(self, f.name, _frozen(checked))


PlantSettings = _side(
    "PlantSettings", SIMULATOR_SCHEMA, _FILES,
    "The plant's side of a run: ``robot`` (an ``arm_model.Robot``, the plant's own "
    "description) and the loop parameters of ``arm_simulator`` (``arm_sim.parameters``), "
    "their names, units and defaults; ``initial_positions`` () = zeros.")
ControllerSettings = _side(
    "ControllerSettings", CONTROLLER_SCHEMA, _FILES | _FOLLOWERS,
    "The controller's side of a run: ``robot`` (its own model, which may differ from the "
    "plant's) and the loop parameters of ``arm_controller`` (``arm_control.parameters``); "
    "its rate and loop mode are the plant's.")


@dataclasses.dataclass(frozen=True)
class LoopSettings:
    """A closed-loop run: ``plant`` (PlantSettings), ``controller`` (ControllerSettings) and
    ``hold`` (zoh | continuous, see HOLDS)."""

    plant: Any
    controller: Any
    hold: str = "zoh"

    def __post_init__(self):
        if self.hold not in HOLDS:
            raise SettingsError(f"hold: expected one of {list(HOLDS)}, got {self.hold!r}")
        if self.controller.robot.n != self.plant.robot.n:
            raise SettingsError(f"controller.robot: expected {self.plant.robot.n} joints as the "
                                f"plant's, got {self.controller.robot.n}")
        if self.hold == "continuous" and (self.command_delay or self.plant.integrator != "rk4"):
            raise SettingsError("hold: 'continuous' needs plant.integrator 'rk4' and "
                                "plant.mode 'lockstep'")

    @property
    def command_delay(self) -> int:
        """Periods between a state and the command that answers it acting: 0 in lockstep,
        1 in realtime (as on an idle machine)."""
        return 0 if self.plant.mode == "lockstep" else 1

    @property
    def steps(self) -> int:
        """States the run answers, t = 0 .. duration: as many as the simulator node publishes."""
        return int(round(self.plant.duration * self.plant.rate_hz)) + 1

    def sampling_problems(self) -> list[str]:
        """Why the controller's gains make this sampled loop diverge ([] = they do not), as
        the controller node checks at start."""
        c = self.controller
        return sampling_problems(c.robot, c.control_law, c.kp, c.kv, self.plant.rate_hz,
                                 self.plant.mode)

    def as_dict(self) -> dict:
        """The settings as plain data (robots by their ``digest``)."""
        def side(values):
            return {f.name: (getattr(values, f.name).digest() if f.name == "robot"
                             else _plain(getattr(values, f.name)))
                    for f in dataclasses.fields(values)}
        return {"plant": side(self.plant), "controller": side(self.controller),
                "hold": self.hold}

    def digest(self) -> str:
        """sha256 hex of the settings' content, robots included: a run's identity."""
        text = json.dumps(self.as_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def replace(self, plant: dict | None = None, controller: dict | None = None,
                **top) -> "LoopSettings":
        """A copy with some fields of either side (or ``hold``) changed, checked again."""
        return dataclasses.replace(
            self, plant=dataclasses.replace(self.plant, **(plant or {})),
            controller=dataclasses.replace(self.controller, **(controller or {})), **top)

    @classmethod
    def from_parameters(cls, simulator: dict | None = None, controller: dict | None = None, *,
                        hold: str = "zoh", plant_robot=None, controller_robot=None
                        ) -> "LoopSettings":
        """The settings of the nodes' parameters: ``simulator`` and ``controller`` map
        parameter names of ``arm_simulator`` and ``arm_controller`` to values (missing ones
        take the schema's default; parameters that are not loop parameters are ignored, as
        they do not change the states). The robot description files are loaded by the
        suite's one file rule unless ``plant_robot`` / ``controller_robot`` give the robots
        themselves; the plant starts where its ``scenario_file`` starts when
        ``initial_positions`` is empty, as the simulator node does. Raises SettingsError
        naming the parameter as ``plant.x`` / ``controller.x``."""
        sim = {**defaults(SIMULATOR_SCHEMA), **(simulator or {})}
        ctl = {**defaults(CONTROLLER_SCHEMA), **(controller or {})}
        plant_robot = plant_robot or _robot(sim["robot_description_file"], "plant")
        controller_robot = controller_robot or _robot(ctl["robot_description_file"],
                                                      "controller")
        if not sim["initial_positions"] and sim["scenario_file"]:
            sim["initial_positions"] = _scenario_start(sim["scenario_file"], plant_robot)
        plant = PlantSettings(plant_robot, **_loop_values(SIMULATOR_SCHEMA, sim, _FILES))
        told = ControllerSettings(controller_robot, **_loop_values(
            CONTROLLER_SCHEMA, ctl, _FILES | _FOLLOWERS))
        return cls(plant, told, hold)


def _loop_values(schema: Schema, values: dict, skip: set) -> dict:
    return {p.name: _frozen(values[p.name]) for p in schema
            if p.loop and p.name not in skip}


def _plain(value):
    if isinstance(value, tuple):
        return [_plain(x) for x in value]
    if isinstance(value, float):
        return value.hex()
    return value


def _robot(value: str, side: str):
    from arm_model import Robot
    from arm_model.paths import ConfigFileNotFound, resolve_config_path
    try:
        return Robot.from_yaml(resolve_config_path(value, "robot.yaml"))
    except ConfigFileNotFound as error:
        raise SettingsError(f"{side}.robot_description_file: expected an existing file, got "
                            f"{value!r} (looked for {error.places})") from None
    except ValueError as error:  # DescriptionError names the file and the key
        raise SettingsError(f"{side}.robot_description_file: {error}") from None


def _scenario_start(value: str, robot) -> list[float]:
    from arm_planner.scenario import start_positions
    try:
        return start_positions(value, robot)
    except ValueError as error:  # ScenarioError names the file and the key
        raise SettingsError(f"plant.scenario_file: {error}") from None
