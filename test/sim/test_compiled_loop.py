"""The compiled closed loop (arm_sim.compiled) against the Python loop it replaces
(arm_loop.run, engine="python"), the readable reference: every feature, to 1e-12.

The reference is the loop through the Plant and Controller objects, each of which the other
test folders hold against physics (closed-form CTC error dynamics, static balances, energy,
DOP853); here the compiled loop must reproduce it state by state and torque by torque.
"""
import numpy as np
import pytest

from arm_control.reference import JointTrajectory
from arm_model import Robot, config_file, fast
from arm_model.description import read_yaml
from arm_loop import ControllerSettings, LoopSettings, PlantSettings, run_closed_loop
from arm_report.metrics import cartesian_errors
from arm_sim import compiled
from arm_sim.disturbance import Disturbance
from arm_sim.plant import PlantDivergence, seconds, step_time_ns

TARGET = np.deg2rad([30.0, -20.0, 40.0, 10.0, -30.0, 20.0])
Q0 = np.array([0.1, -0.2, 0.3, 0.0, 0.2, -0.1])
FIELDS = ("t", "q", "qd", "tau_applied", "tau_command", "q_d", "qd_d", "qdd_d", "q_final",
          "qd_final")


def _robot(effort=None, mass_factor=1.0, friction=False):
    data = read_yaml(config_file("robot_friction.yaml" if friction else "robot.yaml"))
    for joint in data["joints"]:
        joint["link"]["mass"] = joint["link"]["mass"] * mass_factor
        if effort is not None:
            joint["limits"]["effort"] = effort
    return Robot.from_dict(data)


def _smooth(names):
    times = np.linspace(0.0, 0.6, 7)
    phase = np.arange(6)
    positions = np.array([Q0 + 0.3 * np.sin(2.0 * t + phase) - 0.3 * np.sin(phase)
                          for t in times])
    velocities = np.array([0.6 * np.cos(2.0 * t + phase) for t in times])
    accelerations = np.array([-1.2 * np.sin(2.0 * t + phase) for t in times])
    return JointTrajectory(names, times, positions, velocities, accelerations)


def _step(names):
    return JointTrajectory(names, [0.0], [TARGET])


# Near the end stops, a step beyond them: joints 1 and 3 pushed into their upper stops (both
# in the same step, so the stops act together), joint 5 into its lower one.
NEAR_STOPS = np.array([2.9, -0.2, 2.95, 0.0, -2.9, -0.1])
BEYOND = np.array([3.4, -0.2, 3.5, 0.0, -3.4, -0.1])


def _beyond(names):
    return JointTrajectory(names, [0.0], [BEYOND])


def _fast(names):
    """Out and back in 0.6 s, joint6 at up to 5.2 rad/s: beyond the divergence bound of a
    factor of 1.2 (3.6 rad/s). A plant that refuses those steps is stopped where it is each
    time, and the controller takes it on from rest."""
    times = np.linspace(0.0, 0.6, 13)
    w = 2.0 * np.pi / 0.6
    amplitude = np.array([0.2, 0.2, 0.2, 0.2, 0.2, 1.0])
    positions = Q0 + np.outer(0.5 * (1.0 - np.cos(w * times)), amplitude)
    velocities = np.outer(0.5 * w * np.sin(w * times), amplitude)
    accelerations = np.outer(0.5 * w * w * np.cos(w * times), amplitude)
    return JointTrajectory(names, times, positions, velocities, accelerations)


ROBOT = _robot()
NAMES = ROBOT.joint_names

