"""Property-based fuzzing (hypothesis) of every subscription of the suite's nodes, many bad
messages per running node. Invariants: no node dies, no non-finite or over-limit torque is
published, every rejection is logged with its reason, and valid traffic after bad input is
still served (checked against the law or the plant evaluated here).

Examples are derandomized (the same ones every run) and few, so the suite stays fast.
"""
import math
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nodeprobe import (effort_limited_description, LATCHED, NAMES, START_TIMEOUT, Float64MultiArray, JointState,
                       JointTrajectory, assert_clean_exit, log_text, stamp_ns)

from arm_model import Robot
from arm_ros import contract

EFFORT = [150.0, 150.0, 80.0, 20.0, 20.0, 10.0]  # N m, the fuzzed controller's limits
KP, KV = 900.0, 60.0
P = np.array([0.2, -0.3, 0.4, 0.1, 0.5, -0.2])   # the reference the controller holds
MS = 1_000_000
SPECIAL = [math.nan, math.inf, -math.inf, 1e300, -1e300, 1e10, 0.0]
VALUE = st.one_of(st.floats(-4.0, 4.0), st.sampled_from(SPECIAL), st.floats())
FUZZ = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                suppress_health_check=list(HealthCheck))


@pytest.fixture(params=["default", "limited"])
def limited_robot(request, tmp_path):
    """The default arm (1000 N m on every joint), and with the lower limits EFFORT, so that
    saturation is part of almost every answer."""
    from arm_model import config_file
    path = config_file("robot.yaml") if request.param == "default" else \
        effort_limited_description(tmp_path, EFFORT)
    return path, Robot.from_yaml(path)


def _law(robot, q, qd, q_d=P):
    """CTC with the reference held at q_d, saturated: the controller's expression, evaluated
    here from the test's own model."""
    zero = np.zeros(6)
    v = zero + KV * (zero - qd) + KP * (q_d - q)
    tau = robot.inverse_dynamics(q, qd, v)
    return np.clip(tau, -robot.effort_limits, robot.effort_limits)


def _all_commands_safe(commands, robot):
    for msg in commands:
        tau = np.array(msg.data)
        assert tau.shape == (6,) and np.isfinite(tau).all(), tau
        assert np.all(np.abs(tau) <= robot.effort_limits), tau


class Controller:
    """A running controller fed by the probe: states in, stamped outputs recorded."""

    def __init__(self, launch, probe, path):
        self.probe = probe
        self.commands = probe.record(contract.COMMANDS.name, Float64MultiArray)
        self.outputs = probe.record(contract.OUTPUT.name, JointState)
        self.states = probe.publisher(contract.JOINT_STATES.name, JointState)
        self.trajectories = probe.publisher(contract.TRAJECTORY.name, JointTrajectory,
                                            LATCHED)
        self.proc = launch("controller", parameters={"robot_description_file": str(path),
                                                     "wait_for_trajectory": True})
        assert probe.spin_until(lambda: self.states.get_subscription_count() > 0
                                and probe.node.count_publishers(contract.COMMANDS.name)
                                > 0, START_TIMEOUT), self.proc.log_tail()
        self.trajectories.publish(probe.trajectory([0.0], [P]))
        assert probe.spin_until(lambda: "trajectory accepted" in log_text(self.proc), 10.0)
        self.t_ms = 0
        # discovery is two-way: the controller answers once it sees the probe's readers;
        # until then a state is not answered (a lockstep simulator would re-send it)
        deadline = time.monotonic() + START_TIMEOUT
        while not self.outputs:
            assert time.monotonic() < deadline, self.proc.log_tail()
            self.states.publish(probe.joint_state(self.stamp(), P, np.zeros(6)))
            probe.spin_until(lambda: self.outputs, 0.2)

    def stamp(self):
        self.t_ms += 1
        return self.t_ms * MS

    def answered(self, t_ns):
        return [m for m in self.outputs if stamp_ns(m) == t_ns]

    def serve(self, robot, q_d=P):
        """A valid state must be answered with the law's torque."""
        rng = np.random.default_rng(self.t_ms)
        q = q_d + rng.uniform(-0.2, 0.2, 6)
        qd = rng.uniform(-1.0, 1.0, 6)
        t_ns = self.stamp()
        self.states.publish(self.probe.joint_state(t_ns, q, qd))
        assert self.probe.spin_until(lambda: self.answered(t_ns), 10.0), \
            f"valid state not served:\n{self.proc.log_tail()}"
        return self.answered(t_ns)[-1], q, qd


