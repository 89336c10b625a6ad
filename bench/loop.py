"""Closed-loop speed: lockstep over DDS (two processes) and in process, controller compute
time, and realtime lateness and latency at 1 kHz. Prints each figure with its target, and
the references measured in the same run: a trivial DDS ping-pong (the transport's own limit)
and the machine's own 1 kHz timer lateness (the realtime loop cannot be less late than that).

    .venv/bin/python bench/loop.py [--lockstep-seconds 10] [--realtime-seconds 30]
                                   [--sim-time true|false]
    .venv/bin/python bench/loop.py --sim-time-ab 6 [--lockstep-seconds 5]

The simulator and controller run as the orchestrator runs them: on one CPU
(processes.share_one_cpu), the controller with use_sim_time true, so that it reads the
simulator's /clock (``--sim-time false``: as before issue 18, no /clock at all). Run on an
idle machine: the DDS figures are wall-clock. ``--sim-time-ab N`` measures only what the
controller's reading of /clock costs lockstep: N rounds of a lockstep pair with use_sim_time
false and true, alternated, each with a plain /clock reader on the other CPU (as a run's
recorder reads it, so the simulator publishes /clock in both), and the ratio per round.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from arm_control.controller import Controller
from arm_control.laws import LAWS
from arm_control.reference import JointTrajectory
from arm_model import Robot
from arm_loop import ControllerSettings, LoopSettings, PlantSettings, run_closed_loop
from arm_motion.processes import (NodeProcess, command, fresh_domain_id, loop_cpu,
                                  ros_environment, share_one_cpu)

TARGET = np.deg2rad([30.0, -20.0, 40.0, 10.0, -30.0, 20.0])


def line(label: str, value: float, unit: str, target: float, better: str) -> None:
    ratio = value / target
    ok = ratio >= 1.0 if better == "higher" else ratio <= 1.0
    print(f"{label:<48} {value:>12,.1f} {unit:<9} target {'>=' if better == 'higher' else '<='} "
          f"{target:,.4g} {unit:<9} ratio {ratio:5.2f}  {'ok' if ok else 'MISSED'}")


def load(label: str) -> None:
    """The machine's load average: every figure here is wall-clock on shared cores."""
    one, five, fifteen = os.getloadavg()
    print(f"{'load average (1/5/15 min), ' + label:<48} {one:>12.2f} {five:.2f} {fifteen:.2f}")


def in_process(robot: Robot, seconds: float) -> None:
    trajectory = JointTrajectory(robot.joint_names, [0.0], [TARGET])
    run_closed_loop(LoopSettings(PlantSettings(robot, duration=0.2), ControllerSettings(robot)),
                    trajectory)  # load the compiled code
    start = time.perf_counter()
    run_closed_loop(LoopSettings(PlantSettings(robot, duration=seconds),
                                 ControllerSettings(robot)), trajectory)
    wall = time.perf_counter() - start
    line("in process, CTC + RK4, steps/s", seconds * 1000.0 / wall, "steps/s", 20000.0, "higher")


def controller_compute(robot: Robot) -> None:
    for law in LAWS:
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


def _pair(tmp: Path, sim_parameters: dict, ctl_parameters: dict, timeout: float,
          one_cpu: bool = True, clock_reader: bool = False) -> dict:
    """Run simulator + controller to the simulator's end (with a /clock reader on the other
    CPUs if asked); the simulator's stats_file as a dict."""
    domain = fresh_domain_id()
    env = ros_environment(domain)
    stats = tmp / f"stats_{domain}.json"
    ctl_parameters = {**CONTROLLER, **ctl_parameters}
    others = [NodeProcess("clock_reader", [sys.executable, os.path.abspath(__file__),
                                           "--clock-reader", str(timeout)], env, tmp)
              ] if clock_reader else []
    controller = NodeProcess("controller", command("controller", ctl_parameters), env, tmp)
    simulator = NodeProcess("simulator", command("simulator", {**sim_parameters,
                                                                "stats_file": str(stats)}),
                            env, tmp)
    if one_cpu:
        share_one_cpu([simulator, controller], others)
    try:
        code = simulator.wait(timeout)
        if code != 0:
            raise RuntimeError(f"simulator exit {code}: {simulator.log_tail()}")
    finally:
        simulator.stop()
        controller.stop()
        for other in others:
            other.stop()
    return json.loads(stats.read_text())