# name -> the case's plant and controller settings (fields of PlantSettings and
# ControllerSettings besides the robot), robots, trajectory and hold; each one feature
CASES = {
    "ctc step": dict(trajectory=_step(NAMES)),
    "pdg step": dict(controller=dict(control_law="pdg"), trajectory=_step(NAMES)),
    "pdg without gravity": dict(controller=dict(control_law="pdg", gravity_compensation=False),
                                trajectory=_step(NAMES)),
    "ctc smooth path, started late": dict(trajectory=_smooth(NAMES), trajectory_start=0.05),
    "hold the first position (no trajectory)": dict(controller=dict(control_law="pdg")),
    "per-joint gains": dict(trajectory=_step(NAMES), controller=dict(
        kp=np.linspace(400.0, 1600.0, 6), kv=np.linspace(40.0, 80.0, 6))),
    "saturation": dict(plant_robot=_robot(effort=8.0), trajectory=_step(NAMES)),
    "saturation, pdg": dict(plant_robot=_robot(effort=8.0), controller=dict(control_law="pdg"),
                            trajectory=_step(NAMES)),
    "friction": dict(plant_robot=_robot(friction=True), trajectory=_smooth(NAMES)),
    "wrong controller model": dict(controller_robot=_robot(mass_factor=1.3),
                                   trajectory=_smooth(NAMES)),
    "disturbance step": dict(trajectory=_step(NAMES), plant=dict(
        disturbance_type="step", disturbance_magnitude=np.linspace(-2.0, 2.0, 6),
        disturbance_start=0.1)),
    "disturbance sine": dict(trajectory=_smooth(NAMES), plant=dict(
        disturbance_type="sine", disturbance_magnitude=np.full(6, 1.5), disturbance_start=0.05,
        disturbance_frequency=7.0)),
    "disturbance noise": dict(trajectory=_smooth(NAMES), plant=dict(
        disturbance_type="noise", disturbance_magnitude=np.full(6, 0.8), disturbance_start=0.02,
        disturbance_seed=7)),
    "disturbance noise, pdg": dict(controller=dict(control_law="pdg"), trajectory=_step(NAMES),
                                   plant=dict(disturbance_type="noise", disturbance_seed=3,
                                              disturbance_magnitude=np.linspace(0.1, 1.0, 6))),
    "wrench unknown to the controller": dict(trajectory=_smooth(NAMES), plant=dict(
        wrench=(0.0, 0.0, 19.62, 0.3, 0.0, -0.2), wrench_start=0.1, wrench_stop=0.4)),
    "wrench known to the controller": dict(
        trajectory=_smooth(NAMES),
        plant=dict(wrench=(5.0, -3.0, 19.62, 0.3, 0.1, -0.2), wrench_start=0.1),
        controller=dict(wrench=(5.0, -3.0, 19.62, 0.3, 0.1, -0.2), wrench_start=0.1)),
    "wrench told otherwise than applied": dict(
        trajectory=_smooth(NAMES), plant=dict(wrench=(0.0, 0.0, 19.62, 0.0, 0.0, 0.0)),
        controller=dict(wrench=(0.0, 0.0, 9.81, 0.0, 0.0, 0.0), wrench_start=0.2)),
    "command delay": dict(trajectory=_step(NAMES), plant=dict(mode="realtime")),
    "command delay, pdg": dict(controller=dict(control_law="pdg"), trajectory=_step(NAMES),
                               plant=dict(mode="realtime")),
    "substeps": dict(trajectory=_smooth(NAMES), plant=dict(substeps=3)),
    "slow rate": dict(trajectory=_smooth(NAMES), plant=dict(rate_hz=250.0)),
    "odd rate": dict(trajectory=_smooth(NAMES), plant=dict(rate_hz=333.0)),
    "initial velocities": dict(trajectory=_step(NAMES),
                               plant=dict(initial_velocities=np.full(6, 0.3))),
    "hold continuous": dict(trajectory=_smooth(NAMES), hold="continuous"),
    "hold continuous, pdg, disturbed, known wrench, substeps": dict(
        controller=dict(control_law="pdg", wrench=(0.0, 0.0, 9.81, 0.0, 0.0, 0.0)),
        trajectory=_smooth(NAMES), hold="continuous",
        plant=dict(substeps=2, disturbance_type="noise", disturbance_magnitude=np.full(6, 0.5),
                   disturbance_seed=11, wrench=(0.0, 0.0, 9.81, 0.0, 0.0, 0.0))),
    "hold continuous, saturated": dict(plant_robot=_robot(effort=8.0), hold="continuous",
                                       trajectory=_step(NAMES)),
    "end stops": dict(trajectory=_beyond(NAMES), plant=dict(initial_positions=NEAR_STOPS)),
    "end stops, pdg, delay": dict(trajectory=_beyond(NAMES), controller=dict(control_law="pdg"),
                                  plant=dict(initial_positions=NEAR_STOPS, mode="realtime")),
    "end stops, hold continuous": dict(trajectory=_beyond(NAMES), hold="continuous",
                                       plant=dict(initial_positions=NEAR_STOPS)),
    "frozen, then resumed": dict(trajectory=_fast(NAMES),
                                 plant=dict(divergence_velocity_factor=1.2)),
    "frozen, then resumed, hold continuous": dict(
        trajectory=_fast(NAMES), hold="continuous", plant=dict(divergence_velocity_factor=1.2)),
}


def _settings(case, duration=0.7, **plant) -> LoopSettings:
    spec = CASES[case]
    plant_robot = spec.get("plant_robot", ROBOT)
    return LoopSettings(
        PlantSettings(plant_robot, **{"initial_positions": Q0, "duration": duration,
                                      **spec.get("plant", {}), **plant}),
        ControllerSettings(spec.get("controller_robot", plant_robot),
                           **spec.get("controller", {})),
        hold=spec.get("hold", "zoh"))