def _joint_state_reason(names, q, qd):
    """Why the controller must reject a JointState (None: it is valid), stated independently."""
    if len(set(names)) != len(names):
        return "/joint_states rejected: name: duplicated joint"
    if any(x not in NAMES for x in names):
        return "/joint_states rejected: name: unknown joint"
    if set(names) != set(NAMES):
        return "/joint_states rejected: name: missing joint"
    if len(q) != 6 or len(qd) != 6:
        return "/joint_states rejected: position/velocity: expected 6 values each"
    order = [names.index(x) for x in NAMES]
    for label, values in (("position", q), ("velocity", qd)):
        for joint, i in zip(NAMES, order):
            if not math.isfinite(values[i]):
                return f"/joint_states rejected: {label} of {joint}: expected a finite value"
    return None


NAME_LISTS = st.one_of(st.permutations(NAMES),
                       st.lists(st.sampled_from(NAMES + ["elbow", ""]), max_size=8))


@st.composite
def joint_states(draw):
    names = list(draw(NAME_LISTS))
    size = st.one_of(st.just(len(names)), st.integers(0, 8))
    q = draw(st.lists(VALUE, min_size=draw(size), max_size=8))
    qd = draw(st.lists(VALUE, min_size=draw(size), max_size=8))
    return names, q[:max(len(q), 0)], qd


@pytest.mark.timeout(120)
def test_controller_joint_states_fuzzed(launch, probe, limited_robot):
    path, robot = limited_robot
    ctl = Controller(launch, probe, path)
    counts = {"rejected": 0, "answered": 0, "not finite": 0}

    @FUZZ
    @given(joint_states())
    def check(example):
        names, q, qd = example
        t_bad = ctl.stamp()
        reason = _joint_state_reason(names, q, qd)
        expected = None
        if reason is None:
            with np.errstate(all="ignore"):
                expected = _law(robot, np.array([q[names.index(x)] for x in NAMES]),
                                np.array([qd[names.index(x)] for x in NAMES]))
            if not np.isfinite(expected).all():
                reason, expected = "computed torque is not finite", None
        ctl.states.publish(probe.joint_state(t_bad, q, qd, names))
        # the subscription keeps only the newest state (depth 1): this one must be taken
        # before the next is sent. Answered, or rejected with a new reason: awaited; a reason
        # logged already is logged at most once a second, so that one gets a short gap.
        if expected is not None:
            assert probe.spin_until(lambda: ctl.answered(t_bad), 10.0), example
            np.testing.assert_allclose(ctl.answered(t_bad)[-1].effort, expected, rtol=1e-12)
            counts["answered"] += 1
        else:
            if reason in log_text(ctl.proc):
                probe.spin_for(0.05)
            else:
                assert ctl.proc.wait_for_log(reason, 5.0), (reason, ctl.proc.log_tail())
            assert not ctl.answered(t_bad), (reason, example)
            counts["not finite" if "not finite" in reason else "rejected"] += 1
        out, q_ok, qd_ok = ctl.serve(robot)          # valid traffic right after is served
        np.testing.assert_allclose(out.effort, _law(robot, q_ok, qd_ok), rtol=1e-12, atol=1e-12)
        assert not ctl.answered(t_bad) or expected is not None

    check()
    probe.spin_for(0.2)
    _all_commands_safe(ctl.commands, robot)
    assert counts["rejected"] >= 10, counts           # the fuzz reached the rejections
    assert ctl.proc.poll() is None
    assert "Traceback" not in log_text(ctl.proc)


def _duration(t):
    from builtin_interfaces.msg import Duration
    return Duration(sec=t[0], nanosec=t[1])


TIMES = st.tuples(st.integers(-2, 4), st.integers(0, 999_999_999))


