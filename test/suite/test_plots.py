"""Plots: the data drawn is the data given (in the stated units), files are valid images."""
import math

import numpy as np
import pytest
from PIL import Image

from arm_bag import SUITE_TOPICS, BagWriter, Tracking
from arm_report.plots import (PLOT_FILES, end_effector_figure, euler_rpy, euler_zyz,
                              frame_indices, joint_tracking_figure, orientation_angles,
                              plots_from_bag, reference_figure, save, tracking_error_figure)
from arm_ros import contract


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def _tracking(robot, samples=201):
    t = np.linspace(0.0, 1.0, samples)
    phase = np.arange(1, robot.n + 1)
    q = 0.4 * np.sin(2 * np.pi * t[:, None] * 0.5 + phase) + 0.1
    q_d = q + 1e-3 * np.cos(3 * t[:, None] + phase)
    qd_d = np.gradient(q_d, t, axis=0)
    return Tracking(t=t, joint_names=robot.joint_names, q=q, qd=np.gradient(q, t, axis=0),
                    tau=np.cos(t[:, None] * phase), q_d=q_d, qd_d=qd_d,
                    qdd_d=np.gradient(qd_d, t, axis=0))


def test_euler_angles_invert_their_rotations(rng):
    for phi, theta, psi in rng.uniform([-3, 0.05, -3], [3, 3.1, 3], size=(20, 3)):
        r = _rz(phi) @ _ry(theta) @ _rz(psi)
        np.testing.assert_allclose(euler_zyz(r[None])[0], [phi, theta, psi], atol=1e-12)
    for roll, pitch, yaw in rng.uniform([-3, -1.5, -3], [3, 1.5, 3], size=(20, 3)):
        r = _rz(yaw) @ _ry(pitch) @ _rx(roll)
        np.testing.assert_allclose(euler_rpy(r[None])[0], [roll, pitch, yaw], atol=1e-12)
    # ZYZ singular (tool straight up or straight down): phi = 0 and psi carries the rotation
    for theta in (0.0, math.pi):
        r = _rz(0.7) @ _ry(theta) @ _rz(0.0)
        angles = euler_zyz(r[None])[0]
        np.testing.assert_allclose(_rz(angles[0]) @ _ry(angles[1]) @ _rz(angles[2]), r,
                                   atol=1e-12)


def test_orientation_convention_avoids_the_nearer_singularity():
    down = np.array([_rz(0.1 * k) @ _ry(math.pi) for k in range(5)])   # ZYZ theta = 180 deg
    _, labels = orientation_angles(down)
    assert labels[0] == "roll (X)"
    tilted = np.array([_rz(0.1 * k) @ _ry(1.0) @ _rz(0.2) for k in range(5)])
    angles, labels = orientation_angles(tilted)
    assert labels[0] == "phi (Z)"
    np.testing.assert_allclose(angles[:, 0], 0.1 * np.arange(5), atol=1e-12)


def test_joint_tracking_draws_degrees_of_each_joint(robot):
    tr = _tracking(robot)
    fig = joint_tracking_figure(tr.t, tr.q, tr.q_d, tr.joint_names)
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in axes] == robot.joint_names
    for j, ax in enumerate(axes):
        desired, actual = ax.get_lines()
        np.testing.assert_array_equal(actual.get_xdata(), tr.t)
        np.testing.assert_allclose(actual.get_ydata(), np.degrees(tr.q[:, j]), rtol=1e-15)
        np.testing.assert_allclose(desired.get_ydata(), np.degrees(tr.q_d[:, j]), rtol=1e-15)
        assert desired.get_linestyle() == "--"
    fig = reference_figure(tr.t, tr.qd_d, tr.qdd_d, tr.joint_names)
    velocity = fig.axes[0].get_lines()[0]  # first row, joint 1
    np.testing.assert_allclose(velocity.get_ydata(), np.degrees(tr.qd_d[:, 0]), rtol=1e-15)


def test_end_effector_position_is_the_flange_of_fkine(robot):
    tr = _tracking(robot, samples=21)
    fig = end_effector_figure(tr.t, robot, tr.q, tr.q_d)
    truth = np.array([robot.fkine(q)[:3, 3] for q in tr.q])
    for k in range(3):
        desired, actual = fig.axes[k].get_lines()
        np.testing.assert_allclose(actual.get_ydata(), truth[:, k], rtol=1e-15)
    assert fig.axes[0].get_title() == "x (m)"
    assert fig.axes[3].get_title().endswith("(deg)")