def sim_time_ab(tmp: Path, rounds: int, seconds: float) -> None:
    """Lockstep steps/s with the controller's use_sim_time false and true, alternated; a
    /clock reader stands in for the run's recorder in both."""
    rates = {False: [], True: []}
    for k in range(rounds):
        for sim_time in ((False, True) if k % 2 == 0 else (True, False)):
            report = _pair(tmp, {"duration": seconds, "mode": "lockstep"},
                           {"use_sim_time": sim_time}, 120.0 + 2 * seconds, clock_reader=True)
            rates[sim_time].append(report["steps"] / report["loop_wall_s"])
        print(f"{f'round {k}: lockstep steps/s, use_sim_time false / true':<48} "
              f"{rates[False][-1]:>12,.1f} / {rates[True][-1]:,.1f}  ratio "
              f"{rates[True][-1] / rates[False][-1]:.3f}  load {os.getloadavg()[0]:.2f}",
              flush=True)
    ratios = [t / f for f, t in zip(rates[False], rates[True])]
    print(f"{'median, use_sim_time false / true':<48} "
          f"{statistics.median(rates[False]):>12,.1f} / {statistics.median(rates[True]):,.1f}"
          f"  ratio {statistics.median(ratios):.3f} ({min(ratios):.3f}-{max(ratios):.3f})")


def _spin(context, node, seconds: float) -> int:
    """Serve ``node`` for ``seconds`` of wall time, then shut its context down; exit code 0."""
    from rclpy.experimental import EventsExecutor
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    context.try_shutdown()
    return 0


def _clock_reader(seconds: float) -> int:
    """Child process of --sim-time-ab: read /clock as the recorder does, for ``seconds``."""
    import rclpy
    from rosgraph_msgs.msg import Clock

    from arm_ros import contract
    from arm_ros.qos import reader_qos
    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("bench_clock_reader", context=context)
    node.create_subscription(Clock, contract.CLOCK_TOPIC.name, lambda _m: None,
                             reader_qos(contract.CLOCK_TOPIC.qos))
    return _spin(context, node, seconds)


def lockstep_dds(tmp: Path, seconds: float) -> None:
    report = _pair(tmp, {"duration": seconds, "mode": "lockstep"}, {}, 120.0 + 2 * seconds)
    rate = report["steps"] / report["loop_wall_s"]
    line("lockstep over DDS, CTC + RK4, steps/s", rate, "steps/s", 2000.0, "higher")
    if BASELINE:
        print(f"{'  lockstep / baseline ping-pong on one CPU':<48} "
              f"{rate / BASELINE['one CPU']:>12.2f}")
    line(f"  wall time of a {seconds:g} s scenario at 1 kHz", report["loop_wall_s"]
         + report["drain_s"], "s", seconds / 2.0, "lower")
    print(f"{'    of which waiting for the last acknowledgements':<48} "
          f"{report['drain_s']:>12.3f} s")
    report = _pair(tmp, {"duration": seconds, "mode": "lockstep"}, {}, 120.0 + 2 * seconds,
                   one_cpu=False)
    rate = report["steps"] / report["loop_wall_s"]
    print(f"{'  same, processes free on every CPU':<48} {rate:>12,.1f} steps/s")
    if BASELINE:
        print(f"{'  ... / baseline ping-pong on every CPU':<48} "
              f"{rate / BASELINE['every CPU']:>12.2f}")