def _run(engine, case, duration=0.7):
    spec = CASES[case]
    return run_closed_loop(_settings(case, duration), spec.get("trajectory"),
                           trajectory_start=spec.get("trajectory_start", 0.0), engine=engine)


def _assert_equal(fast_run, reference):
    for name in FIELDS:
        a, b = getattr(fast_run, name), getattr(reference, name)
        assert a.shape == b.shape, name
        np.testing.assert_allclose(a, b, rtol=0.0, atol=1e-12, err_msg=name)


@pytest.mark.parametrize("case", list(CASES))
def test_compiled_loop_equals_the_python_loop(case):
    reference = _run("python", case)
    fast_run = _run("compiled", case)
    frozen = case.startswith("frozen")
    assert (reference.divergence is None and fast_run.divergence is None) != frozen
    # the states at t = 0 .. 0.7 s, as the simulator node publishes them
    rate = CASES[case].get("plant", {}).get("rate_hz", 1000.0)
    assert len(reference.t) == int(round(0.7 * rate)) + 1
    _assert_equal(fast_run, reference)
    assert fast_run.frozen == reference.frozen
    # the run must be one where the feature acts: the arm moves and the torques are not zero
    assert np.max(np.abs(reference.tau_applied)) > 0.1
    if case.startswith("end stops"):  # pressed against the stops, at them exactly
        for j, limit in ((0, 3.05), (2, 3.05), (4, -3.05)):
            assert np.any(reference.q[:, j] == limit), j
        assert np.all(np.abs(reference.q) <= 3.05)
    if frozen:  # refused steps, each stopping the arm where it was, then it moved on
        assert str(fast_run.divergence) == str(reference.divergence)
        assert reference.frozen > 0
        stopped = (np.all(np.diff(reference.q, axis=0) == 0.0, axis=1)
                   & np.all(reference.qd[1:] == 0.0, axis=1))
        assert stopped.sum() == reference.frozen and not stopped[-100:].any()
        assert np.all(np.abs(reference.qd[:, 5]) <= 3.6)


def test_saturation_is_reached_in_its_case():
    run = _run("compiled", "saturation")
    assert np.max(np.abs(run.tau_applied)) == pytest.approx(8.0, abs=1e-12)


def _noise_run(rate_hz, kv, duration):
    """compiled.run_loop on a plant with a noise disturbance; (LoopResult-like tuple, the
    disturbance it drew from)."""
    from arm_control.controller import Controller
    from arm_sim.plant import Plant
    d = Disturbance("noise", np.full(6, 0.5), seed=21)
    plant = Plant(ROBOT, Q0, rate_hz=rate_hz, disturbance=d)
    controller = Controller(ROBOT, "pdg", np.full(6, 900.0), np.full(6, kv))
    controller.set_trajectory(_step(NAMES), 0.0, plant.q)
    steps = int(round(duration * rate_hz))
    return compiled.run_loop(plant, controller, steps), d


@pytest.mark.parametrize("rate_hz, kv, duration", [(1000.0, 60.0, 0.1), (100.0, 600.0, 5.0)],
                         ids=["whole run", "diverged"])
def test_the_noise_generator_advances_by_the_steps_the_loop_ran(rate_hz, kv, duration):
    """One draw per step the loop ran, as Plant.step makes them: the caller's generator
    then gives what a fresh one gives after that many draws."""
    (t, *_), d = _noise_run(rate_hz, kv, duration)
    fresh = Disturbance("noise", np.full(6, 0.5), seed=21)
    fresh.torques(t)
    np.testing.assert_array_equal(d.torque(10.0), fresh.torque(10.0))


def _diverging(engine, mode="lockstep", on_divergence="exit"):
    """PD+G with Kv T / B_ii far beyond 2 at 100 Hz: the sampled loop blows up."""
    plant = PlantSettings(ROBOT, rate_hz=100.0, duration=5.0, initial_positions=Q0, mode=mode,
                          disturbance_type="noise", disturbance_magnitude=np.full(6, 0.5),
                          disturbance_seed=5, on_divergence=on_divergence)
    told = ControllerSettings(ROBOT, control_law="pdg", kp=np.full(6, 900.0),
                              kv=np.full(6, 600.0))
    return run_closed_loop(LoopSettings(plant, told), _step(NAMES), engine=engine)


