"""Numerical edge cases: the wrist singularity q5 = 0 along a path, a pose at the workspace
boundary, a trajectory with huge accelerations (torques saturate at the effort limits, and it
is reported), and an integration divergence in a full run (detected, reported, clean stop)."""
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

from nodeprobe import (effort_limited_description, LATCHED, NAMES, START_TIMEOUT, JointState, JointTrajectory,
                       assert_clean_exit, log_text, stamp_ns)

from arm_control.reference import JointTrajectory as Reference
from arm_model import IKError, config_file
from arm_loop import ControllerSettings, LoopSettings, PlantSettings, run_closed_loop
from arm_ros import contract


def _cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "arm_motion", *args], capture_output=True,
                          text=True, timeout=90, env=env)


def _track(robot, start, end):
    reference = Reference(NAMES, [0.0, 1.0], [start, end], np.zeros((2, 6)))
    return run_closed_loop(LoopSettings(PlantSettings(robot, duration=1.2,
                                                      initial_positions=start),
                                        ControllerSettings(robot)), reference)


def test_joint_path_through_the_wrist_singularity_is_tracked(robot):
    # q5 goes from +0.3 through 0 to -0.3 rad: singular for the Cartesian map only; CTC in
    # joint space does not care (B(q) stays positive definite). The same motion of q5 from
    # 1.3 to 0.7 rad, far from the singularity, is the yardstick for the sampled loop's error.
    start = np.array([0.2, -0.3, 0.4, 0.5, 0.3, -0.2])
    end = start * np.array([1, 1, 1, 1, -1, 1])
    result = _track(robot, start, end)
    assert result.divergence is None
    crossing = np.argmin(np.abs(result.q[:, 4]))
    assert abs(result.q[crossing, 4]) < 1e-3                      # it passed q5 = 0
    assert np.linalg.svd(robot.jacobian(result.q[crossing]), compute_uv=False)[-1] < 1e-3
    assert np.isfinite(result.tau_command).all()
    offset = np.array([0, 0, 0, 0, 1.0, 0])
    away = _track(robot, start + offset, end + offset)
    error = np.abs(np.rad2deg(result.q_d - result.q)).max()
    error_away = np.abs(np.rad2deg(away.q_d - away.q)).max()
    assert error < 1e-2 and error <= 10 * error_away, (error, error_away)


def _cartesian(tmp_path, name, waypoints, seed_deg):
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump({
        "name": name, "type": "cartesian", "duration": 3.0, "profile": "smooth",
        "ik_seed_deg": seed_deg, "waypoints": waypoints}))
    return path


def _pose(robot, q):
    from scipy.spatial.transform import Rotation
    pose = robot.fkine(np.asarray(q, dtype=float))
    zyz = np.degrees(Rotation.from_matrix(pose[:3, :3]).as_euler("ZYZ"))
    return pose[:3, 3].tolist(), zyz.tolist()


def test_cartesian_path_through_the_wrist_singularity_is_refused_naming_the_via_point(
        robot, tmp_path):
    # a straight flange path whose middle has q5 = 0 (forearm and tool aligned)
    q_a = np.radians([-10.0, 10.0, 20.0, 0.0, 20.0, 0.0])
    q_b = np.radians([10.0, 10.0, 20.0, 0.0, -20.0, 0.0])
    waypoints = []
    for t, q in ((0.0, q_a), (2.0, q_b)):
        position, zyz = _pose(robot, q)
        waypoints.append({"time": t, "position": position, "zyz_deg": zyz})
    scenario = _cartesian(tmp_path, "through_wrist", waypoints, np.degrees(q_a).tolist())
    result = _cli("run", "--scenario", str(scenario), "--transport", "inproc", "--no-plots",
                  "--quiet", "--out", str(tmp_path / "out"))
    assert result.returncode == 2, result.stderr
    line = result.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line
    assert "through_wrist.yaml" in line and "via point" in line
    assert "of the wrist singularity" in line or "branch jump: the wrist" in line, line