def test_frame_indices_keep_ends_and_limit_count():
    np.testing.assert_array_equal(frame_indices(5, 100), np.arange(5))
    index = frame_indices(10_001, 100)
    assert len(index) == 100 and index[0] == 0 and index[-1] == 10_000
    assert np.all(np.diff(index) > 0)
    with pytest.raises(ValueError):
        frame_indices(0, 10)


def test_every_plot_of_a_run_from_a_bag(robot, tmp_path):
    """A recorded run (state, reference, planned path) gives every file, valid and small."""
    from rosbags.typesys import Stores, get_typestore
    typestore = get_typestore(Stores.ROS2_JAZZY)
    types = typestore.types
    tr = _tracking(robot, samples=101)
    topics = (contract.JOINT_STATES.name, contract.REFERENCE.name,
              contract.PLANNED_PATH.name)
    writer = BagWriter(tmp_path / "bag", {t: SUITE_TOPICS[t] for t in topics})

    def header(t):
        ns = int(round(t * 1e9))
        return types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
            frame_id="base_link")

    def state(k, position, velocity, effort):
        msg = types["sensor_msgs/msg/JointState"](
            header=header(tr.t[k]), name=tr.joint_names,
            position=np.ascontiguousarray(position), velocity=np.ascontiguousarray(velocity),
            effort=np.ascontiguousarray(effort))
        return typestore.serialize_cdr(msg, "sensor_msgs/msg/JointState")

    planned = np.array([robot.fkine(q)[:3, 3] for q in tr.q_d[::20]])
    pose = types["geometry_msgs/msg/Pose"]
    point = types["geometry_msgs/msg/Point"]
    quat = types["geometry_msgs/msg/Quaternion"]
    path = types["nav_msgs/msg/Path"](header=header(0.0), poses=[
        types["geometry_msgs/msg/PoseStamped"](
            header=header(0.0), pose=pose(position=point(x=p[0], y=p[1], z=p[2]),
                                          orientation=quat(x=0.0, y=0.0, z=0.0, w=1.0)))
        for p in planned])
    writer.write(contract.PLANNED_PATH.name, 0,
                 typestore.serialize_cdr(path, "nav_msgs/msg/Path"))
    for k in range(len(tr.t)):
        writer.write(contract.JOINT_STATES.name, k, state(k, tr.q[k], tr.qd[k], tr.tau[k]))
        writer.write(topics[1], k, state(k, tr.q_d[k], tr.qd_d[k], tr.qdd_d[k]))
    writer.close()

    written = plots_from_bag(tmp_path / "bag", robot, tmp_path / "plots", title="test",
                             max_frames=12)
    assert sorted(written) == sorted(PLOT_FILES)
    for name, file in written.items():
        assert file == tmp_path / "plots" / name and file.stat().st_size > 5_000, name
    with Image.open(written["arm.gif"]) as gif:
        assert gif.format == "GIF" and gif.n_frames == 12 and gif.size == (640, 640)
        # 1 s of motion in 12 frames: real time is 12 fps, i.e. about 83 ms a frame
        assert gif.info["duration"] == pytest.approx(1000 / 12, abs=10)
        # the viewer's scene: the base (cyan) and flange (magenta) balls drawn, the flange
        # moving with the arm
        centres = []
        for frame in (0, 11):
            gif.seek(frame)
            rgb = np.asarray(gif.convert("RGB")).astype(int)
            magenta = (rgb[..., 0] > 120) & (rgb[..., 2] > 120) & (rgb[..., 1] < 60)
            cyan = (rgb[..., 0] < 60) & (rgb[..., 1] > 100) & (rgb[..., 2] > 100)
            assert magenta.sum() > 100 and cyan.sum() > 100, frame
            centres.append([np.argwhere(m).mean(axis=0) for m in (magenta, cyan)])
        assert np.linalg.norm(centres[0][0] - centres[1][0]) > 5.0
    with Image.open(written["joint_tracking.png"]) as png:
        assert png.format == "PNG" and png.size == (1200, 520)

    # the plotted data comes from the bag: the same run from arrays draws the same figure
    again = save(tracking_error_figure(tr.t, tr.q, tr.q_d, tr.joint_names,
                                       "test: tracking error e = q_d - q"), tmp_path / "e.png")
    assert again.read_bytes() == written["tracking_error.png"].read_bytes()
