"""The orchestrator: one run of the suite, over DDS (three node processes and a recorder) or
in process, then metrics, plots and a report from what was recorded.

Over DDS every child gets a fresh ROS_DOMAIN_ID (unless one is set) and
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, is watched while it runs, and is ended by PID
(SIGINT, then SIGTERM, then SIGKILL). A node that fails ends the run with its last log lines.
"""
from __future__ import annotations

import json
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import numpy as np
import yaml

from arm_loop.settings import HOLDS, LoopSettings, SettingsError, follow
from arm_model import Robot
from arm_model.description import read_yaml
from arm_model.paths import ConfigFileNotFound, resolve_config_path
from arm_motion.processes import (NodeProcess, command, fresh_domain_id, ros_environment,
                                  share_one_cpu)
from arm_motion.schemas import SCHEMAS
from arm_ros import contract
from arm_ros.params import ParameterError, by_name, check_all, defaults

TRANSPORTS = ("dds", "inproc")
RECORDER = contract.RECORDER
_START_TIMEOUT_S = 60.0  # wall s for a node to come up (first numba compile included)

# ``arm-motion run``'s flags that set a node parameter: flag -> (node, parameter). One rule:
# a flag given on the command line, then the parameter file, then the schema's default.
FLAGS = {
    "scenario": (contract.PLANNER, "scenario_file"),
    "controller": (contract.CONTROLLER, "control_law"),
    "spline": (contract.PLANNER, "spline"),
    "mode": (contract.SIMULATOR, "mode"),
    "robot": (contract.SIMULATOR, "robot_description_file"),
    "controller_robot": (contract.CONTROLLER, "robot_description_file"),
    "points_per_segment": (contract.PLANNER, "points_per_segment"),
    "duration": (contract.SIMULATOR, "duration"),
}


def flag_parameter(flag: str):
    """The schema Param a flag sets: its choices, range and check are the flag's."""
    node, name = FLAGS[flag]
    return by_name(SCHEMAS[node])[name]


class RunError(RuntimeError):
    """A run failed; the message names the node and carries its last log lines."""


@dataclass
class RunOptions:
    """What ``arm-motion run`` asks for. A flag left None is not given: the parameter file
    (``gains``, None = config/gains.yaml) decides, else the schema's default (see FLAGS)."""

    scenario: str | None = None
    controller: str | None = None
    spline: str | None = None
    mode: str | None = None
    transport: str = "dds"
    robot: str | None = None
    controller_robot: str | None = None
    gains: str | None = None
    out: str | None = None
    points_per_segment: int | None = None
    duration: float | None = None
    progress: bool = True
    plots: bool = True
    # zoh: the torque held over each period, as the nodes do; continuous: the law evaluated at
    # every integrator stage, the paper's continuous-time Simulink set-up (in process only)
    hold: str = "zoh"
    # a live 3D view of the run (arm-motion view --live) served on view_host:view_port while it
    # runs (over DDS only); None: no viewer
    view_port: int | None = None
    view_host: str = "127.0.0.1"

    def __post_init__(self):
        for flag in FLAGS:
            value = getattr(self, flag)
            if value is not None:
                try:
                    setattr(self, flag, flag_parameter(flag).check(value))
                except ParameterError as error:
                    raise ValueError(f"--{flag.replace('_', '-')}: {error}") from None
        for name, allowed in (("transport", TRANSPORTS), ("hold", HOLDS)):
            value = getattr(self, name)
            if value not in allowed:
                raise ValueError(f"--{name}: expected one of {', '.join(allowed)}, got {value!r}")
        if self.view_port is not None and self.transport != "dds":
            raise ValueError("--view needs --transport dds (the live view reads the topics)")
        if self.hold == "continuous" and self.transport != "inproc":
            raise ValueError("--hold continuous needs --transport inproc (nodes exchange "
                             "sampled commands)")


@dataclass
class RunResult:
    """out_dir: what the run wrote; metrics: metrics.json; tracking: the states and the
    reference per step (``arm_bag.Tracking``: from the bag over DDS, from the loop in
    process); bag: the bag directory (DDS); plots: name -> PNG path."""

    out_dir: Path
    metrics: dict
    bag: Path | None = None
    plots: dict = field(default_factory=dict)
    tracking: object = None


# ----------------------------------------------------------------------------------------------
# Preparing a run