@st.composite
def trajectories(draw):
    from trajectory_msgs.msg import JointTrajectoryPoint
    names = list(draw(NAME_LISTS))
    m = draw(st.integers(0, 4))
    n = len(names)
    fields = {}
    for field in ("positions", "velocities", "accelerations"):
        kind = draw(st.sampled_from(["matching", "empty", "random"]) if field != "positions"
                    else st.sampled_from(["matching", "matching", "random"]))
        fields[field] = [draw(st.lists(VALUE, min_size=n, max_size=n)) if kind == "matching"
                         else [] if kind == "empty" else draw(st.lists(VALUE, max_size=8))
                         for _ in range(m)]
    times = draw(st.one_of(
        st.lists(TIMES, min_size=m, max_size=m),
        st.just([(k, 0) for k in range(m)])))       # well ordered
    msg = JointTrajectory()
    msg.joint_names = names
    for k in range(m):
        msg.points.append(JointTrajectoryPoint(
            positions=[float(x) for x in fields["positions"][k]],
            velocities=[float(x) for x in fields["velocities"][k]],
            accelerations=[float(x) for x in fields["accelerations"][k]],
            time_from_start=_duration(times[k])))
    return msg


@st.composite
def valid_trajectories(draw):
    """Trajectories the controller must follow: the joints in any order, 1-4 points of
    finite positions (velocities given or not) at strictly increasing times. Drawn beside
    the arbitrary ones, so that every run of the fuzzer tries some: Hypothesis also draws
    from the constants of the modules loaded before it, which moves its derandomized
    examples with the test order (a run once drew 40 invalid ones)."""
    from trajectory_msgs.msg import JointTrajectoryPoint
    names = list(draw(st.permutations(NAMES)))
    m = draw(st.integers(1, 4))
    finite = st.floats(-4.0, 4.0)
    with_velocities = draw(st.booleans())
    msg = JointTrajectory()
    msg.joint_names = names
    for k in range(m):
        msg.points.append(JointTrajectoryPoint(
            positions=draw(st.lists(finite, min_size=6, max_size=6)),
            velocities=draw(st.lists(finite, min_size=6, max_size=6)) if with_velocities
            else [], time_from_start=_duration((k, draw(st.integers(0, 999_999_999))))))
    assert _trajectory_valid(msg)  # the strategy's own claim, by the independent rules
    return msg


def _trajectory_valid(msg) -> bool:
    """The joint_trajectory_controller's acceptance rules, stated independently."""
    names = list(msg.joint_names)
    if len(names) != 6 or set(names) != set(NAMES) or not msg.points:
        return False
    times = [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in msg.points]
    if times[0] < 0 or any(b <= a for a, b in zip(times, times[1:])):
        return False
    given = {}
    for field in ("positions", "velocities", "accelerations"):
        lengths = {len(getattr(p, field)) for p in msg.points}
        if field == "positions" and lengths != {6}:
            return False
        if lengths not in ({0}, {6}):
            return False
        given[field] = lengths == {6}
        values = [x for p in msg.points for x in getattr(p, field)]
        if not all(math.isfinite(x) for x in values):
            return False
    return given["velocities"] or not given["accelerations"]


@pytest.mark.timeout(120)
def test_controller_trajectories_fuzzed(launch, probe, limited_robot):
    path, robot = limited_robot
    ctl = Controller(launch, probe, path)
    seen = {"accepted": 0, "rejected": 0}

    @FUZZ
    @given(st.one_of(trajectories(), valid_trajectories()))
    def check(msg):
        start = len(log_text(ctl.proc))
        ctl.trajectories.publish(msg)

        def verdict():
            new = log_text(ctl.proc)[start:]
            return [line for line in new.splitlines()
                    if "trajectory accepted" in line or "joint_trajectory rejected" in line]
        assert probe.spin_until(verdict, 10.0), ctl.proc.log_tail()
        line = verdict()[0]
        if _trajectory_valid(msg):
            assert "trajectory accepted" in line, (line, msg)
            seen["accepted"] += 1
        else:
            assert "joint_trajectory rejected: " in line, (line, msg)
            reason = line.split("rejected: ", 1)[1]
            assert reason.startswith(("points", "joint_names")), line
            seen["rejected"] += 1
        # whatever the reference now is, a valid state gets a finite torque within the
        # limits, or none with the reason logged
        t_ns = ctl.stamp()
        ctl.states.publish(probe.joint_state(t_ns, P, np.zeros(6)))
        probe.spin_until(lambda: ctl.answered(t_ns), 2.0)
        if not ctl.answered(t_ns):
            assert ctl.proc.wait_for_log("computed torque is not finite", 5.0), \
                ctl.proc.log_tail()

    check()
    # a valid trajectory after all that is followed: the law's torque toward it
    target = P + 0.05
    ctl.trajectories.publish(probe.trajectory([0.0], [target]))  # stamp 0: from now on
    now = f"from sim time {ctl.t_ms / 1000:.6f} s"  # the latest state's time
    assert probe.spin_until(lambda: log_text(ctl.proc).rstrip().endswith(now), 10.0), \
        ctl.proc.log_tail()
    out, q, qd = ctl.serve(robot, q_d=target)
    np.testing.assert_allclose(out.effort, _law(robot, q, qd, target), rtol=1e-12, atol=1e-12)
    probe.spin_for(0.2)
    _all_commands_safe(ctl.commands, robot)
    assert seen["accepted"] >= 3 and seen["rejected"] >= 10, seen
    assert ctl.proc.poll() is None
    assert "Traceback" not in log_text(ctl.proc)


