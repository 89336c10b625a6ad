"""Soak: the suite over DDS in realtime mode at 1 kHz for a long run (default 10 minutes).

    .venv/bin/python bench/soak.py [--minutes 10] [--scenario pick_place] [--out DIR]

Starts the recorder, planner, controller and simulator (``arm_motion.processes``, each on one
fresh ROS_DOMAIN_ID with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, each ended by PID) with the
orchestrator's parameters, the simulator in realtime mode running ``--minutes``; the controller
holds the scenario's last point once the trajectory ends. Reports, each against its target:
overruns, late and stale commands and state-publish -> command-receipt latency p50/p99/max
(the simulator's ``stats_file``), the RSS growth of each process (/proc/<pid>/status VmRSS,
sampled every ``--sample-seconds``), and the bag's message count per topic against the count
the run must produce: rate x duration + 1 states (k = 0 .. N, every stamp checked), and for
the controller's four topics one message each per state it answered. In realtime mode the
controller's depth-1 state reader skips a state that a newer one replaced before it was
taken (no command is ever computed for it): that is the loop's lateness, reported as such,
not a loss of the bag; a loss shows as a step missing from one of the four topics but not
from the others, or as fewer commands than answered states. Exit code 0 when every target
is met, 1 otherwise.
Not part of the test run; run it on an otherwise idle machine.
"""
from __future__ import annotations

import argparse
import json
import os
import struct
import sys
import time
from pathlib import Path

from arm_control.laws import LAWS
from arm_motion.orchestrator import RunOptions, prepare, write_parameters
from arm_motion.processes import (NodeProcess, command, fresh_domain_id, release_domain_id,
                                  ros_environment, share_one_cpu)
from arm_ros import contract

MEMORY_TARGET_MB = 5.0  # growth over 10 minutes
WARMUP_S = 30.0  # RSS growth is measured from the first sample after this (start-up done)
CONTROLLER = tuple(t.name for t in (contract.COMMANDS, *contract.CONTROLLER_STATE))
PER_STEP = (contract.JOINT_STATES.name, contract.CLOCK_TOPIC.name) + CONTROLLER
STAMPED = (contract.JOINT_STATES.name,) + CONTROLLER[1:]
# best effort (rclpy's clock QoS): a recorder may miss some, by design
BEST_EFFORT = tuple(t.name for t in contract.TOPICS if not t.qos.reliable)
ONCE = {contract.TRAJECTORY.name: 1, contract.ROBOT_DESCRIPTION.name: 1}


def rss_kb(pid: int) -> int | None:
    """VmRSS of a process, kB; None once it has ended."""
    try:
        with open(f"/proc/{pid}/status") as handle:
            for line in handle:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def stamp_ns(data: bytes) -> int:
    """header.stamp of a CDR-serialized message that starts with a std_msgs/Header, ns."""
    little = data[1] == 1  # encapsulation id: CDR_LE = 0x0001
    sec, nanosec = struct.unpack("<iI" if little else ">iI", data[4:12])
    return sec * 1_000_000_000 + nanosec