@dataclass
class Prepared:
    options: RunOptions
    settings: LoopSettings  # the closed loop both transports run
    scenario: object
    plan: object
    parameters: dict  # node section -> ros__parameters
    out_dir: Path
    notes: list = field(default_factory=list)  # overrides, said once at the start

    @property
    def plant_robot(self) -> Robot:
        return self.settings.plant.robot

    @property
    def controller_robot(self) -> Robot:
        return self.settings.controller.robot

    def value(self, flag: str):
        """The value in force of a FLAGS parameter."""
        node, name = FLAGS[flag]
        return self.parameters[node][name]


def gains_path(path: str | None) -> Path:
    """The parameter file: the suite's one file rule (``arm_model.paths``), default
    config/gains.yaml."""
    try:
        return resolve_config_path(path or "", "gains.yaml")
    except ConfigFileNotFound as error:
        raise ValueError(f"--gains: {error}") from None


def load_gains(path: str | None, n: int | None = None) -> dict:
    """The ROS parameter file as {node section: parameters}, each value checked against its
    node's schema (``arm_motion.schemas``) and normalised (an int for a float becomes a float);
    errors name the file, the node and the key, before any node starts. ``n``: the model's
    joints, for the per-joint arrays."""
    source = gains_path(path)
    data = read_yaml(source)
    if not isinstance(data, dict):
        raise ValueError(f"{source}: expected a mapping of node names to ros__parameters")
    sections = {}
    for node, body in data.items():
        if node not in SCHEMAS:
            raise ValueError(f"{source}: {node}: expected one of the nodes "
                             f"{', '.join(SCHEMAS)}")
        if not isinstance(body, dict) or not isinstance(body.get("ros__parameters"), dict):
            raise ValueError(f"{source}: {node}.ros__parameters: expected a mapping")
        sections[node] = check_all(SCHEMAS[node], body["ros__parameters"], n,
                                   where=f"{source}: {node}.ros__parameters.")
    return sections


def run_parameters(options: RunOptions, given: dict, source: str) -> tuple[dict, list[str]]:
    """Every node's parameters for a run, and the notes to say once: the schema's defaults,
    then the file's values (``given``, from ``source``), then the flags given; a parameter
    that follows another's (``Param.follows``) takes its value. A flag that overrides the
    file, and a file whose follower disagrees with what it follows, are noted."""
    parameters = {node: {**defaults(schema), **given.get(node, {})}
                  for node, schema in SCHEMAS.items()}
    notes = []
    for flag, (node, name) in FLAGS.items():
        value = getattr(options, flag)
        if value is None:
            continue
        in_file = given.get(node, {}).get(name)
        # a file that says the default (config/gains.yaml says every one) chose nothing
        if in_file is not None and in_file != value and in_file != flag_parameter(flag).default:
            notes.append(f"--{flag.replace('_', '-')} {value} overrides {node}.{name} = "
                         f"{in_file!r} of {source}")
        parameters[node][name] = value
    # --robot alone: the controller's model is the plant's, unless the file names its own
    controller = parameters[contract.CONTROLLER]
    if options.robot is not None and options.controller_robot is None and \
            not controller["robot_description_file"]:
        controller["robot_description_file"] = options.robot
    for node, name in follow(parameters):
        leader = by_name(SCHEMAS[node])[name].follows
        in_file = given.get(node, {}).get(name)
        if in_file is not None and in_file != _value_in(given, leader, in_file):
            notes.append(f"{node}.{name} = {in_file!r} of {source} follows {leader} = "
                         f"{parameters[node][name]!r} in a run")
    return parameters, notes


def _value_in(sections: dict, key: str, default):
    node, name = key.split(".")
    return sections.get(node, {}).get(name, default)


