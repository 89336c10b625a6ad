"""Scenario files: the shipped ones, name resolution, and bad files rejected with named errors."""
import math

import numpy as np
import pytest
import yaml

from arm_model import config_dir
from arm_planner import (PlanningError, ScenarioError, load_scenario, make_plan, plan,
                         resolve)
from arm_planner.cartesian import arm_jacobians


def test_step_scenario_is_a_pure_step_from_home(robot):
    scenario = load_scenario("step", robot)
    assert scenario.kind == "step"
    assert np.array_equal(scenario.initial_positions, np.zeros(6))
    assert np.allclose(np.degrees(scenario.target), [30, -45, 60, 20, 45, -30], atol=1e-12)
    trajectory = plan(scenario, robot)
    assert trajectory.times.tolist() == [0.0]
    assert np.array_equal(trajectory.positions[0], scenario.target)
    assert not trajectory.velocities.any() and not trajectory.accelerations.any()
    q, qd, qdd = trajectory.sample(0.0)  # the target from t = 0: a step, no ramp
    assert np.array_equal(q, scenario.target) and not qd.any() and not qdd.any()
    assert scenario.duration > 0.0


def test_step_target_is_inside_limits_and_well_conditioned(robot):
    target = load_scenario("step", robot).target
    for value, (lower, upper) in zip(target, robot.position_limits):
        assert lower + 1.0 < value < upper - 1.0  # a radian or more from every limit
    assert abs(math.sin(target[4])) >= math.sin(math.radians(45.0)) - 1e-12  # wrist
    arm = np.linalg.svd(arm_jacobians(robot, target[None, :])[0], compute_uv=False)
    assert arm[-1] > 0.08  # m/rad: no shoulder or elbow singularity
    assert np.linalg.svd(robot.jacobian(target), compute_uv=False)[-1] > 0.07


def test_pick_place_starts_on_its_path_and_fits_within_duration(robot):
    scenario = load_scenario("pick_place", robot)
    assert scenario.kind == "cartesian" and len(scenario.times) == 9  # 8 segments
    first = robot.fkine(scenario.initial_positions)
    assert np.abs(first - scenario.path.pose(0)).max() < 1e-9
    result = make_plan(scenario, robot, "clamped", 20)
    assert result.time_scale == 1.0
    assert result.trajectory.duration <= scenario.duration
    assert np.abs(result.trajectory.positions[0] - scenario.initial_positions).max() < 1e-9
    # inside the robot's limits with the scenario's own acceleration limit
    assert np.abs(result.trajectory.velocities).max() < robot.velocity_limits.min()
    assert np.abs(result.trajectory.accelerations).max() <= scenario.limits.acceleration.min()


def test_natural_and_clamped_plans_differ_only_in_end_conditions(robot):
    scenario = load_scenario("pick_place", robot)
    clamped = plan(scenario, robot, "clamped", 5)
    natural = plan(scenario, robot, "natural", 5)
    assert np.abs(clamped.positions - natural.positions).max() < 1e-12  # same via points
    assert np.abs(clamped.velocities[[0, -1]]).max() < 1e-12
    assert np.abs(natural.accelerations[[0, -1]]).max() < 1e-12


def test_names_and_paths_resolve_to_the_same_file():
    expected = config_dir() / "scenarios" / "step.yaml"
    assert resolve("step") == expected
    assert resolve("scenarios/step.yaml") == expected
    assert resolve(str(expected)) == expected
    with pytest.raises(ScenarioError, match="nope: scenario file not found"):
        resolve("nope")


GOOD_CARTESIAN = {
    "type": "cartesian", "duration": 3.0, "ik_seed_deg": [0, 0, 0, 0, -20, 0],
    "waypoints": [{"time": 0.0, "position": [0.5, -0.1, -0.3], "zyz_deg": [0, 180, 180]},
                  {"time": 1.0, "position": [0.5, 0.1, -0.3], "quaternion_xyzw": [1, 0, 0, 0]},
                  {"time": 2.0, "position": [0.5, 0.1, -0.25], "zyz": [0, math.pi, math.pi]}],
}


