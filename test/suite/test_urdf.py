"""The generated URDF, parsed by yourdfpy (an independent URDF implementation), vs the model."""
import io
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from arm_model import Robot
from arm_model.urdf import fixed_part, link_names, robot_urdf

yourdfpy = pytest.importorskip("yourdfpy")


def _load(text):
    return yourdfpy.URDF.load(io.StringIO(text), load_meshes=False, build_scene_graph=True)


def _random_configurations(robot, rng, count):
    low = np.array([lim[0] for lim in robot.position_limits])
    high = np.array([lim[1] for lim in robot.position_limits])
    return rng.uniform(low, high, size=(count, robot.n))


def test_tool0_and_link_frames_equal_dh_kinematics(robot, rng):
    urdf = _load(robot_urdf(robot))
    assert urdf.actuated_joint_names == robot.joint_names
    assert urdf.base_link == "base_link"
    names = link_names(robot.n)
    for q in _random_configurations(robot, rng, 25):
        urdf.update_cfg(q)
        np.testing.assert_allclose(urdf.get_transform("tool0", "base_link"), robot.fkine(q),
                                   rtol=0, atol=1e-9)
        frames = robot.frames(q)
        for i in range(1, robot.n + 1):
            # link<i>'s frame is where DH step i starts: F_i in it is DH frame i.
            a, alpha, d, _ = robot.dh[i - 1]
            pose = urdf.get_transform(names[i], "base_link") @ fixed_part(a, alpha, d)
            np.testing.assert_allclose(pose, frames[i], rtol=0, atol=1e-9)
            # and its z axis is joint i's axis, z of DH frame i-1, through O_{i-1}
            link = urdf.get_transform(names[i], "base_link")
            np.testing.assert_allclose(link[:3, 2], frames[i - 1][:3, 2], atol=1e-9)
            np.testing.assert_allclose(link[:3, 3], frames[i - 1][:3, 3], atol=1e-9)


def test_offsets_and_a_twisted_last_joint_are_handled(rng):
    data = {"name": "odd", "joints": [
        {"name": f"j{i}", "dh": {"a": 0.1 * i, "alpha": 0.3 * i - 0.5, "d": 0.05 * (3 - i),
                                 "offset": 0.2 * i - 0.3},
         "link": {"mass": 1.0, "com": [0.01, 0.02, 0.03], "inertia": [0.01, 0.01, 0.01, 0, 0, 0]},
         "limits": {"position": [-3.0, 3.0]}} for i in range(1, 5)]}
    robot = Robot.from_dict(data)
    urdf = _load(robot_urdf(robot))
    for q in rng.uniform(-3.0, 3.0, size=(20, 4)):
        urdf.update_cfg(q)
        np.testing.assert_allclose(urdf.get_transform("tool0", "base_link"), robot.fkine(q),
                                   rtol=0, atol=1e-9)


def test_inertials_are_links_plus_stators_in_the_base_frame(robot, rng):
    """Total mass, centre of mass and inertia about it, from the URDF, equal the model's bodies."""
    text = robot_urdf(robot)
    urdf = _load(text)
    q = _random_configurations(robot, rng, 1)[0]
    urdf.update_cfg(q)
    frames = robot.frames(q)
    # Truth from the description: link i (com, inertia in DH frame i) and the stator of motor
    # i+1 at O_i (motor 1 sits on the base, not on a URDF link).
    masses, centres = [], []
    for i, joint in enumerate(robot.joints, start=1):
        masses.append(joint.link.mass)
        centres.append(frames[i][:3, :3] @ joint.link.com + frames[i][:3, 3])
        if i < robot.n:
            masses.append(robot.joints[i].motor.mass)
            centres.append(frames[i][:3, 3])
    masses, centres = np.array(masses), np.array(centres)
    truth_mass = masses.sum()
    truth_com = masses @ centres / truth_mass
    truth_inertia = np.zeros((3, 3))
    for i, joint in enumerate(robot.joints, start=1):
        r = frames[i][:3, :3]
        truth_inertia += r @ joint.link.inertia @ r.T
    for m, c in zip(masses, centres):
        s = c - truth_com
        truth_inertia += m * (s @ s * np.eye(3) - np.outer(s, s))

    total, moment, inertia = 0.0, np.zeros(3), np.zeros((3, 3))
    parts = []
    for link in urdf.robot.links:
        if link.inertial is None or link.name in ("base_link", "tool0"):
            continue
        pose = urdf.get_transform(link.name, "base_link") @ link.inertial.origin
        parts.append((link.inertial.mass, pose[:3, 3], pose[:3, :3] @ link.inertial.inertia
                      @ pose[:3, :3].T))
    for m, c, _ in parts:
        total += m
        moment += m * c
    com = moment / total
    for m, c, tensor in parts:
        s = c - com
        inertia += tensor + m * (s @ s * np.eye(3) - np.outer(s, s))
    assert total == pytest.approx(truth_mass, abs=1e-12)
    np.testing.assert_allclose(com, truth_com, atol=1e-12)
    np.testing.assert_allclose(inertia, truth_inertia, atol=1e-12)
    assert len(parts) == robot.n


def test_names_limits_and_visuals(robot):
    root = ET.fromstring(robot_urdf(robot))
    assert root.get("name") == robot.name
    assert [link.get("name") for link in root.iter("link")] == link_names(robot.n)
    joints = {j.get("name"): j for j in root.iter("joint")}
    assert list(joints) == [*robot.joint_names, "flange"]
    for joint in robot.joints:
        element = joints[joint.name]
        assert element.get("type") == "revolute"
        limit = element.find("limit")
        assert float(limit.get("lower")) == joint.limits.position[0]
        assert float(limit.get("upper")) == joint.limits.position[1]
        assert float(limit.get("velocity")) == joint.limits.velocity
        assert element.find("axis").get("xyz") == "0 0 1"
    assert joints["flange"].get("type") == "fixed"
    # every moving link is drawn (the paper's arm has a length on every link but link 5)
    drawn = [link.get("name") for link in root.iter("link") if link.find("visual") is not None]
    assert drawn == link_names(robot.n)[1:-1]
    for cylinder in root.iter("cylinder"):
        assert float(cylinder.get("length")) > 0.0 and float(cylinder.get("radius")) > 0.0
