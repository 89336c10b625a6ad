"""Security of the running arm: parameters that could make it dangerous (gains, limits, the
model, the loop's timing) are validated when set at run time through the parameter service,
and a rejected change leaves the old value in force (read back, and seen in the torque)."""
import signal

import numpy as np
import pytest

from nodeprobe import START_TIMEOUT, Float64MultiArray, JointState, assert_clean_exit

from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from arm_ros import contract

KP = [100.0, 200.0, 300.0, 400.0, 500.0, 600.0]
KV = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
T = ParameterType


def _value(kind, value):
    field = {T.PARAMETER_DOUBLE_ARRAY: "double_array_value", T.PARAMETER_STRING: "string_value",
             T.PARAMETER_STRING_ARRAY: "string_array_value", T.PARAMETER_DOUBLE: "double_value",
             T.PARAMETER_BOOL: "bool_value", T.PARAMETER_INTEGER: "integer_value"}[kind]
    return ParameterValue(type=kind, **{field: value})


def _p(name, kind, value):
    return Parameter(name=name, value=_value(kind, value))


class Service:
    def __init__(self, probe, node):
        self.probe = probe
        self.clients = {kind: probe.node.create_client(kind, f"/{node}/{name}")
                        for kind, name in ((SetParameters, "set_parameters"),
                                           (SetParametersAtomically, "set_parameters_atomically"),
                                           (GetParameters, "get_parameters"))}
        for client in self.clients.values():
            assert client.wait_for_service(timeout_sec=START_TIMEOUT)

    def _call(self, kind, request):
        future = self.clients[kind].call_async(request)
        assert self.probe.spin_until(future.done, 10.0)
        return future.result()

    def set(self, *parameters):
        return self._call(SetParameters, SetParameters.Request(parameters=list(parameters))).results

    def set_atomically(self, *parameters):
        return self._call(SetParametersAtomically,
                          SetParametersAtomically.Request(parameters=list(parameters))).result

    def get(self, name):
        value = self._call(GetParameters, GetParameters.Request(names=[name])).values[0]
        return {T.PARAMETER_DOUBLE_ARRAY: lambda v: list(v.double_array_value),
                T.PARAMETER_STRING: lambda v: v.string_value,
                T.PARAMETER_DOUBLE: lambda v: v.double_value,
                T.PARAMETER_STRING_ARRAY: lambda v: list(v.string_array_value),
                T.PARAMETER_BOOL: lambda v: v.bool_value}[value.type](value)


@pytest.mark.timeout(90)
def test_controller_runtime_changes_are_validated_and_a_rejection_keeps_the_old_value(
        launch, probe):
    controller = launch("controller", parameters={
        "control_law": "pdg", "kp": KP, "kv": KV, "gravity_compensation": False,
        "on_sampling_bound": "refuse", "rate_hz": 1000.0, "loop_mode": "lockstep"})
    commands = probe.record(contract.COMMANDS.name, Float64MultiArray)
    states = probe.publisher(contract.JOINT_STATES.name, JointState)
    service = Service(probe, "arm_controller")
    t = [0]

    def answer(q, qd):
        """The controller's torque for a state (waits until it is answered)."""
        t[0] += 1
        before = len(commands)
        while len(commands) == before:   # the first states may come before it sees the probe
            states.publish(probe.joint_state(t[0] * 1_000_000, q, qd))
            probe.spin_until(lambda: len(commands) > before, 0.3)
            t[0] += 1
        return np.array(commands[-1].data)

    zero = np.zeros(6)
    answer(zero, zero)                    # held position: q = 0
    q = np.array([0.1, -0.2, 0.05, 0.0, 0.3, -0.1])
    qd = np.array([0.0, 0.1, -0.2, 0.5, 0.0, 0.0])
    old_law = -np.array(KP) * q - np.array(KV) * qd
    np.testing.assert_allclose(answer(q, qd), old_law, atol=1e-12)

    D, S, SA = T.PARAMETER_DOUBLE_ARRAY, T.PARAMETER_STRING, T.PARAMETER_STRING_ARRAY
    rejected = [
        (_p("kp", D, KP[:5] + [-1.0]), "kp[5]: expected a gain >= 0"),
        (_p("kp", D, KP[:5]), "kp: expected 6 gains"),
        (_p("kv", D, KV[:5] + [float("inf")]), "kv: expected finite gains"),
        (_p("kv", D, [1.0, 2.0, 3.0, 4.0, 5.0, 1000.0]), "beyond the sampled PD+G stability"),
        (_p("kp", SA, ["stiff"] * 6), "Wrong parameter type, expected 'Type.DOUBLE_ARRAY'"),
        (_p("control_law", S, "pid"), "control_law: expected one of"),
        (_p("robot_description_file", S, "/tmp/other.yaml"),
         "Trying to set a read-only parameter: robot_description_file"),
        (_p("joints", SA, list(reversed([f"joint{i}" for i in range(1, 7)]))),
         "Trying to set a read-only parameter: joints"),
        (_p("start_tolerance", T.PARAMETER_DOUBLE, 100.0), "read-only parameter: start_tolerance"),
        (_p("state_timeout", T.PARAMETER_DOUBLE, 0.0), "read-only parameter: state_timeout"),
        (_p("wrench", D, [0.0, 0.0, 100.0, 0.0, 0.0, 0.0]), "read-only parameter: wrench"),
        (_p("effort_limits", D, [1e6] * 6), "undeclared parameter"),   # limits: the model's
    ]
    for parameter, reason in rejected:
        (result,) = service.set(parameter)
        assert not result.successful, parameter.name
        assert reason in result.reason, (reason, result.reason)
    # a set of changes is all or nothing: a good kp with a bad kv changes neither
    result = service.set_atomically(_p("kp", D, [2.0 * x for x in KP]),
                                    _p("kv", D, [-1.0] * 6))
    assert not result.successful
    # the old values are still in force: read back, and in the torque
    assert service.get("kp") == KP and service.get("kv") == KV
    assert service.get("control_law") == "pdg"
    np.testing.assert_allclose(answer(q, qd), old_law, atol=1e-12)
    # a valid change is accepted and applied
    (result,) = service.set(_p("kp", D, [2.0 * x for x in KP]))
    assert result.successful, result.reason
    np.testing.assert_allclose(answer(q, qd), -2.0 * np.array(KP) * q - np.array(KV) * qd,
                               atol=1e-12)
    assert controller.poll() is None
    controller.signal(signal.SIGTERM)
    assert_clean_exit(controller)


@pytest.mark.timeout(60)
def test_simulator_parameters_cannot_change_at_run_time(launch, probe):
    simulator = launch("simulator", parameters={"duration": 0.0})
    service = Service(probe, "arm_simulator")
    D, S = T.PARAMETER_DOUBLE, T.PARAMETER_STRING
    for parameter in (_p("rate_hz", D, 10.0), _p("on_command_timeout", S, "zero"),
                      _p("robot_description_file", S, "/tmp/other.yaml"),
                      _p("divergence_velocity_factor", D, 1e9),
                      _p("disturbance_magnitude", T.PARAMETER_DOUBLE_ARRAY, [100.0] * 6)):
        (result,) = service.set(parameter)
        assert not result.successful, parameter.name
    assert service.get("rate_hz") == 1000.0 and service.get("on_command_timeout") == "hold"
    assert simulator.poll() is None
    simulator.signal(signal.SIGINT)
    assert_clean_exit(simulator)