def prepare(options: RunOptions) -> Prepared:
    """Load robots and scenario, plan it, and build the three nodes' parameters and the
    loop settings they describe (both transports run that one value)."""
    from arm_planner.planner import make_plan
    from arm_planner.scenario import load_scenario, resolve

    source = gains_path(options.gains)
    given = load_gains(options.gains, _joints(options, source))
    parameters, notes = run_parameters(options, given, str(source))
    planner = parameters[contract.PLANNER]
    sim = parameters[contract.SIMULATOR]
    ctl = parameters[contract.CONTROLLER]
    if options.transport == "inproc" and sim["mode"] == "realtime":
        raise ValueError(f"{contract.SIMULATOR}.mode: realtime needs --transport dds (in "
                         f"process every state is answered at once: no wall-clock loop)")
    for node, values in parameters.items():  # file parameters: one rule, given in full
        if values.get("robot_description_file"):
            values["robot_description_file"] = str(_file(values["robot_description_file"],
                                                         f"{node}.robot_description_file"))
    scenario_path = resolve(planner["scenario_file"])
    planner["scenario_file"] = sim["scenario_file"] = str(scenario_path)
    try:
        plant_robot = Robot.from_yaml(resolve_config_path(sim["robot_description_file"],
                                                          "robot.yaml"))
        controller_robot = Robot.from_yaml(resolve_config_path(ctl["robot_description_file"],
                                                               "robot.yaml"))
    except ConfigFileNotFound as error:
        raise ValueError(str(error)) from None
    scenario = load_scenario(scenario_path, controller_robot)
    plan = make_plan(scenario, controller_robot, planner["spline"],
                     planner["points_per_segment"])
    if not sim["duration"]:  # 0 = forever for a node; a run lasts its plan
        sim["duration"] = float(plan.duration)
    # the run's own start-up: the bag must miss nothing
    planner["wait_for_readers"] = [RECORDER]
    ctl.update(wait_for_trajectory=True, wait_for_readers=[RECORDER])
    sim["wait_for_readers"] = [RECORDER]
    # the run's clocks, as a ROS simulation has them: the nodes' clocks follow /clock, whose
    # source is the simulator (the recorder's log times are the file's choice: wall by default)
    planner["use_sim_time"] = ctl["use_sim_time"] = True
    sim["use_sim_time"] = False
    try:
        settings = LoopSettings.from_parameters(sim, ctl, hold=options.hold,
                                                plant_robot=plant_robot,
                                                controller_robot=controller_robot)
        from arm_loop.run import check
        warnings = check(settings, plan.trajectory, planner["start_delay"])
        if options.transport == "inproc":  # over DDS the controller node says them
            notes += [f"{contract.CONTROLLER}: {text}" for text in warnings]
    except SettingsError as error:
        raise ValueError(f"{source}: {error}") from None

    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    out_dir = Path(options.out) if options.out else \
        Path("runs") / f"{scenario.name}-{ctl['control_law']}-{stamp}"
    # the recorder writes /tf for the plant's URDF joints
    parameters[RECORDER].update(output=str(out_dir / "bag"),
                                robot_description_file=sim["robot_description_file"])
    return Prepared(options, settings, scenario, plan, parameters, out_dir, notes)


def _joints(options: RunOptions, source: Path) -> int | None:
    """The controller model's joint count, for the per-joint lists of the parameter file
    (its errors then say how many are expected); None when that model cannot be read yet
    (the full check of the file and of the robot says why)."""
    try:
        file = read_yaml(source)[contract.CONTROLLER]["ros__parameters"].get(
            "robot_description_file") or ""
    except (TypeError, KeyError, AttributeError, ValueError):
        file = ""
    value = options.controller_robot or (file if isinstance(file, str) and file else
                                         options.robot) or ""
    try:
        return Robot.from_yaml(resolve_config_path(value, "robot.yaml")).n
    except (ValueError, OSError):
        return None


def _file(value: str, where: str) -> Path:
    try:
        return resolve_config_path(value)
    except ConfigFileNotFound as error:
        raise ValueError(f"{where}: {error}") from None


def write_parameters(prepared: Prepared, path: Path) -> Path:
    document = {section: {"ros__parameters": values}
                for section, values in prepared.parameters.items()}
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


# ----------------------------------------------------------------------------------------------
# Running


class _Interrupted(Exception):
    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _raise_interrupted(signum, _frame):
    raise _Interrupted(signum)


def run(options: RunOptions) -> RunResult:
    """One run; writes the output directory and returns its metrics. Raises RunError."""
    prepared = prepare(options)
    for note in prepared.notes:
        print(f"arm-motion: {note}", file=sys.stderr, flush=True)
    prepared.out_dir.mkdir(parents=True, exist_ok=True)
    write_parameters(prepared, prepared.out_dir / "parameters.yaml")
    if options.transport == "inproc":
        tracking, planned = _run_inproc(prepared)
        bag = None
    else:
        bag = _run_dds(prepared)
        tracking, planned = None, None
    return _report(prepared, tracking, planned, bag)


