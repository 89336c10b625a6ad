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
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import numpy as np
import yaml

from arm_control.laws import LAWS
from arm_model import Robot, config_file
from arm_model.description import read_yaml
from arm_model.paths import resolve_config_path
from arm_motion.processes import (NodeProcess, command, fresh_domain_id, ros_environment,
                                  share_one_cpu)
from arm_motion.schemas import SCHEMAS
from arm_ros import contract
from arm_planner.spline import SPLINE_TYPES
from arm_ros.params import check_all, defaults
from arm_sim.loop import MODES as SIM_MODES

CONTROL_LAWS = LAWS
SPLINES = SPLINE_TYPES
MODES = SIM_MODES
TRANSPORTS = ("dds", "inproc")
HOLDS = ("zoh", "continuous")
RECORDER = contract.RECORDER
_START_TIMEOUT_S = 60.0  # wall s for a node to come up (first numba compile included)


class RunError(RuntimeError):
    """A run failed; the message names the node and carries its last log lines."""


@dataclass
class RunOptions:
    """What ``arm-motion run`` asks for. Files may be None (the shipped defaults)."""

    scenario: str = "pick_place"
    controller: str = "ctc"
    spline: str = "clamped"
    mode: str = "lockstep"
    transport: str = "dds"
    robot: str | None = None
    controller_robot: str | None = None
    gains: str | None = None
    out: str | None = None
    points_per_segment: int | None = None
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
        for name, allowed in (("controller", CONTROL_LAWS), ("spline", SPLINES),
                              ("mode", MODES), ("transport", TRANSPORTS), ("hold", HOLDS)):
            value = getattr(self, name)
            if value not in allowed:
                raise ValueError(f"--{name}: expected one of {', '.join(allowed)}, got {value!r}")
        if self.transport == "inproc" and self.mode == "realtime":
            raise ValueError("--mode realtime needs --transport dds (in process there is no wall "
                             "clock loop)")
        if self.view_port is not None and self.transport != "dds":
            raise ValueError("--view needs --transport dds (the live view reads the topics)")
        if self.hold == "continuous" and self.transport != "inproc":
            raise ValueError("--hold continuous needs --transport inproc (nodes exchange "
                             "sampled commands)")


@dataclass
class RunResult:
    out_dir: Path
    metrics: dict
    bag: Path | None = None
    plots: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------------------------
# Preparing a run


@dataclass
class Prepared:
    options: RunOptions
    plant_robot: Robot
    controller_robot: Robot
    scenario: object
    plan: object
    parameters: dict  # node section -> ros__parameters
    out_dir: Path


def _description_path(value: str | None) -> Path:
    """A robot description option: the suite's file rule (``arm_model.paths``)."""
    return resolve_config_path(value or "", "robot.yaml")


def load_gains(path: str | None, n: int | None = None) -> dict:
    """The ROS parameter file as {node section: parameters}, each value checked against its
    node's schema (``arm_motion.schemas``) and normalised (an int for a float becomes a float);
    errors name the file, the node and the key, before any node starts. ``n``: the model's
    joints, for the per-joint arrays."""
    source = Path(path).expanduser() if path else config_file("gains.yaml")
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


def prepare(options: RunOptions) -> Prepared:
    """Load robots and scenario, plan it, and build the three nodes' parameters."""
    from arm_planner.planner import DEFAULT_POINTS_PER_SEGMENT, make_plan
    from arm_planner.scenario import load_scenario, resolve

    plant_path = _description_path(options.robot)
    controller_path = _description_path(options.controller_robot or options.robot)
    plant_robot = Robot.from_yaml(plant_path)
    controller_robot = Robot.from_yaml(controller_path)
    scenario_path = resolve(options.scenario)
    scenario = load_scenario(scenario_path, controller_robot)
    gains = load_gains(options.gains, controller_robot.n)
    points = options.points_per_segment or gains.get("arm_planner", {}).get(
        "points_per_segment", DEFAULT_POINTS_PER_SEGMENT)
    plan = make_plan(scenario, controller_robot, options.spline, points)

    # every node's parameters: the schema's defaults, the file's values, then the run's own
    parameters = {node: {**defaults(schema), **gains.get(node, {})}
                  for node, schema in SCHEMAS.items()}
    rate = parameters["arm_simulator"]["rate_hz"]
    parameters["arm_planner"].update(
        scenario_file=str(scenario_path), spline=options.spline, points_per_segment=points,
        robot_description_file=str(controller_path), start_delay=0.0,
        wait_for_readers=[RECORDER])
    parameters["arm_controller"].update(
        control_law=options.controller, robot_description_file=str(controller_path),
        wait_for_trajectory=True, rate_hz=rate, loop_mode=options.mode,
        wait_for_readers=[RECORDER])
    parameters["arm_simulator"].update(
        mode=options.mode, robot_description_file=str(plant_path),
        initial_positions=[float(x) for x in scenario.initial_positions],
        duration=float(plan.duration), rate_hz=rate,
        wait_for_readers=[RECORDER])  # the bag must miss nothing

    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    out_dir = Path(options.out) if options.out else \
        Path("runs") / f"{scenario.name}-{options.controller}-{stamp}"
    # the recorder writes /tf for the plant's URDF joints
    parameters[RECORDER].update(output=str(out_dir / "bag"),
                                robot_description_file=str(plant_path))
    return Prepared(options, plant_robot, controller_robot, scenario, plan, parameters, out_dir)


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
    from arm_motion.bag import Tracking
    from arm_motion.inproc import run_closed_loop

    sim = prepared.parameters["arm_simulator"]
    ctl = prepared.parameters["arm_controller"]
    result = run_closed_loop(
        prepared.plant_robot, prepared.controller_robot, law=prepared.options.controller,
        kp=np.asarray(ctl["kp"], dtype=float), kv=np.asarray(ctl["kv"], dtype=float),
        trajectory=prepared.plan.trajectory, trajectory_start=0.0,
        # one step more than the duration: the simulator node also publishes (and the
        # controller answers) the state at t = duration
        rate_hz=float(sim["rate_hz"]), duration=float(sim["duration"]) + 1.0 / float(sim["rate_hz"]),
        initial_positions=np.asarray(sim["initial_positions"], dtype=float),
        substeps=sim["substeps"], hold=prepared.options.hold)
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
    import sys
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
    from arm_motion.bag import join_tracking, planned_positions, read_bag
    from arm_motion.metrics import compute_metrics

    if bag is not None:
        recorded = read_bag(bag)
        tracking = join_tracking(recorded)
        planned = planned_positions(recorded)
    metrics = compute_metrics(tracking.t, tracking.q, tracking.q_d, tracking.tau,
                              prepared.plant_robot, tracking.joint_names)
    options = prepared.options
    metrics["run"] = {"scenario": prepared.scenario.name, "controller": options.controller,
                      "spline": options.spline, "mode": options.mode,
                      "transport": options.transport, "hold": options.hold,
                      "time_scale": prepared.plan.time_scale}
    out = prepared.out_dir
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    plots = {}
    if options.plots:
        from arm_motion.plots import plot_run
        title = f"{prepared.scenario.name} {options.controller.upper()} ({options.spline})"
        plots = plot_run(tracking, prepared.plant_robot, out, planned, title)
    (out / "report.md").write_text(run_report(metrics, plots, bag))
    return RunResult(out, metrics, bag, plots)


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
