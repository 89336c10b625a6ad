"""The controller node: hand-checked answers, bad input rejected with a named reason, runtime
gains through the parameter service, start-up errors, clean exit on signals."""
import signal

import numpy as np

from nodeprobe import (LATCHED, NAMES, START_TIMEOUT, Float64MultiArray, JointState,
                       JointTrajectory, assert_clean_exit, log_text)

from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from arm_ros import contract

KP = [100.0, 200.0, 300.0, 400.0, 500.0, 600.0]
KV = [10.0, 20.0, 30.0, 40.0, 50.0, 60.0]
QUIET = 0.4  # s to wait for a command that must not come


def _double_array(name, values):
    return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                                     double_array_value=list(values)))


def _set_parameters(probe, parameters):
    client = probe.node.create_client(SetParameters, "/arm_controller/set_parameters")
    assert client.wait_for_service(timeout_sec=START_TIMEOUT)
    future = client.call_async(SetParameters.Request(parameters=parameters))
    assert probe.spin_until(future.done, 10.0)
    return future.result().results[0]


class Answers:
    """Publish states, count the commands that answer them."""

    def __init__(self, probe):
        self.probe = probe
        self.commands = probe.record(contract.COMMANDS.name, Float64MultiArray)
        self.errors = probe.record(contract.ERROR.name, JointState)
        self.states = probe.publisher(contract.JOINT_STATES.name, JointState)
        self.t_ns = 0

    def send(self, q, qd, names=NAMES, t_ns=None):
        self.t_ns = self.t_ns + 1_000_000 if t_ns is None else t_ns
        before = len(self.commands)
        self.states.publish(self.probe.joint_state(self.t_ns, q, qd, names))
        return before

    def answer(self, q, qd, names=NAMES, t_ns=None):
        before = self.send(q, qd, names, t_ns)
        assert self.probe.spin_until(lambda: len(self.commands) > before, 10.0), "no answer"
        return np.array(self.commands[-1].data)

    def silent(self, q, qd, names=NAMES, t_ns=None):
        before = self.send(q, qd, names, t_ns)
        self.probe.spin_for(QUIET)
        return len(self.commands) == before


def _wait_ready(probe, answers, proc):
    ok = probe.spin_until(lambda: answers.states.get_subscription_count() > 0
                          and probe.node.count_publishers(contract.COMMANDS.name) > 0,
                          START_TIMEOUT)
    assert ok, proc.log_tail()


def test_answers_bad_states_and_runtime_gains(launch, probe):
    # commands in the order of the joints parameter (here reversed); states matched by name
    controller = launch("controller", parameters={"control_law": "pdg", "kp": KP, "kv": KV,
                                                  "gravity_compensation": False,
                                                  "joints": NAMES[::-1]})
    answers = Answers(probe)
    _wait_ready(probe, answers, controller)
    zero = np.zeros(6)
    # the first state is held: e = 0, and PD without G gives zero torque
    np.testing.assert_allclose(answers.answer(zero, zero), zero, atol=0)
    q = np.array([0.1, -0.2, 0.05, 0.0, 0.3, -0.1])
    qd = np.array([0.0, 0.1, -0.2, 0.5, 0.0, 0.0])
    # Kp (0 - q) + Kv (0 - qd) per joint, sent in the reversed joint order
    expected = (-np.array(KP) * q - np.array(KV) * qd)[::-1]
    np.testing.assert_allclose(answers.answer(q, qd), expected, atol=1e-12)
    from nodeprobe import stamp_ns
    assert probe.spin_until(lambda: answers.errors and stamp_ns(answers.errors[-1]) == answers.t_ns,
                            10.0)
    error = answers.errors[-1]
    assert list(error.name) == NAMES[::-1]
    np.testing.assert_allclose(error.position, -q[::-1], atol=0)
    np.testing.assert_allclose(error.velocity, -qd[::-1], atol=0)
    # joints are matched by name, in any order
    np.testing.assert_allclose(answers.answer(q[::-1], qd[::-1], NAMES[::-1]), expected,
                               atol=1e-12)
    # a re-sent stamp is not answered twice
    assert answers.silent(q, qd, t_ns=answers.t_ns)

    bad = [
        (NAMES[:5] + ["elbow"], q, qd, "name: unknown joint 'elbow'"),
        (NAMES[:5], q[:5], qd[:5], "name: missing joint 'joint6'"),
        (NAMES[:5] + ["joint1"], q, qd, "name: duplicated joint 'joint1'"),
        (NAMES, q[:4], qd, "position/velocity: expected 6 values each"),
        (NAMES, np.where(np.arange(6) == 2, np.nan, q), qd,
         "position of joint3: expected a finite value, got nan"),
        (NAMES, q, np.where(np.arange(6) == 4, np.inf, qd),
         "velocity of joint5: expected a finite value, got inf"),
    ]
    for names, q_bad, qd_bad, reason in bad:
        assert answers.silent(q_bad, qd_bad, names), reason
        assert reason in log_text(controller), f"{reason!r} not logged:\n{controller.log_tail()}"
    assert controller.poll() is None

    # gains through the parameter service: validated, the old ones stay on error
    result = _set_parameters(probe, [_double_array("kp", KP[:5] + [-1.0])])
    assert not result.successful and "kp[5]: expected a gain >= 0, got -1.0" in result.reason
    result = _set_parameters(probe, [_double_array("kv", KV[:3])])
    assert not result.successful and "kv: expected 6 gains" in result.reason
    result = _set_parameters(probe, [_double_array("kv", [1.0, 2.0, 3.0, float("nan"), 5.0,
                                                          6.0])])
    assert not result.successful and "kv: expected finite gains" in result.reason
    np.testing.assert_allclose(answers.answer(q, qd), expected, atol=1e-12)
    doubled = [2.0 * x for x in KP]
    result = _set_parameters(probe, [_double_array("kp", doubled)])
    assert result.successful, result.reason
    np.testing.assert_allclose(answers.answer(q, qd),
                               (-np.array(doubled) * q - np.array(KV) * qd)[::-1], atol=1e-12)
    controller.signal(signal.SIGTERM)
    assert_clean_exit(controller)


