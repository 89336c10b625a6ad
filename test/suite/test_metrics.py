"""Metrics on synthetic signals against values computed by hand."""
import json
import math

import numpy as np
import pytest

from arm_bag import BagError, BagWriter, SUITE_TOPICS
from arm_report.metrics import compute_metrics, metrics_from_bag, rotation_angle
from arm_ros import contract


def test_joint_metrics_by_hand():
    n_samples = 8
    t = np.arange(n_samples) * 0.01
    k = np.arange(n_samples)
    q = np.zeros((n_samples, 3))
    q_d = np.zeros((n_samples, 3))
    q_d[:, 0] = math.radians(1.5)                       # constant 1.5 deg
    q_d[:, 1] = math.radians(2.0) * np.sin(2 * np.pi * k / n_samples)  # full period of a sine
    q[:, 2] = math.radians(0.5) * (-1.0) ** k            # alternating, e = q_d - q = -+0.5 deg
    q[-1, 2] = math.radians(-3.0)                        # last sample: e = +3 deg
    torque = np.zeros((n_samples, 3))
    torque[3] = [-7.0, 2.0, 0.5]
    torque[5] = [6.0, -4.0, 0.25]
    m = compute_metrics(t, q, q_d, torque)
    assert m["joint_names"] == ["joint1", "joint2", "joint3"]
    assert m["samples"] == 8 and m["duration_s"] == pytest.approx(0.07)
    # sine over a whole period of N > 2 samples: sum of sin^2 = N/2, so RMS = A / sqrt(2)
    expected_rms = [1.5, 2.0 / math.sqrt(2.0), math.sqrt((7 * 0.25 + 9.0) / 8)]
    np.testing.assert_allclose(m["rms_error_deg"], expected_rms, rtol=1e-12)
    np.testing.assert_allclose(m["max_abs_error_deg"], [1.5, 2.0, 3.0], rtol=1e-12)
    # final error is signed: joint 2's sine ends at -2 sin(2 pi / 8) deg
    np.testing.assert_allclose(m["final_error_deg"], [1.5, 2.0 * math.sin(-2 * np.pi / 8), 3.0],
                               rtol=1e-12)
    assert m["max_abs_torque_nm"] == [7.0, 4.0, 0.5]
    assert "cartesian" not in m
    json.dumps(m)  # JSON-serialisable as it is


def test_shapes_and_values_are_checked():
    t = np.arange(4.0)
    good = np.zeros((4, 2))
    with pytest.raises(ValueError, match="q_d: expected shape"):
        compute_metrics(t, good, np.zeros((3, 2)), good)
    bad = good.copy()
    bad[1, 1] = np.nan
    with pytest.raises(ValueError, match="torque: contains NaN"):
        compute_metrics(t, good, good, bad)


def test_cartesian_errors_of_single_joint_offsets(robot, rng):
    q = rng.uniform(-1.0, 1.0, size=(5, 6))
    delta = 0.02
    # Joint 6 turns the flange about its own z axis through its origin (a6 = 0): no position
    # error, an orientation error of exactly delta.
    q_d = q.copy()
    q_d[:, 5] += delta
    m = compute_metrics(np.arange(5.0), q, q_d, np.zeros((5, 6)), robot)
    cart = m["cartesian"]
    assert cart["position_error_m"]["max"] == pytest.approx(0.0, abs=1e-14)
    assert cart["orientation_error_deg"]["rms"] == pytest.approx(math.degrees(delta), rel=1e-10)
    assert cart["orientation_error_deg"]["final"] == pytest.approx(math.degrees(delta), rel=1e-10)
    # Joint 1 turns everything about the base z axis: the flange moves on a circle of radius
    # r (its distance from that axis), a chord of 2 r sin(delta/2); the rotation angle is delta.
    q_d = q.copy()
    q_d[:, 0] += delta
    m = compute_metrics(np.arange(5.0), q, q_d, np.zeros((5, 6)), robot)
    radius = np.array([np.hypot(*robot.fkine(qk)[:2, 3]) for qk in q])
    chord = 2.0 * radius * math.sin(delta / 2.0)
    cart = m["cartesian"]
    assert cart["position_error_m"]["max"] == pytest.approx(chord.max(), rel=1e-9)
    assert cart["position_error_m"]["final"] == pytest.approx(chord[-1], rel=1e-9)
    assert cart["position_error_m"]["rms"] == pytest.approx(np.sqrt(np.mean(chord ** 2)),
                                                            rel=1e-9)
    assert cart["orientation_error_deg"]["max"] == pytest.approx(math.degrees(delta), rel=1e-10)