@pytest.mark.parametrize("mode", ["lockstep", "realtime"], ids=["lockstep", "delay"])
def test_divergence_ends_both_loops_at_the_same_step_with_the_same_error(mode):
    reference = _diverging("python", mode)
    fast_run = _diverging("compiled", mode)
    assert isinstance(reference.divergence, PlantDivergence)
    assert isinstance(fast_run.divergence, PlantDivergence)
    assert str(fast_run.divergence) == str(reference.divergence)
    assert (fast_run.divergence.t, fast_run.divergence.joint) == (reference.divergence.t,
                                                                   reference.divergence.joint)
    assert len(reference.t) < 500  # it did end early
    _assert_equal(fast_run, reference)


@pytest.mark.parametrize("mode", ["lockstep", "realtime"], ids=["lockstep", "delay"])
def test_a_freeze_holds_both_loops_alike_to_the_end(mode):
    reference = _diverging("python", mode, "freeze")
    fast_run = _diverging("compiled", mode, "freeze")
    assert str(fast_run.divergence) == str(reference.divergence)
    assert len(reference.t) == 501 and fast_run.frozen == reference.frozen > 0
    _assert_equal(fast_run, reference)
    exits = _diverging("python", mode, "exit")  # the same first refusal ends that run
    assert str(exits.divergence) == str(reference.divergence)
    # frozen: the arm stopped where it was, nothing applied
    first = len(exits.t) - 1
    np.testing.assert_array_equal(reference.q[first + 1], reference.q[first])
    np.testing.assert_array_equal(reference.qd[first + 1], np.zeros(6))
    np.testing.assert_array_equal(reference.tau_applied[first], np.zeros(6))


def test_non_finite_state_divergence_has_the_same_message():
    """Velocities so large the first step overflows (their Coriolis terms, qd^2, pass the
    largest double) under PD+G, whose command stays finite: 'state is not finite' from
    both."""
    messages = []
    for engine in ("python", "compiled"):
        plant = PlantSettings(ROBOT, duration=0.01, initial_positions=Q0,
                              initial_velocities=np.full(6, 1e200), on_divergence="exit")
        run = run_closed_loop(LoopSettings(plant, ControllerSettings(ROBOT, control_law="pdg")),
                              _step(NAMES), engine=engine)
        messages.append(str(run.divergence))
        assert len(run.t) == 1
    assert messages[0] == messages[1]
    assert "not finite" in messages[0]


def test_step_times_are_the_nodes_integer_nanosecond_clock():
    for rate in (1000.0, 333.0, 250.0, 7.0):
        expected = [seconds(step_time_ns(k, rate)) for k in range(5000)]
        np.testing.assert_array_equal(compiled.step_times(5000, rate), expected)


def test_disturbance_sequence_equals_calls_of_torque():
    times = compiled.step_times(300, 1000.0)
    for kind, extra in (("step", {}), ("sine", {"frequency": 3.0}), ("noise", {"seed": 4})):
        one = Disturbance(kind, np.linspace(0.5, 1.0, 6), start=0.1, **extra)
        other = Disturbance(kind, np.linspace(0.5, 1.0, 6), start=0.1, **extra)
        np.testing.assert_array_equal(one.torques(times), [other.torque(t) for t in times])


def test_allocation_free_dynamics_equal_the_allocating_ones(rng):
    params = fast.unpack(ROBOT.packed_model)
    data = fast.make_data(6)
    out = np.empty(6)
    for _ in range(50):
        q, qd, x, w = rng.normal(size=6), rng.normal(size=6), rng.normal(size=6), rng.normal(size=6)
        fast.forward_dynamics_into(params, q, qd, x, w, data, out)
        np.testing.assert_array_equal(out, ROBOT.forward_dynamics(q, qd, x, w))
        # and the dynamics themselves: B qdd + N = tau
        np.testing.assert_allclose(ROBOT.inverse_dynamics(q, qd, out, w), x, atol=1e-10)
        fast.inverse_dynamics_into(params, q, qd, x, w, data, out)
        np.testing.assert_array_equal(out, ROBOT.inverse_dynamics(q, qd, x, w))


def test_flange_errors_equal_the_metrics(rng):
    q = rng.normal(size=(40, 6))
    q_d = q + 1e-3 * rng.normal(size=(40, 6))
    position, orientation = compiled.flange_errors(ROBOT.packed_model, q, q_d)
    expected_position, expected_orientation = cartesian_errors(ROBOT, q, q_d)
    np.testing.assert_allclose(position, expected_position, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(orientation, expected_orientation, rtol=1e-12, atol=1e-15)


def test_unknown_engine_is_refused():
    with pytest.raises(ValueError, match="engine: expected one of"):
        run_closed_loop(_settings("ctc step"), engine="fortran")