@st.composite
def bad_commands(draw):
    """1 to 3 commands the simulator must reject: wrong length, or a non-finite value."""
    out = []
    for _ in range(draw(st.integers(1, 3))):
        if draw(st.booleans()):
            length = draw(st.integers(0, 12).filter(lambda k: k != 6))
            out.append(draw(st.lists(VALUE, min_size=length, max_size=length)))
        else:
            values = draw(st.lists(VALUE, min_size=6, max_size=6))
            values[draw(st.integers(0, 5))] = draw(st.sampled_from(SPECIAL[:3]))
            out.append(values)
    return out


def _command_reason(values):
    """The simulator's reason for rejecting a command, stated here."""
    if len(values) != 6:
        return f"data: expected 6 torques (N m) in the order {NAMES}, got {len(values)} values"
    i = next(i for i, x in enumerate(values) if not math.isfinite(x))
    return f"data[{i}] ({NAMES[i]}): expected a finite torque, got {float(values[i])!r}"


@pytest.mark.timeout(120)
def test_simulator_commands_fuzzed(launch, probe, robot, tmp_path):
    import json
    states = probe.record(contract.JOINT_STATES.name, JointState)
    commands = probe.publisher(contract.COMMANDS.name, Float64MultiArray)
    stats = tmp_path / "stats.json"
    q0 = np.array([0.0, 0.3, -0.2, 0.0, 0.4, 0.0])
    simulator = launch("simulator", parameters={"initial_positions": q0.tolist(),
                                                "command_timeout": 10.0,
                                                "stats_file": str(stats)})
    assert probe.spin_until(lambda: states, START_TIMEOUT), simulator.log_tail()
    sent = {"bad": 0}

    def latest():
        return max(states, key=stamp_ns)

    @FUZZ
    @given(bad_commands())
    def check(batch):
        state = latest()
        k = stamp_ns(state)
        for values in batch:
            reason = _command_reason(values)
            first = reason not in log_text(simulator)
            commands.publish(probe.command(values))
            sent["bad"] += 1
            # the subscription keeps only the newest command (depth 1): give each bad one
            # time to be taken before the next overwrites it. A repeated reason is logged at
            # most once a second, so only a new one can be awaited; the exact count of
            # rejections is checked from the simulator's statistics at the end.
            if first:
                assert simulator.wait_for_log(reason, 5.0), (reason, simulator.log_tail())
            else:
                probe.spin_for(0.05)
        good = robot.gravity(np.array(state.position)) + 0.1
        commands.publish(probe.command(good))
        assert probe.spin_until(lambda: stamp_ns(latest()) > k, 10.0), simulator.log_tail()
        after = latest()
        assert stamp_ns(after) == k + MS       # one step, answered by the valid command only
        np.testing.assert_array_equal(after.effort, good)
        for values in batch:
            assert _command_reason(values) in log_text(simulator)

    check()
    assert all(np.isfinite(m.position).all() and np.isfinite(m.velocity).all()
               and np.isfinite(m.effort).all() for m in states)
    assert simulator.poll() is None
    simulator.stop()
    report = json.loads(stats.read_text())
    assert report["rejected"] == sent["bad"] and report["timeouts"] == 0
    assert "Traceback" not in log_text(simulator)


