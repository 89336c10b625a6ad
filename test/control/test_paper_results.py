"""The paper's pick-and-place result explained: with its natural spline the reference starts
with a velocity the arm at rest does not have, which CTC can only correct through its error
dynamics; with the clamped spline a continuous-time CTC tracks to numerical precision."""
import numpy as np
import pytest

from arm_loop import ControllerSettings, LoopSettings, PlantSettings, run_closed_loop
from arm_planner.planner import make_plan
from arm_planner.scenario import load_scenario


@pytest.fixture(scope="module")
def pick_place(robot):
    return load_scenario("pick_place", robot)


def _ctc(robot, scenario, spline, hold):
    plan = make_plan(scenario, robot, spline, 10)
    plant = PlantSettings(robot, duration=plan.duration,
                          initial_positions=scenario.initial_positions)
    result = run_closed_loop(LoopSettings(plant, ControllerSettings(robot, control_law="ctc"),
                                          hold=hold), plan.trajectory)
    return plan, result, np.degrees(np.sqrt(np.mean(result.e ** 2, axis=0)))


def test_clamped_spline_continuous_ctc_tracks_to_numerical_precision(robot, pick_place):
    _, _, rms = _ctc(robot, pick_place, "clamped", "continuous")
    assert rms.max() < 1e-8


def test_natural_spline_starts_with_a_velocity_jump_that_ctc_pays_for(robot, pick_place):
    plan, result, rms = _ctc(robot, pick_place, "natural", "continuous")
    v0 = plan.trajectory.velocities[0]  # rad/s, while the arm starts at rest
    # CTC's error dynamics e'' + Kv e' + Kp e = 0 (wn = 30 rad/s, critically damped) from
    # e(0) = 0, de(0) = v0: e(t) = v0 t exp(-wn t), whose peak is v0 / (wn e) at t = 1 / wn
    wn = 30.0
    early = result.t < 0.2
    peak = np.abs(result.e[early]).max(axis=0)
    moving = np.abs(v0) > 1e-6
    np.testing.assert_allclose(peak[moving], np.abs(v0[moving]) / (wn * np.e), rtol=1e-3)
    _, _, rms_clamped = _ctc(robot, pick_place, "clamped", "continuous")
    assert np.all(rms[moving] > 1e4 * rms_clamped[moving])


def test_sampled_ctc_error_is_the_zero_order_hold(robot, pick_place):
    """At 1 kHz with the torque held over each period the error is O(T): ~1e-3 deg."""
    _, _, rms = _ctc(robot, pick_place, "clamped", "zoh")
    assert 1e-5 < rms.max() < 1e-2