@contextlib.contextmanager
def on_loop_cpu(pinned: bool = True):
    """Run this process on the loop's CPU (processes.loop_cpu) inside the block."""
    before = os.sched_getaffinity(0)
    cpu = loop_cpu()
    if pinned and cpu is not None:
        os.sched_setaffinity(0, {cpu})
    try:
        yield
    finally:
        os.sched_setaffinity(0, before)


def wait_until(tick: float, busy: bool = False) -> float:
    """Wait for perf_counter() to reach ``tick`` s, sleeping or busy-polling; the time then."""
    while (now := time.perf_counter()) < tick:
        if not busy:
            time.sleep(tick - now)
    return now


def timer_lateness(seconds: float, busy: bool) -> float:
    """The machine's own 1 kHz lateness: % of 1 ms ticks that a process waiting for each tick
    on the loop's CPU sees more than a period late, sleeping (as the realtime simulator does)
    or busy-polling the clock (what no design can beat: the CPU itself was taken away)."""
    with on_loop_cpu():
        late = np.empty(int(seconds * 1000.0))
        tick = time.perf_counter()
        for i in range(len(late)):
            tick += 0.001
            late[i] = wait_until(tick, busy) - tick
    percent = 100.0 * float(np.mean(late > 0.001))
    label = f"reference: 1 kHz ticks > 1 ms late, {'busy-polling' if busy else 'sleeping'}"
    print(f"{label:<48} {percent:>12.3f} %         "
          f"p99 {np.percentile(late, 99) * 1e6:,.0f} us, max {late.max() * 1e6:,.0f} us")
    return percent


def realtime_dds(tmp: Path, seconds: float) -> None:
    machine = timer_lateness(min(seconds, 10.0), busy=False)
    timer_lateness(min(seconds, 10.0), busy=True)
    report = _pair(tmp, {"duration": seconds, "mode": "realtime"},
                   {"loop_mode": "realtime"}, 120.0 + 2 * seconds)
    steps = report["steps"]
    late = 100.0 * report["late"] / steps
    line(f"realtime 1 kHz {seconds:g} s: late commands", late, "%", 0.1, "lower")
    if machine > 0.0:
        print(f"{'  late commands / late sleeping ticks':<48} {late / machine:>12.2f}")
    print(f"{'  late / overruns / stale / steps':<48} {report['late']} / {report['overruns']} / "
          f"{report['stale']} / {steps}")
    for key, target in (("p50", None), ("p99", 600.0), ("max", None)):
        value = report.get(f"latency_{key}_us", float("nan"))
        if target is None:
            print(f"{'  state publish -> command receipt ' + key:<48} {value:>12,.1f} us")
        else:
            line(f"  state publish -> command receipt {key}", value, "us", target, "lower")


def _pong(seconds: float) -> int:
    """Child process of the baseline: answer every JointState on /bench_ping at once."""
    import rclpy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from arm_ros import contract
    from arm_ros.qos import reader_qos
    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("bench_pong", context=context)
    qos = reader_qos(contract.STREAM)  # reliable, depth 1: the loop partners' reader profile
    pub = node.create_publisher(Float64MultiArray, "/bench_pong", qos)
    reply = Float64MultiArray(data=[0.0] * 6)
    node.create_subscription(JointState, "/bench_ping", lambda _m: pub.publish(reply), qos)
    return _spin(context, node, seconds)