def write(tmp_path, data, name="bad.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return path


def edited(**changes):
    data = yaml.safe_load(yaml.safe_dump(GOOD_CARTESIAN))
    for key, value in changes.items():
        target, *rest = key.split("__")
        if rest:  # waypoints__1__time=... edits waypoint 1's time
            item = data[target][int(rest[0])]
            if value is None:
                del item[rest[1]]
            else:
                item[rest[1]] = value
        elif value is None:
            del data[target]
        else:
            data[target] = value
    return data


def test_good_cartesian_file_loads_all_orientation_spellings(tmp_path, robot):
    scenario = load_scenario(write(tmp_path, GOOD_CARTESIAN, "good.yaml"), robot)
    matrices = scenario.path.rotations.as_matrix()
    assert np.abs(matrices - np.diag([1.0, -1.0, -1.0])).max() < 1e-12  # all three: tool down
    assert scenario.name == "good" and scenario.profile == "linear"
    assert plan(scenario, robot, "clamped", 4).duration == 2.0


@pytest.mark.parametrize("data, match", [
    (edited(duration=None),
     r"duration: expected the run length in s \(key 'duration' is required\)"),
    (edited(waypoints__1__time=None), r"waypoints\[1\]: expected key 'time'"),
    (edited(waypoints__2__position=None), r"waypoints\[2\]: expected key 'position'"),
    (edited(waypoints__2__time=1.0), r"waypoints\[2\].time: expected a time greater than "
                                     r"waypoints\[1\].time = 1 s \(strictly increasing\), got 1.0"),
    (edited(waypoints__1__position=[0.5, float("nan"), -0.3]),
     r"waypoints\[1\].position\[1\]: expected a finite number, got nan"),
    (edited(waypoints__0__time=float("nan")), r"waypoints\[0\].time: expected a finite number"),
    (edited(waypoints__0__time="soon"), r"waypoints\[0\].time: expected a number, got 'soon'"),
    (edited(waypoints__1__quaternion_xyzw=[1, 0, 0, 0.1]),
     r"waypoints\[1\].quaternion_xyzw: expected a unit quaternion .* norm 1.00498"),
    (edited(waypoints__1__zyz_deg=[0, 180, 0]),
     r"waypoints\[1\]: expected exactly one orientation key .* "
     r"got \['zyz_deg', 'quaternion_xyzw'\]"),
    (edited(waypoints__0__zyz_deg=None),
     r"waypoints\[0\]: expected exactly one orientation key"),
    (edited(waypoints__0__zyz_deg=[0, 180]),
     r"waypoints\[0\].zyz_deg: expected a list of 3 numbers"),
    (edited(ik_seed_deg=[0, 0, 0]), r"ik_seed_deg: expected a list of 6 numbers"),
    (edited(speed=1.0), r"speed: expected one of the keys .* \(unknown key\)"),
    (edited(type="spline"),
     r"type: expected one of \['step', 'joint', 'cartesian'\], got 'spline'"),
    (edited(duration=1.5), r"duration: expected a run length >= the last waypoint's time 2 s"),
    (edited(waypoints=[]), r"waypoints: expected a non-empty list of waypoints"),
    (edited(limits={"acceleration": -1}), r"limits.acceleration: expected a positive number"),
    (edited(limits={"time_scaling": "yes"}), r"limits.time_scaling: expected true or false"),
    (edited(profile="fast"), r"profile: expected one of \['linear', 'smooth'\], got 'fast'"),
    (edited(waypoints__0__position=[2.0, 0.0, -0.3]),
     r"waypoints\[0\]: expected a reachable pose \(position \[2.0, 0.0, -0.3\] m, .* m away"),
    ({"type": "step", "duration": 1.0}, r"target: expected key 'target' \(rad\) or 'target_deg'"),
    ({"type": "step", "duration": 1.0, "target": [0] * 6, "target_deg": [0] * 6},
     r"target: expected only one of 'target' \(rad\) and 'target_deg' \(deg\)"),
    ({"type": "step", "duration": 1.0, "target_deg": [0, 0, 180, 0, 0, 0]},
     r"target\[2\] \(joint3\): expected a position within the joint limits \[-3.05, 3.05\] rad, "
     r"got 3.14159 rad \(180 deg\)"),
    ({"type": "joint", "duration": 1.0, "waypoints": [{"time": 0.0, "positions": [0] * 5}]},
     r"waypoints\[0\].positions: expected a list of 6 numbers"),
    ("type: [cartesian", r"not valid YAML"),
    ("- 1\n- 2\n", r"\(top level\): expected a mapping"),
])
def test_bad_scenario_rejected_naming_file_key_and_waypoint(tmp_path, robot, data, match):
    path = write(tmp_path, data)
    with pytest.raises(ScenarioError, match=match) as caught:
        load_scenario(path, robot)
    assert str(caught.value).startswith(f"{path}: ")
    assert "\n" not in str(caught.value)


def test_unreachable_later_waypoint_rejected_when_planned(tmp_path, robot):
    path = write(tmp_path, edited(waypoints__2__position=[0.5, 0.1, -0.9]))
    scenario = load_scenario(path, robot)
    with pytest.raises(PlanningError, match=rf"^{path}: waypoint 2 \(via point 2, t = 2 s, "
                                            r"position \[0.5, 0.1, -0.9\] m.*no IK solution"):
        plan(scenario, robot, "clamped", 1)


def test_joint_scenario_plans_through_its_waypoints(tmp_path, robot):
    data = {"type": "joint", "duration": 3.0, "waypoints": [
        {"time": 0.0, "positions_deg": [0, 0, 0, 0, 30, 0]},
        {"time": 1.0, "positions_deg": [10, -20, 30, 0, 40, 10]},
        {"time": 2.5, "positions": [0.1, -0.2, 0.3, 0.1, 0.5, 0.0]}]}
    scenario = load_scenario(write(tmp_path, data, "joint.yaml"), robot)
    assert np.allclose(np.degrees(scenario.initial_positions), [0, 0, 0, 0, 30, 0])
    trajectory = plan(scenario, robot, "natural")
    assert trajectory.times.tolist() == [0.0, 1.0, 2.5]
    assert np.abs(trajectory.positions - scenario.joint_waypoints).max() < 1e-15