def test_workspace_boundary_pose_is_solved_or_refused_clearly(robot):
    # the arm stretched out (elbow singularity, q3 = 90 deg): the flange at the edge of the
    # workspace. IK either returns a joint vector reaching that pose or refuses with IKError;
    # a point 1 cm beyond the edge is refused, never a NaN or a wrong pose
    q_edge = np.radians([0.0, 0.0, 90.0, 0.0, 30.0, 0.0])
    pose = robot.fkine(q_edge)
    try:
        q = robot.ikine(pose, q_edge + 0.05)
    except IKError as error:
        assert str(error)
    else:
        assert np.isfinite(q).all()
        np.testing.assert_allclose(robot.fkine(q), pose, atol=1e-6)
    # 5 % farther from the shoulder (the origin of frame 1), same orientation: out of reach
    shoulder = np.array([0.0, 0.0, robot.dh[0, 2]])   # dh rows: a, alpha, d, offset
    beyond = pose.copy()
    beyond[:3, 3] = shoulder + 1.05 * (pose[:3, 3] - shoulder)
    with pytest.raises(IKError, match="unreachable"):
        robot.ikine(beyond, q_edge)
    _, zyz = _pose(robot, q_edge)
    far = beyond[:3, 3].tolist()
    result = _cli("ik", "--zyz-deg", *map(str, zyz), "--", *map(str, far))
    assert result.returncode == 2 and "unreachable" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


EFFORT = [40.0, 60.0, 30.0, 5.0, 5.0, 2.0]  # N m


@pytest.fixture
def limited(tmp_path):
    return effort_limited_description(tmp_path, EFFORT)


@pytest.mark.timeout(90)
def test_huge_accelerations_saturate_at_the_effort_limits_and_are_reported(launch, probe,
                                                                            limited):
    # 1 rad in 50 ms on every joint: CTC asks for far more torque than the limits allow
    q0 = np.zeros(6)
    target = np.full(6, 1.0)
    states = probe.record(contract.JOINT_STATES.name, JointState)
    outputs = probe.record(contract.OUTPUT.name, JointState)
    probe.publisher(contract.TRAJECTORY.name, JointTrajectory, LATCHED).publish(
        probe.trajectory([0.0, 0.05], [q0, target], velocities=[np.zeros(6), np.zeros(6)]))
    simulator = launch("simulator", parameters={"duration": 0.5, "initial_positions": q0.tolist(),
                                                "robot_description_file": str(limited),
                                                "wait_for_readers": ["probe"]})  # + the probe
    assert probe.spin_until(lambda: probe.node.count_publishers(contract.JOINT_STATES.name) > 0,
                            START_TIMEOUT)
    controller = launch("controller", parameters={"wait_for_trajectory": True,
                                                  "robot_description_file": str(limited)})
    probe.spin_until(lambda: simulator.poll() is not None, START_TIMEOUT + 20.0)
    assert_clean_exit(simulator)
    assert probe.spin_until(lambda: any(stamp_ns(m) == 500_000_000 for m in states), 10.0)
    probe.spin_for(0.2)
    limits = np.array(EFFORT)
    tau = np.array([m.effort for m in outputs])
    assert len(tau) > 400
    assert np.all(np.abs(tau) <= limits)                          # never beyond a limit
    assert np.any(np.abs(tau) == limits)                          # and at it: saturated
    applied = np.array([m.effort for m in states])
    assert np.isfinite(applied).all() and np.all(np.abs(applied) <= limits)
    log = log_text(controller)
    assert "torque saturated: " in log and "at its effort limit" in log, log
    assert log.count("torque saturated: ") <= 3                   # reported, not flooded
    controller.signal(2)
    assert_clean_exit(controller)


@pytest.mark.timeout(120)
def test_divergence_in_a_run_is_reported_and_every_node_stops(tmp_path, ros_domain):
    # PD+G with Kv T / B_66 far past the sampled bound: the wrist diverges; the simulator
    # refuses each step that would pass the divergence bound, names joint and time, goes on
    # to the run's end and exits 1; the run fails with that line. Without effort limits: at
    # the default robot's 1000 N m the unstable wrist chatters between them instead
    gains = yaml.safe_load(config_file("gains.yaml").read_text())
    gains["arm_controller"]["ros__parameters"]["kv"] = [60.0] * 5 + [2000.0]
    path = tmp_path / "gains.yaml"
    path.write_text(yaml.safe_dump(gains))
    unlimited = effort_limited_description(tmp_path, [None] * 6)
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    result = _cli("run", "--scenario", "step", "--controller", "pdg", "--gains", str(path),
                  "--robot", str(unlimited), "--out", str(tmp_path / "run"), "--quiet",
                  "--no-plots", env=env)
    assert result.returncode == 1, result.stderr
    assert "simulator exited with code 1" in result.stderr
    assert "plant diverged at t = " in result.stderr and "joint6" in result.stderr
    assert "Traceback" not in result.stderr
    logs = tmp_path / "run" / "logs"
    assert "kv[5]: joint6 has Kv T / B_ii" in (logs / "controller.log").read_text()
    for name in ("controller", "planner", "recorder"):
        text = (logs / f"{name}.log").read_text()
        assert "Traceback" not in text, (name, text)