@st.composite
def absurd_commands(draw):
    """1 to 3 commands the simulator must take: six finite torques, any size."""
    finite = st.one_of(st.floats(-4.0, 4.0), st.sampled_from([1e300, -1e300, 1e10, -999.0]),
                       st.floats(allow_nan=False, allow_infinity=False))
    return [draw(st.lists(finite, min_size=6, max_size=6)) for _ in range(draw(st.integers(1, 3)))]


@pytest.mark.timeout(120)
def test_simulator_absurd_commands_fuzzed(launch, probe, robot):
    # The default robot: each valid command, however large, is applied clipped at the
    # 1000 N m limits (computed here), or its step is refused and the arm stopped where it
    # was (at rest); the simulator lives, its state stays finite, within the divergence bound
    # and within the joints' end stops, and a sane command after is served.
    states = probe.record(contract.JOINT_STATES.name, JointState)
    commands = probe.publisher(contract.COMMANDS.name, Float64MultiArray)
    q0 = np.array([0.0, 0.3, -0.2, 0.0, 0.4, 0.0])
    simulator = launch("simulator", parameters={"initial_positions": q0.tolist(),
                                                "command_timeout": 10.0})
    assert probe.spin_until(lambda: states, START_TIMEOUT), simulator.log_tail()
    limits = robot.effort_limits
    seen = {"clipped": 0, "refused": 0}

    def latest():
        return max(states, key=stamp_ns)

    def answer(values):
        """Send one command; the state it led to, checked against what it must be."""
        before = latest()
        k = stamp_ns(before)
        commands.publish(probe.command(values))
        assert probe.spin_until(lambda: stamp_ns(latest()) > k, 10.0), simulator.log_tail()
        after = latest()
        assert stamp_ns(after) == k + MS
        effort, q, qd = np.array(after.effort), np.array(after.position), np.array(after.velocity)
        assert np.isfinite(q).all() and np.isfinite(qd).all()
        assert np.abs(qd).max() <= 30.0 and np.abs(q).max() <= 3.05
        if np.array_equal(effort, np.clip(values, -limits, limits)):
            seen["clipped"] += np.abs(values).max() > 1000.0
        else:
            assert not effort.any() and not qd.any(), (values, effort)
            np.testing.assert_array_equal(q, before.position)
            seen["refused"] += 1
        return after

    @FUZZ
    @given(absurd_commands())
    def check(batch):
        for values in batch:
            answer(values)
        answer(robot.gravity(np.array(latest().position)) + 0.1)
        assert simulator.poll() is None, simulator.log_tail()

    check()
    assert seen["clipped"] >= 10 and seen["refused"] >= 1, seen
    log = log_text(simulator)
    assert "command saturated: " in log and "on_divergence = freeze" in log
    simulator.signal(__import__("signal").SIGINT)
    assert_clean_exit(simulator)


# -- the planner: nav_msgs/Path replan requests, and the /joint_states a replan starts from --

START_Q = np.radians([-29.1, 5.9, 13.6, 0.0, -19.5, -29.1])  # pick_place's start, off singularity


def _start_pose():
    from scipy.spatial.transform import Rotation
    pose = Robot.default().fkine(START_Q)
    return pose[:3, 3], Rotation.from_matrix(pose[:3, :3]).as_quat()


START_X, START_QUAT = _start_pose()
FRAMES = st.sampled_from(["", "base_link", "base_link", "world"])