def test_trajectories_are_validated(launch, probe):
    controller = launch("controller", parameters={"wait_for_trajectory": True,
                                                  "on_start_error": "reject",
                                                  "start_tolerance": 0.05})
    answers = Answers(probe)
    _wait_ready(probe, answers, controller)
    trajectories = probe.publisher(contract.TRAJECTORY.name, JointTrajectory, LATCHED)
    zero = np.zeros(6)
    # no trajectory yet: wait_for_trajectory keeps the controller silent
    assert answers.silent(zero, zero)
    near = np.full(6, 0.01)
    bad = [
        (probe.trajectory([0.0], [near], names=NAMES[:5] + ["elbow"]),
         "joint_names: unknown joint 'elbow'"),
        (probe.trajectory([0.0, 1.0, 1.0], [near, near, near]),
         "points[2].time_from_start: expected strictly increasing times"),
        (probe.trajectory([0.0], [[0.0, np.nan, 0.0, 0.0, 0.0, 0.0]]),
         "points[0].positions: expected finite values"),
        (probe.trajectory([0.0], [near[:4]]), "points[0].positions: expected 6 values"),
        (probe.trajectory([0.0], [np.full(6, 0.5)]),
         "points[0].positions: joint1 is 0.5 rad from the measured position"),
    ]
    for msg, reason in bad:
        trajectories.publish(msg)
        assert probe.spin_until(lambda: reason in log_text(controller), 10.0), \
            f"{reason!r} not logged:\n{controller.log_tail()}"
        assert answers.silent(zero, zero), reason
    assert "rejected (on_start_error = reject)" in log_text(controller)
    trajectories.publish(probe.trajectory([0.0], [near]))
    assert probe.spin_until(lambda: "trajectory accepted" in log_text(controller), 10.0)
    assert "trajectory accepted: 1 point over 0 s" in log_text(controller)  # not "1 points"
    tau = answers.answer(zero, zero)
    assert np.isfinite(tau).all() and np.abs(tau).max() > 0.0
    controller.signal(signal.SIGINT)
    assert_clean_exit(controller)


def test_startup_errors_name_the_parameter(launch, tmp_path):
    bad_robot = tmp_path / "robot.yaml"
    bad_robot.write_text("name: broken\ngravity: [0.0, 0.0]\njoints: []\n")
    cases = [
        ("controller", {"kp": [900.0] * 5}, "kp: expected 6 gains"),
        ("controller", {"kv": [60.0] * 5 + [-1.0]}, "kv[5]: expected a gain >= 0"),
        ("controller", {"control_law": "pid"}, "control_law: expected one of ['ctc', 'pdg']"),
        ("controller", {"robot_description_file": str(bad_robot)}, "robot_description_file:"),
        ("controller", {"robot_description_file": "missing.yaml"},
         "robot_description_file: expected an existing file"),
        ("controller", {"control_law": "pdg", "rate_hz": 500.0, "loop_mode": "realtime",
                        "on_sampling_bound": "refuse"},
         "kv[3]: joint4 has Kv T / B_ii = 1.19 >= 1 at 500 Hz realtime"),
        ("simulator", {"mode": "fast"}, "mode: expected one of ['lockstep', 'realtime']"),
        ("simulator", {"initial_positions": [0.0] * 5}, "initial_positions: expected 6 values"),
        ("simulator", {"disturbance_type": "ramp"}, "disturbance_type: expected one of"),
        ("simulator", {"wrench": [0.0] * 5}, "wrench: expected 6 values"),
        ("simulator", {"rate_hz": 1000}, "rate_hz: expected a float"),
        ("simulator", {"robot_description_file": str(bad_robot)}, "robot_description_file:"),
        ("simulator", {"initial_velocities": "still"},
         "initial_velocities: expected a list of double"),
        ("simulator", {"wait_for_readers": 3}, "wait_for_readers: expected a list of string"),
        ("simulator", {"wait_for_readers": ["arm_recorder", " "]},
         "wait_for_readers: expected node names (like arm_recorder)"),
        ("controller", {"wait_for_readers": [""]},
         "wait_for_readers: expected node names (like arm_recorder)"),
    ]
    procs = [(launch(exe, parameters=params, name=f"{exe}_{i}"), text)
             for i, (exe, params, text) in enumerate(cases)]
    for proc, text in procs:
        code = proc.wait(START_TIMEOUT)
        log = log_text(proc)
        assert code == 2, f"{proc.name}: exit {code}\n{log}"
        assert text in log, f"{proc.name}: {text!r} not in\n{log}"
        assert "Traceback" not in log


def test_sampling_bound_warning_keeps_the_node_up(launch, probe):
    controller = launch("controller", parameters={"control_law": "pdg", "rate_hz": 500.0,
                                                  "loop_mode": "realtime"})
    assert probe.spin_until(lambda: "kv[5]: joint6 has Kv T / B_ii" in log_text(controller),
                            START_TIMEOUT), controller.log_tail()
    probe.spin_for(0.3)
    assert controller.poll() is None
    controller.signal(signal.SIGINT)
    assert_clean_exit(controller)
