"""The orchestrator under faults: a signal mid-run, a recorder killed mid-run, two suites at
once. Each run is ``arm-motion run`` as its own process, watched by the test's probe."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from nodeprobe import START_TIMEOUT, JointState, stamp_ns

from arm_bag import BagError, read_bag, recover_bag
from arm_ros import contract

MS = 1_000_000


def _arm_motion(out, scenario="pick_place", env=None, mode="lockstep"):
    cmd = [sys.executable, "-m", "arm_motion", "run", "--scenario", scenario, "--out", str(out),
           "--quiet", "--no-plots", "--mode", mode]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


def _children(pid):
    """PIDs of a process's children (Linux /proc)."""
    pids = []
    for task in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{task}/children") as handle:
            pids += [int(x) for x in handle.read().split()]
    return pids


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().split(") ")[-1][0] != "Z"
    except FileNotFoundError:
        return False


def _named_children(pid, count, timeout):
    """{executable name: pid} once ``count`` children of the orchestrator run."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = {}
        for child in _children(pid):
            try:
                with open(f"/proc/{child}/cmdline", "rb") as handle:
                    argv = handle.read().split(b"\0")
            except FileNotFoundError:
                continue
            words = [os.path.basename(x.decode()) for x in argv[:3]]
            for name in ("recorder", "planner", "controller", "simulator"):
                if name in words or f"arm_{name}" in " ".join(words):
                    found[name] = child
        if len(found) >= count:
            return found
        time.sleep(0.05)
    raise AssertionError(f"the orchestrator did not start {count} children in {timeout} s")


def _contiguous_from_zero(stamps):
    """Every step from 0 to the last (an unanswered lockstep state may be re-sent: once each
    is enough)."""
    steps = np.unique(np.asarray(stamps) // MS)
    return steps.size > 0 and steps[0] == 0 and np.all(np.diff(steps) == 1)


class Seen:
    """The probe's own record of a JointState topic: (wall time received, stamp ns)."""

    def __init__(self, probe, topic=contract.JOINT_STATES.name):
        from nodeprobe import RECORD
        self.items = []
        probe.node.create_subscription(
            JointState, topic, lambda m: self.items.append((time.monotonic(), stamp_ns(m))),
            RECORD)

    def latest(self):
        return max((s for _, s in self.items), default=-1)