@st.composite
def replans(draw):
    """(Path message, JointState the planner gets while the replan waits)."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path
    msg = Path()
    msg.header.frame_id = draw(FRAMES)
    for i in range(draw(st.integers(0, 3))):
        item = PoseStamped()
        item.header.frame_id = draw(FRAMES)
        sec, nanosec = draw(st.one_of(st.just((i + 1, 0)),
                                      st.tuples(st.integers(0, 4), st.integers(0, 999_999_999))))
        item.header.stamp.sec, item.header.stamp.nanosec = sec, nanosec
        position = draw(st.one_of(
            st.lists(st.floats(-0.05, 0.05), min_size=3, max_size=3).map(
                lambda d: (START_X + np.array(d)).tolist()),
            st.lists(VALUE, min_size=3, max_size=3)))
        quaternion = draw(st.one_of(st.just(START_QUAT.tolist()),
                                    st.lists(VALUE, min_size=4, max_size=4)))
        p, o = item.pose.position, item.pose.orientation
        p.x, p.y, p.z = (float(x) for x in position)
        o.x, o.y, o.z, o.w = (float(x) for x in quaternion)
        msg.poses.append(item)
    state = draw(st.one_of(
        st.just((NAMES, START_Q.tolist())),
        st.tuples(NAME_LISTS.map(list), st.lists(VALUE, max_size=8))))
    return msg, state


def _path_must_be_rejected(msg) -> bool:
    """Message-level faults the planner must refuse before planning, stated independently."""
    frames_ok = msg.header.frame_id in ("", "base_link") and all(
        p.header.frame_id in ("", "base_link") for p in msg.poses)
    if not frames_ok or not msg.poses:
        return True
    times = [p.header.stamp.sec + p.header.stamp.nanosec * 1e-9 for p in msg.poses]
    for p in msg.poses:
        q = np.array([p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z,
                      p.pose.orientation.w])
        x = np.array([p.pose.position.x, p.pose.position.y, p.pose.position.z])
        with np.errstate(all="ignore"):
            norm = np.linalg.norm(q)
        if not np.isfinite(norm) or abs(norm - 1.0) > 1e-3 or not np.isfinite(x).all():
            return True
    return any(b <= a for a, b in zip(times, times[1:]))


def _state_must_be_rejected(names, positions) -> bool:
    if len(positions) != len(names) or any(x not in names for x in NAMES):
        return True
    given = dict(zip(names, positions))
    return not all(math.isfinite(given[x]) for x in NAMES)


@pytest.mark.timeout(150)
def test_planner_paths_and_states_fuzzed(launch, probe, robot):
    from nav_msgs.msg import Path
    trajectories = probe.record(contract.TRAJECTORY.name, JointTrajectory, LATCHED)
    paths = probe.publisher(contract.CARTESIAN_PATH.name, Path)
    states = probe.publisher(contract.JOINT_STATES.name, JointState)
    planner = launch("planner", parameters={"scenario_file": "", "state_timeout": 1.0})
    assert planner.wait_for_log("waiting for paths", START_TIMEOUT), planner.log_tail()
    assert probe.spin_until(lambda: paths.get_subscription_count() > 0, START_TIMEOUT)
    seen = {"replanned": 0, "rejected": 0}
    stamp = [0]

    @FUZZ
    @given(replans())
    def check(example):
        msg, (names, positions) = example
        start = len(log_text(planner))
        before = len(trajectories)
        paths.publish(msg)

        def verdict():
            new = log_text(planner)[start:].splitlines()
            return [x for x in new if "cartesian_path rejected: " in x or "replanned" in x]
        while not verdict():   # the planner takes the first state after the path
            assert planner.poll() is None, planner.log_tail()
            stamp[0] += 1
            states.publish(probe.joint_state(stamp[0] * MS, positions, [], names))
            assert probe.spin_until(verdict, 0.02) or stamp[0] < 10**6
        line = verdict()[0]
        assert planner.poll() is None, planner.log_tail()
        if _path_must_be_rejected(msg) or (
                "replanned" not in line and _state_must_be_rejected(names, positions)):
            assert "rejected: " in line, (line, msg)
        if "rejected: " in line:
            assert line.split("rejected: ", 1)[1].strip(), line   # a reason is given
            seen["rejected"] += 1
            return
        assert not _state_must_be_rejected(names, positions), (line, names, positions)
        seen["replanned"] += 1
        assert probe.spin_until(lambda: len(trajectories) > before, 10.0)
        traj = trajectories[-1]
        times = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
                          for p in traj.points])
        q = np.array([p.positions for p in traj.points])
        assert np.all(np.diff(times) > 0) and np.isfinite(q).all()
        assert np.all(np.abs(q) <= 3.05 + 1e-9)
        given = dict(zip(names, positions))
        np.testing.assert_allclose(q[0], [given[x] for x in NAMES], atol=1e-9)

    check()
    assert seen["rejected"] >= 10 and seen["replanned"] >= 1, seen
    assert planner.poll() is None
    assert "Traceback" not in log_text(planner)
    planner.signal(__import__("signal").SIGINT)
    assert_clean_exit(planner)
