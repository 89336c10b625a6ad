"""Closed-loop speed: lockstep over DDS (two processes) and in process, controller compute
time, and realtime lateness and latency at 1 kHz. Prints each figure with its target.

    .venv/bin/python bench/loop.py [--lockstep-seconds 10] [--realtime-seconds 30]

Run on an idle machine: the DDS figures are wall-clock and share the CPU with everything else.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from arm_control.controller import Controller
from arm_control.reference import JointTrajectory
from arm_model import Robot
from arm_motion.inproc import run_closed_loop
from arm_motion.processes import NodeProcess, command, fresh_domain_id, ros_environment

TARGET = np.deg2rad([30.0, -20.0, 40.0, 10.0, -30.0, 20.0])


def line(label: str, value: float, unit: str, target: float, better: str) -> None:
    ratio = value / target
    ok = ratio >= 1.0 if better == "higher" else ratio <= 1.0
    print(f"{label:<48} {value:>12,.1f} {unit:<9} target {'>=' if better == 'higher' else '<='} "
          f"{target:,.4g} {unit:<9} ratio {ratio:5.2f}  {'ok' if ok else 'MISSED'}")


def in_process(robot: Robot, seconds: float) -> None:
    trajectory = JointTrajectory(robot.joint_names, [0.0], [TARGET])
    run_closed_loop(robot, trajectory=trajectory, duration=0.2)  # load the compiled code
    start = time.perf_counter()
    run_closed_loop(robot, trajectory=trajectory, duration=seconds)
    wall = time.perf_counter() - start
    line("in process, CTC + RK4, steps/s", seconds * 1000.0 / wall, "steps/s", 20000.0, "higher")


def controller_compute(robot: Robot) -> None:
    for law in ("ctc", "pdg"):
        controller = Controller(robot, law)
        controller.set_trajectory(JointTrajectory(robot.joint_names, [0.0, 1.0],
                                                  [np.zeros(6), TARGET], [np.zeros(6)] * 2), 0.0)
        q, qd = np.full(6, 0.1), np.full(6, 0.05)
        samples = []
        for k in range(5000):
            start = time.perf_counter()
            controller.update(k * 1e-4, q, qd)
            samples.append(time.perf_counter() - start)
        print(f"{'controller compute per cycle, ' + law + ' (median, p99)':<48} "
              f"{statistics.median(samples) * 1e6:>12,.1f} us        "
              f"p99 {np.percentile(samples, 99) * 1e6:,.1f} us")


def _pair(tmp: Path, sim_parameters: dict, ctl_parameters: dict, timeout: float) -> dict:
    domain = fresh_domain_id()
    env = ros_environment(domain)
    stats = tmp / f"stats_{domain}.json"
    controller = NodeProcess("controller", command("controller", ctl_parameters), env, tmp)
    simulator = NodeProcess("simulator", command("simulator", {**sim_parameters,
                                                                "stats_file": str(stats)}),
                            env, tmp)
    try:
        code = simulator.wait(timeout)
        if code != 0:
            raise RuntimeError(f"simulator exit {code}: {simulator.log_tail()}")
    finally:
        simulator.stop()
        controller.stop()
    return json.loads(stats.read_text())


def lockstep_dds(tmp: Path, seconds: float) -> None:
    report = _pair(tmp, {"duration": seconds, "mode": "lockstep"},
                   {"publish_state": True}, 120.0 + 2 * seconds)
    rate = report["steps"] / report["wall_s"]
    line("lockstep over DDS, CTC + RK4, steps/s", rate, "steps/s", 2000.0, "higher")
    line(f"  wall time of a {seconds:g} s scenario at 1 kHz", report["wall_s"], "s",
         seconds / 2.0, "lower")
    report = _pair(tmp, {"duration": seconds, "mode": "lockstep"},
                   {"publish_state": False}, 120.0 + 2 * seconds)
    line("  same, controller publish_state = false", report["steps"] / report["wall_s"],
         "steps/s", 2000.0, "higher")


def realtime_dds(tmp: Path, seconds: float) -> None:
    report = _pair(tmp, {"duration": seconds, "mode": "realtime"},
                   {"loop_mode": "realtime"}, 120.0 + 2 * seconds)
    steps = report["steps"]
    line(f"realtime 1 kHz {seconds:g} s: late commands", 100.0 * report["late"] / steps, "%",
         0.1, "lower")
    print(f"{'  late / overruns / stale / steps':<48} {report['late']} / {report['overruns']} / "
          f"{report['stale']} / {steps}")
    for key, target in (("p50", None), ("p99", 600.0), ("max", None)):
        value = report.get(f"latency_{key}_us", float("nan"))
        if target is None:
            print(f"{'  state publish -> command receipt ' + key:<48} {value:>12,.1f} us")
        else:
            line(f"  state publish -> command receipt {key}", value, "us", target, "lower")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lockstep-seconds", type=float, default=10.0)
    parser.add_argument("--realtime-seconds", type=float, default=30.0)
    parser.add_argument("--inprocess-seconds", type=float, default=10.0)
    args = parser.parse_args(argv)
    robot = Robot.default()
    in_process(robot, args.inprocess_seconds)
    controller_compute(robot)
    with tempfile.TemporaryDirectory() as tmp:
        lockstep_dds(Path(tmp), args.lockstep_seconds)
        realtime_dds(Path(tmp), args.realtime_seconds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