def bag_counts(bag: Path, steps: int, rate_hz: float) -> dict:
    """{topic: {count, expected, lost, [unique]}} of a closed bag (see the module docstring)."""
    from rosbags.rosbag2 import Reader

    period_ns = 1e9 / rate_hz
    out = {}
    with Reader(bag) as reader:
        for connection in reader.connections:
            out[connection.topic] = {"count": connection.msgcount}
        stamped = [c for c in reader.connections if c.topic in STAMPED]
        stamps: dict[str, set] = {c.topic: set() for c in stamped}
        for connection, _t, data in reader.messages(connections=stamped):
            stamps[connection.topic].add(stamp_ns(data))
    steps_of = {topic: {int(round(s / period_ns)) for s in values}
                for topic, values in stamps.items()}
    answered = set().union(*(steps_of.get(t, set()) for t in CONTROLLER[1:]))
    for topic in PER_STEP:
        entry = out.setdefault(topic, {"count": 0})
        if topic in CONTROLLER:
            entry["expected"] = len(answered)  # one per answered state
        else:
            entry["expected"] = steps + 1  # states k = 0 .. steps
        if topic in steps_of:
            entry["unique"] = len(steps_of[topic])
            expected = answered if topic in CONTROLLER else set(range(steps + 1))
            entry["lost"] = len(expected - steps_of[topic])
        else:
            entry["lost"] = max(entry["expected"] - entry["count"], 0)
    out["answered"] = {"count": len(answered), "expected": steps + 1}
    for topic, expected in ONCE.items():
        entry = out.setdefault(topic, {"count": 0})
        entry["expected"] = expected
        entry["lost"] = max(expected - entry["count"], 0)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="sim time to run (realtime)")
    parser.add_argument("--scenario", default="pick_place")
    parser.add_argument("--controller", default="ctc", choices=LAWS)
    parser.add_argument("--sample-seconds", type=float, default=5.0, help="RSS sample period")
    parser.add_argument("--out", help="output directory (default: soak-<time> in the temp dir)")
    args = parser.parse_args(argv)
    seconds = args.minutes * 60.0
    out = Path(args.out) if args.out else \
        Path("/tmp") / f"arm_motion_soak-{time.strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    prepared = prepare(RunOptions(scenario=args.scenario, controller=args.controller,
                                  mode="realtime", out=str(out)))
    rate = float(prepared.parameters["arm_simulator"]["rate_hz"])
    steps = int(round(seconds * rate))
    params = write_parameters(prepared, out / "parameters.yaml")
    stats_path = out / "simulator_stats.json"
    bag = out / "bag"
    domain = fresh_domain_id()
    env = ros_environment(domain)
    print(f"soak: {args.scenario} {args.controller}, realtime {rate:g} Hz for {seconds:g} s "
          f"({steps} steps), domain {domain}, output {out}; load average "
          f"{os.getloadavg()[0]:.2f}", flush=True)
    started: dict[str, NodeProcess] = {}
    samples: dict[str, list] = {}
    code = None
    try:
        started["recorder"] = NodeProcess("recorder", command("recorder", {"output": str(bag)}),
                                          env, out / "logs")
        started["planner"] = NodeProcess("planner", command("planner", None, params), env,
                                         out / "logs")
        started["controller"] = NodeProcess("controller", command("controller", None, params),
                                            env, out / "logs")
        started["simulator"] = NodeProcess(
            "simulator", command("simulator", {"duration": seconds, "stats_file": str(stats_path)},
                                 params), env, out / "logs")
        share_one_cpu([started["simulator"], started["controller"]],
                      [started["recorder"], started["planner"]])  # as the orchestrator does
        t0 = time.monotonic()
        samples = {name: [] for name in started}
        deadline = t0 + seconds + 300.0  # start-up and a loaded machine
        next_report = t0 + 60.0
        while time.monotonic() < deadline:
            code = started["simulator"].wait(args.sample_seconds)
            now = time.monotonic() - t0
            for name, proc in started.items():
                value = rss_kb(proc.pid)
                if value is not None:
                    samples[name].append((now, value))
            if code is not None:
                break
            for name in ("recorder", "planner", "controller"):
                if started[name].poll() not in (None, 0):
                    raise RuntimeError(f"{name} ended with {started[name].poll()}: "
                                       f"{started[name].log_tail()}")
            if time.monotonic() >= next_report:
                next_report += 60.0
                print(f"  {now:5.0f} s: " + ", ".join(
                    f"{n} {s[-1][1] / 1024:.1f} MB" for n, s in samples.items() if s)
                      + f"; load {os.getloadavg()[0]:.2f}", flush=True)
        if code is None:
            raise RuntimeError(f"the simulator did not finish: {started['simulator'].log_tail()}")
    finally:
        # the recorder last, so it records to the end
        for name in ("simulator", "controller", "planner", "recorder"):
            if name in started:
                started[name].stop(interrupt_timeout=30.0 if name == "recorder" else 5.0)
        release_domain_id(domain)
    load = os.getloadavg()
    return report(code, stats_path, samples, bag, steps, rate, load)


def report(code, stats_path: Path, samples: dict, bag: Path, steps: int, rate: float,
           load) -> int:
    ok = True

    def verdict(good: bool) -> str:
        nonlocal ok
        ok = ok and good
        return "ok" if good else "MISSED"

    stats = json.loads(stats_path.read_text())
    print(f"load average at the end (1/5/15 min): {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print(f"simulator exit {code}, steps {stats['steps']} of {steps}, "
          f"wall {stats['loop_wall_s']:.1f} s, diverged {stats['diverged']}  "
          f"{verdict(code == 0 and not stats['diverged'])}")
    done = max(stats["steps"], 1)
    print(f"overruns {stats['overruns']} ({100.0 * stats['overruns'] / done:.3f} %), "
          f"late {stats['late']} ({100.0 * stats['late'] / done:.3f} %, target <= 0.1 %  "
          f"{verdict(stats['late'] <= 0.001 * done)}), stale {stats['stale']}, "
          f"rejected {stats['rejected']}, timeouts {stats['timeouts']}")
    print(f"latency state publish -> command receipt: p50 {stats.get('latency_p50_us', 0):.0f} us, "
          f"p99 {stats.get('latency_p99_us', 0):.0f} us (target < 600 us  "
          f"{verdict(stats.get('latency_p99_us', 1e9) < 600.0)}), "
          f"max {stats.get('latency_max_us', 0):.0f} us")
    for name, series in samples.items():
        after = [kb for t, kb in series if t >= WARMUP_S]
        if len(after) < 2:
            print(f"RSS {name}: too few samples ({len(series)})")
            continue
        growth = (after[-1] - after[0]) / 1024.0
        peak = (max(after) - after[0]) / 1024.0
        print(f"RSS {name:<10} {after[0] / 1024:7.1f} MB at {WARMUP_S:g} s -> "
              f"{after[-1] / 1024:7.1f} MB at the end: growth {growth:+.2f} MB "
              f"(peak {peak:+.2f} MB; target < {MEMORY_TARGET_MB:g} MB  "
              f"{verdict(growth < MEMORY_TARGET_MB)})")
    counts = bag_counts(bag, stats["steps"], rate)
    answered = counts.pop("answered")
    print(f"bag {bag}: states answered by the controller {answered['count']} of "
          f"{answered['expected']} (the rest skipped by its depth-1 reader: lateness)")
    for topic in list(PER_STEP) + list(ONCE):
        entry = counts[topic]
        extra = f", {entry['unique']} distinct steps" if "unique" in entry else ""
        best_effort = topic in BEST_EFFORT
        note = " (best effort: not a target)" if best_effort else ""
        print(f"  {topic:<45} {entry['count']:>8} messages, expected {entry['expected']:>8}"
              f"{extra}, lost {entry['lost']}{note}  "
              f"{verdict(entry['lost'] == 0 or best_effort)}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