def _await_running(probe, run):
    """Wait for the simulator's /clock: the run's nodes have started, gated on their own
    readers. Only then may the probe read their topics: a reader of /joint_states or of the
    controller's topics before that would count as one the nodes wait for (the recorder)."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    clocks = probe.record(contract.CLOCK_TOPIC.name, Clock, QoSProfile(depth=10,
                                                      reliability=ReliabilityPolicy.BEST_EFFORT))
    assert probe.spin_until(lambda: clocks or run.poll() is not None, START_TIMEOUT + 30.0)
    assert run.poll() is None, run.stderr.read()


@pytest.fixture
def domain_env(ros_domain):
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return env


@pytest.mark.timeout(120)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_mid_run_ends_every_child_and_leaves_a_complete_bag(tmp_path, probe, domain_env,
                                                                    sig):
    run = _arm_motion(tmp_path / "run", env=domain_env)
    try:
        children = _named_children(run.pid, 4, START_TIMEOUT)
        _await_running(probe, run)
        seen = Seen(probe)
        outputs = Seen(probe, contract.OUTPUT.name)
        assert probe.spin_until(lambda: seen.latest() >= 1000 * MS, START_TIMEOUT + 30.0), \
            run.stderr.read() if run.poll() is not None else "no states"
        run.send_signal(sig)
        _, stderr = run.communicate(timeout=30.0)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert run.returncode == 1, stderr
    assert f"interrupted by {signal.Signals(sig).name}: every node ended" in stderr
    assert "Traceback" not in stderr
    for name, pid in children.items():
        assert not _alive(pid), f"{name} ({pid}) still runs"
    probe.spin_for(0.2)
    bag = read_bag(tmp_path / "run" / "bag")          # closed: readable without recovery
    stamps = bag[contract.JOINT_STATES.name].stamp_ns
    assert _contiguous_from_zero(stamps)
    assert stamps.max() < 6500 * MS                    # it was stopped before the end
    # everything the suite published before the signal is in the bag
    assert {s for _, s in seen.items} <= set(stamps.tolist())
    answered = bag[contract.OUTPUT.name].stamp_ns
    assert _contiguous_from_zero(answered)
    assert {s for _, s in outputs.items} <= set(answered.tolist())
    assert bag.counts[contract.COMMANDS.name] == answered.size
    assert bag.counts[contract.TRAJECTORY.name] == 1


@pytest.mark.timeout(120)
def test_recorder_killed_mid_run_fails_the_run_and_the_flushed_data_is_recovered(
        tmp_path, probe, domain_env):
    # realtime: sim time is wall time, so 3 s into the run the probe has seen states for
    # seconds (a lockstep run can reach 3 s of sim time within a second of wall time)
    run = _arm_motion(tmp_path / "run", env=domain_env, mode="realtime")
    try:
        children = _named_children(run.pid, 4, START_TIMEOUT)
        _await_running(probe, run)
        seen = Seen(probe)

        def stepping_for():
            """Wall s since the probe's first state past the initial one: the simulator sends
            state 0 again every 0.2 s until the controller answers it (once the planner's
            trajectory has come), and /clock can come before that, with state 0."""
            stepping = [t for t, s in seen.items if s > 0]
            return time.monotonic() - stepping[0] if stepping else 0.0

        # the probe has received the running states for 2.5 s of wall time (its own reader is
        # discovered some time into the run), so > 1 s of them are older than the last flush
        # before the kill
        assert probe.spin_until(lambda: stepping_for() >= 2.5, START_TIMEOUT + 30.0)
        assert run.poll() is None, "the run ended before the kill"
        os.kill(children["recorder"], signal.SIGKILL)
        killed_at = time.monotonic()
        _, stderr = run.communicate(timeout=30.0)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert run.returncode == 1
    assert "recorder exited with code -9" in stderr, stderr
    for name, pid in children.items():
        assert not _alive(pid), f"{name} ({pid}) still runs"
    bag_path = tmp_path / "run" / "bag"
    with pytest.raises(BagError, match="recover"):
        read_bag(bag_path)
    result = recover_bag(bag_path)
    assert result.recovered
    stamps = read_bag(bag_path)[contract.JOINT_STATES.name].stamp_ns
    assert _contiguous_from_zero(stamps)
    # the recorder flushes every flush_period = 0.5 s: what the suite published well before
    # the last flush (received by the probe > 1.5 s before the kill) is in the recovered bag
    early = {s for t, s in seen.items if t < killed_at - 1.5}
    assert len(early) > 100 and early <= set(stamps.tolist())


def _step(tmp_path, name, duration, target):
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump({"name": name, "type": "step", "duration": duration,
                                    "initial_positions_deg": [0] * 6, "target_deg": target}))
    return path


@pytest.mark.timeout(150)
def test_two_suites_at_once_do_not_see_each_other(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}  # each takes a fresh one
    runs = {"a": (0.3, [30, -45, 60, 20, 45, -30]), "b": (0.5, [-20, 30, -40, 10, -35, 15])}
    procs = {name: _arm_motion(tmp_path / name, _step(tmp_path, name, *spec), env)
             for name, spec in runs.items()}
    try:
        outputs = {name: p.communicate(timeout=120.0) for name, p in procs.items()}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
    for name, (duration, target) in runs.items():
        assert procs[name].returncode == 0, outputs[name][1]
        bag = read_bag(tmp_path / name / "bag")
        steps = int(round(duration * 1000)) + 1
        # exactly this run's steps (a lockstep state re-sent while unanswered counts once):
        # another run's states, commands or trajectory would show here
        for topic in (contract.JOINT_STATES.name, contract.OUTPUT.name):
            unique = np.unique(bag[topic].stamp_ns)
            np.testing.assert_array_equal(unique, np.arange(steps) * MS, err_msg=topic)
        assert bag.counts[contract.COMMANDS.name] == steps
        assert bag.counts[contract.TRAJECTORY.name] == 1
        assert bag.counts[contract.ROBOT_DESCRIPTION.name] == 1
        trajectory = bag[contract.TRAJECTORY.name][0]
        np.testing.assert_allclose(trajectory.positions[-1], np.radians(target), atol=1e-9)