def _run_inproc(prepared: Prepared):
    from arm_bag import Tracking
    from arm_loop.run import run_closed_loop
    from arm_loop.warmup import LOOP
    from arm_model.warmup import announce

    say = (lambda text: print(f"arm-motion: {text}", file=sys.stderr, flush=True))
    with announce(say, LOOP, "the in-process closed loop"):
        result = run_closed_loop(prepared.settings, prepared.plan.trajectory,
                                 trajectory_start=prepared.parameters[contract.PLANNER][
                                     "start_delay"])
    if result.divergence is not None:
        raise RunError(f"the plant diverged: {result.divergence}")
    # as /joint_states reports it: the torque applied over the period that just ended
    effort = np.vstack([np.zeros((1, prepared.plant_robot.n)), result.tau_applied[:-1]])
    tracking = Tracking(t=result.t, joint_names=prepared.plant_robot.joint_names, q=result.q,
                        qd=result.qd, tau=effort, q_d=result.q_d, qd_d=result.qd_d,
                        qdd_d=result.qdd_d)
    planned = None
    if prepared.scenario.kind == "cartesian":
        planned = np.array([prepared.controller_robot.fkine(q)[:3, 3]
                            for q in prepared.plan.trajectory.positions])
    return tracking, planned


def _run_dds(prepared: Prepared) -> Path:
    options = prepared.options
    out = prepared.out_dir
    params_file = out / "parameters.yaml"
    bag_path = Path(prepared.parameters[RECORDER]["output"])
    if bag_path.exists():
        raise RunError(f"{bag_path} exists already: choose another --out")
    domain = int(os.environ["ROS_DOMAIN_ID"]) if os.environ.get("ROS_DOMAIN_ID") else \
        fresh_domain_id()
    env = ros_environment(domain)
    logs = out / "logs"
    duration = float(prepared.parameters["arm_simulator"]["duration"])
    started: dict[str, NodeProcess] = {}

    def start(name):
        started[name] = NodeProcess(name, command(name, None, params_file), env, logs)
        return started[name]

    previous = {sig: signal.signal(sig, _raise_interrupted)
                for sig in (signal.SIGINT, signal.SIGTERM)}
    viewer = _start_viewer(options, env, logs) if options.view_port is not None else None
    try:
        # All four start at once: the nodes gate themselves (the controller waits for the
        # trajectory and for its readers, the simulator for its readers), so nothing is
        # published before the recorder listens.
        start("recorder")
        start("planner")
        start("controller")
        simulator = start("simulator")
        share_one_cpu([started["simulator"], started["controller"]],
                      [started["recorder"], started["planner"]] + ([viewer] if viewer else []))
        _supervise(simulator, started, duration, options.progress, domain)
    except _Interrupted as interrupt:
        _shutdown(started)
        raise RunError(f"interrupted by {interrupt}: every node ended; the bag holds what was "
                       f"recorded until then ({bag_path})") from None
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if viewer is not None:
            viewer.stop()
    failures = _shutdown(started)
    if failures:
        raise RunError(failures)
    return bag_path


def _start_viewer(options: RunOptions, env: dict, logs: Path) -> NodeProcess:
    """``arm-motion view --live`` on the run's domain, up (its URL printed) before any node
    starts, so that it sees the run from its first state."""
    url = f"http://{options.view_host}:{options.view_port}/"
    viewer = NodeProcess("viewer", [sys.executable, "-m", "arm_motion", "view", "--live",
                                    "--host", options.view_host,
                                    "--port", str(options.view_port)], env, logs)
    if not viewer.wait_for_log(url, _START_TIMEOUT_S):
        viewer.stop()
        raise RunError(f"the viewer did not start on {url}; its last lines:\n"
                       f"{viewer.log_tail()}")
    print(f"live view of the run: {url}", flush=True)
    return viewer


def _check_alive(started: dict, exclude=("simulator",)) -> None:
    for name, proc in started.items():
        if name in exclude:
            continue
        code = proc.poll()
        if code is not None:
            _shutdown(started)
            raise RunError(f"{name} exited with code {code} during the run; its last lines:\n"
                           f"{proc.log_tail()}")