def test_orientation_error_resolves_numerical_precision(robot):
    """CTC tracks to ~1e-14 deg: the angle must not be swamped as arccos((tr - 1)/2) would be."""
    q = np.array([[0.3, -0.4, 0.5, 0.2, 0.7, -0.1]])
    q_d = q.copy()
    q_d[0, 5] += 1e-12
    m = compute_metrics([0.0], q, q_d, np.zeros((1, 6)), robot)
    assert m["cartesian"]["orientation_error_deg"]["max"] == pytest.approx(
        math.degrees(1e-12), rel=1e-3)
    c, s = math.cos(2.5), math.sin(2.5)
    assert rotation_angle(np.array([[1, 0, 0], [0, c, -s], [0, s, c]])) == pytest.approx(2.5)
    assert rotation_angle(np.diag([1.0, -1.0, -1.0])) == pytest.approx(math.pi)


def _joint_state(typestore, stamp_ns, names, position, velocity, effort):
    types = typestore.types
    stamp = types["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    msg = types["sensor_msgs/msg/JointState"](
        header=types["std_msgs/msg/Header"](stamp=stamp, frame_id=""), name=list(names),
        position=np.ascontiguousarray(position, float),
        velocity=np.ascontiguousarray(velocity, float),
        effort=np.ascontiguousarray(effort, float))
    return typestore.serialize_cdr(msg, "sensor_msgs/msg/JointState")


def test_metrics_from_bag_join_state_and_reference_by_stamp(robot, rng, tmp_path):
    from rosbags.typesys import Stores, get_typestore
    typestore = get_typestore(Stores.ROS2_JAZZY)
    names = robot.joint_names
    state_topic, ref_topic = contract.JOINT_STATES.name, contract.REFERENCE.name
    writer = BagWriter(tmp_path / "bag", {t: SUITE_TOPICS[t] for t in (state_topic, ref_topic)})
    # States at 1 ms for 0..19 ms; references from 5 ms on, every ms; the reference comes with a
    # different joint order (reversed), which the join must undo.
    q = rng.normal(size=(20, 6))
    tau = rng.normal(size=(20, 6))
    q_d = q + rng.normal(scale=1e-3, size=(20, 6))
    for k in range(20):
        stamp = 1_000_000 * k
        writer.write(state_topic, stamp,
                     _joint_state(typestore, stamp, names, q[k], np.zeros(6), tau[k]))
        if k >= 5:
            writer.write(ref_topic, stamp,
                         _joint_state(typestore, stamp, names[::-1], q_d[k][::-1], np.zeros(6),
                                      np.zeros(6)))
    writer.close()
    m = metrics_from_bag(tmp_path / "bag", robot)
    truth = compute_metrics(np.arange(5, 20) * 1e-3, q[5:], q_d[5:], tau[5:], robot)
    assert m == truth
    assert m["samples"] == 15


def test_metrics_from_bag_names_what_is_missing(tmp_path):
    writer = BagWriter(tmp_path / "bag", {contract.JOINT_STATES.name: SUITE_TOPICS[contract.JOINT_STATES.name]})
    writer.close()
    with pytest.raises(BagError, match=contract.REFERENCE.name):
        metrics_from_bag(tmp_path / "bag")