def ping_pong(tmp: Path, one_cpu: bool, rounds: int = 3000,
              paced_seconds: float = 0.0) -> None:
    """The transport's own limit on this machine: a trivial JointState / Float64MultiArray
    ping-pong between two rclpy processes, the lockstep loop minus all its work; then, for
    ``paced_seconds``, paced at 1 kHz: the realtime loop minus all its work."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from arm_ros import contract
    from arm_ros.qos import reader_qos
    domain = fresh_domain_id()
    env = ros_environment(domain)
    child = NodeProcess("pong", [sys.executable, os.path.abspath(__file__), "--pong", "60"],
                        env, tmp)
    if one_cpu:
        share_one_cpu([child], [])
    os.environ.update({"ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    with on_loop_cpu(pinned=one_cpu):
        context = rclpy.context.Context()
        rclpy.init(context=context, domain_id=domain)
        try:
            node = rclpy.create_node("bench_ping", context=context)
            qos = reader_qos(contract.STREAM)  # reliable, depth 1
            pub = node.create_publisher(JointState, "/bench_ping", qos)
            got = [0]
            sub = node.create_subscription(Float64MultiArray, "/bench_pong",
                                           lambda _m: got.__setitem__(0, got[0] + 1), qos)
            executor = EventsExecutor(context=context)
            executor.add_node(node)
            deadline = time.monotonic() + 60.0
            while (pub.get_subscription_count() == 0 or sub.get_publisher_count() == 0) and \
                    time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            msg = JointState(name=[f"joint{i}" for i in range(1, 7)], position=[0.0] * 6,
                             velocity=[0.0] * 6, effort=[0.0] * 6)
            start = time.perf_counter()
            for k in range(rounds):
                pub.publish(msg)
                while got[0] <= k:
                    executor.spin_once(timeout_sec=0.5)
            rate = rounds / (time.perf_counter() - start)
            where = "one CPU" if one_cpu else "every CPU"
            print(f"{'reference: trivial DDS ping-pong, ' + where:<48} {rate:>12,.1f} "
                  f"round trips/s")
            BASELINE[where] = rate
            if paced_seconds:
                # as the realtime loop: sleep to each 1 ms tick, ping, wait for the pong
                latency = np.empty(int(paced_seconds * 1000.0))
                tick = time.perf_counter()
                for k in range(len(latency)):
                    tick += 0.001
                    wait_until(tick)
                    sent = time.perf_counter()
                    pub.publish(msg)
                    while got[0] <= rounds + k:
                        executor.spin_once(timeout_sec=0.5)
                    latency[k] = time.perf_counter() - sent
                print(f"{'reference: the same paced at 1 kHz, > 1 ms':<48} "
                      f"{100.0 * np.mean(latency > 0.001):>12.3f} %         "
                      f"p50 {np.percentile(latency, 50) * 1e6:,.0f} us, "
                      f"p99 {np.percentile(latency, 99) * 1e6:,.0f} us")
        finally:
            context.try_shutdown()
            child.stop()


BASELINE = {}
CONTROLLER = {"use_sim_time": True}  # as a run starts it; --sim-time sets it


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lockstep-seconds", type=float, default=10.0)
    parser.add_argument("--realtime-seconds", type=float, default=30.0)
    parser.add_argument("--inprocess-seconds", type=float, default=10.0)
    parser.add_argument("--sim-time", choices=("true", "false"), default="true",
                        help="the controller's use_sim_time (true: as a run has it)")
    parser.add_argument("--sim-time-ab", type=int, metavar="ROUNDS",
                        help="only the A/B of the controller's use_sim_time in lockstep")
    parser.add_argument("--pong", type=float, help=argparse.SUPPRESS)
    parser.add_argument("--clock-reader", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.pong:
        return _pong(args.pong)
    if args.clock_reader:
        return _clock_reader(args.clock_reader)
    if args.sim_time_ab:
        load("at the start")
        with tempfile.TemporaryDirectory() as tmp:
            sim_time_ab(Path(tmp), args.sim_time_ab, args.lockstep_seconds)
        load("at the end")
        return 0
    CONTROLLER["use_sim_time"] = args.sim_time == "true"
    print(f"{'controller use_sim_time':<48} {args.sim_time:>12}")
    robot = Robot.default()
    load("at the start")
    in_process(robot, args.inprocess_seconds)
    controller_compute(robot)
    with tempfile.TemporaryDirectory() as tmp:
        ping_pong(Path(tmp), one_cpu=True, paced_seconds=10.0)
        ping_pong(Path(tmp), one_cpu=False)
        lockstep_dds(Path(tmp), args.lockstep_seconds)
        load("after lockstep")
        realtime_dds(Path(tmp), args.realtime_seconds)
    load("at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