def _supervise(simulator: NodeProcess, started: dict, duration: float, progress: bool,
               domain: int) -> None:
    """Wait for the simulator to reach its duration, watching every node; a progress bar in
    sim time, read from the simulator's /clock."""
    if progress:
        from arm_model.warmup import COMPILING
        from arm_ros.clock import ClockWatcher
    clock = ClockWatcher(domain) if progress else None
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=duration, unit="s", desc="sim time", leave=False,
                   bar_format="{desc} {n:.2f}/{total:.2f} s |{bar}| {elapsed}")
    wall_limit = time.monotonic() + _START_TIMEOUT_S + 30.0 * max(duration, 1.0)
    try:
        while True:
            code = simulator.wait(0.1 if clock is None else 0.0)
            if clock is not None:
                now = clock.spin(0.1)
                if bar is not None and now is not None:
                    bar.update(min(now, duration) - bar.n)
            if bar is not None and not bar.n:  # why sim time stands still at a first start
                desc = COMPILING if COMPILING in simulator.log_tail(1) else "sim time"
                if bar.desc != desc:
                    bar.set_description_str(desc)
            if code is not None:
                if code != 0:
                    _shutdown(started)
                    raise RunError(f"simulator exited with code {code}; its last lines:\n"
                                   f"{simulator.log_tail()}")
                return
            _check_alive(started)
            if time.monotonic() > wall_limit:
                _shutdown(started)
                raise RunError(f"the run took longer than its wall-clock limit; simulator's last "
                               f"lines:\n{simulator.log_tail()}")
    finally:
        if bar is not None:
            bar.close()
        if clock is not None:
            clock.close()


def _shutdown(started: dict) -> str:
    """End every child by PID: the simulator first (so nothing steps on under a timeout policy
    while the rest goes), the recorder last so it records to the end; returns failures."""
    failures = []
    order = sorted(started, key=("simulator", "controller", "planner", "recorder").index)
    for name in order:
        proc = started[name]
        if name == "recorder":
            time.sleep(0.3)  # let the last messages in flight arrive
        already = proc.poll()
        code = proc.stop()
        if already is None and code not in (0, -signal.SIGINT, 130):
            failures.append(f"{name} did not end cleanly (exit code {code}); its last lines:\n"
                            f"{proc.log_tail()}")
    return "\n".join(failures)


# ----------------------------------------------------------------------------------------------
# Results


def _report(prepared: Prepared, tracking, planned, bag: Path | None) -> RunResult:
    from arm_bag import join_tracking, planned_positions, read_bag
    from arm_report.metrics import compute_metrics

    if bag is not None:
        recorded = read_bag(bag)
        tracking = join_tracking(recorded)
        planned = planned_positions(recorded)
    metrics = compute_metrics(tracking.t, tracking.q, tracking.q_d, tracking.tau,
                              prepared.plant_robot, tracking.joint_names)
    options = prepared.options
    metrics["run"] = {"scenario": prepared.scenario.name,
                      "controller": prepared.value("controller"),
                      "spline": prepared.value("spline"), "mode": prepared.value("mode"),
                      "transport": options.transport, "hold": options.hold,
                      "time_scale": prepared.plan.time_scale}
    out = prepared.out_dir
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    plots = {}
    if options.plots:
        from arm_report.plots import plot_run
        title = (f"{prepared.scenario.name} {prepared.value('controller').upper()} "
                 f"({prepared.value('spline')})")
        plots = plot_run(tracking, prepared.plant_robot, out, planned, title)
    (out / "report.md").write_text(run_report(metrics, plots, bag))
    return RunResult(out, metrics, bag, plots, tracking)


def run_report(metrics: dict, plots: dict, bag: Path | None) -> str:
    run = metrics["run"]
    lines = [f"# {run['scenario']}: {run['controller'].upper()}, {run['spline']} spline, "
             f"{run['mode']} over {run['transport']}", "",
             f"{metrics['samples']} samples over {metrics['duration_s']:.3f} s of sim time.", "",
             "| joint | RMS error deg | max abs error deg | final error deg | max abs torque N m |",
             "|---|---|---|---|---|"]
    for k, name in enumerate(metrics["joint_names"]):
        lines.append(f"| {name} | {metrics['rms_error_deg'][k]:.3e} | "
                     f"{metrics['max_abs_error_deg'][k]:.3e} | {metrics['final_error_deg'][k]:.3e} "
                     f"| {metrics['max_abs_torque_nm'][k]:.3f} |")
    cart = metrics.get("cartesian")
    if cart:
        p, o = cart["position_error_m"], cart["orientation_error_deg"]
        lines += ["", f"Flange position error: RMS {p['rms']:.3e} m, max {p['max']:.3e} m, "
                  f"final {p['final']:.3e} m.",
                  f"Flange orientation error: RMS {o['rms']:.3e} deg, max {o['max']:.3e} deg, "
                  f"final {o['final']:.3e} deg."]
    if bag is not None:
        lines += ["", f"Bag (rosbag2, MCAP): `{bag.name}/`."]
    if plots:
        lines += [""] + [f"![{name}]({name})" for name in plots]
    return "\n".join(lines) + "\n"
