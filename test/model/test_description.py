"""Robot description loading: the paper's table, and every kind of bad file named clearly."""
import copy
import math

import numpy as np
import pytest
import yaml

from arm_model import DescriptionError, Robot, config_file


def test_default_robot_is_the_papers_table(robot):
    assert robot.n == 6
    assert robot.joint_names == [f"joint{i}" for i in range(1, 7)]
    np.testing.assert_allclose(robot.dh[:, 0], [0, 0.390, 0, 0, 0, 0])
    np.testing.assert_allclose(np.degrees(robot.dh[:, 1]), [90, 0, 90, -90, 90, 0])
    np.testing.assert_allclose(robot.dh[:, 2], [0.201, 0.065, -0.065, 0.380, 0, 0.083])
    np.testing.assert_allclose(robot.gravity_vector, [0, 0, -9.81])
    reflected = [j.motor.gear_ratio ** 2 * j.motor.rotor_inertia for j in robot.joints]
    np.testing.assert_allclose(reflected, [0.2, 0.2, 0.15, 0.1, 0.1, 0.1])
    assert robot.joints[3].link.inertia[0, 0] == pytest.approx(4e-4)


def test_friction_file_adds_friction(friction_robot):
    np.testing.assert_allclose([j.friction.viscous for j in friction_robot.joints],
                               [0.5, 0.5, 0.3, 0.1, 0.1, 0.05])
    np.testing.assert_allclose([j.friction.coulomb for j in friction_robot.joints],
                               [0.2, 0.2, 0.15, 0.05, 0.05, 0.02])


@pytest.fixture(scope="module")
def document():
    return yaml.safe_load(config_file("robot.yaml").read_text())


def _load(doc, tmp_path):
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(doc))
    return Robot.from_yaml(path)


def test_exponent_without_dot_is_a_number(document, tmp_path):
    doc = copy.deepcopy(document)
    doc["joints"][3]["link"]["inertia"][0] = "4e-4"  # what PyYAML gives for 4e-4
    assert _load(doc, tmp_path).joints[3].link.inertia[0, 0] == pytest.approx(4e-4)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["joints"][1]["link"].pop("mass"), r"joints\[1\] \(joint2\)\.link: expected key 'mass'"),
    (lambda d: d["joints"][2]["dh"].update(lenght=1.0), r"joints\[2\] \(joint3\)\.dh\.lenght: .*unknown key"),
    (lambda d: d.update(colour="red"), r"colour: .*unknown key"),
    (lambda d: d["joints"][0]["link"].update(com=[0.0, 0.1]), r"joint1\)\.link\.com: expected a list of 3 numbers"),
    (lambda d: d["joints"][4]["dh"].update(d=float("nan")), r"joint5\)\.dh\.d: expected a finite number"),
    (lambda d: d["joints"][4]["dh"].update(a=float("inf")), r"joint5\)\.dh\.a: expected a finite number"),
    (lambda d: d["joints"][0]["link"].update(mass=-1.0), r"joint1\)\.link\.mass: expected a number >= 0"),
    (lambda d: d["joints"][5]["motor"].update(mass=-0.1), r"joint6\)\.motor\.mass: expected a number >= 0"),
    (lambda d: d["joints"][2]["link"].update(inertia=[0.1, 0.1, -0.1, 0, 0, 0]),
     r"joint3\)\.link\.inertia: expected a positive semi-definite"),
    (lambda d: d["joints"][2]["link"].update(inertia=[0.01, 0.01, 0.05, 0, 0, 0]),
     r"joint3\)\.link\.inertia: expected principal moments obeying the triangle inequality"),
    (lambda d: d["joints"][1]["limits"].update(position=[1.0, -1.0]),
     r"joint2\)\.limits\.position: expected \[lower, upper\] with lower < upper"),
    (lambda d: d["joints"][1]["limits"].update(velocity=0.0), r"joint2\)\.limits\.velocity: expected a positive"),
    (lambda d: d["joints"][1].update(name="joint1"), r"joints: expected unique joint names"),
    (lambda d: d["joints"][0]["dh"].update(alpha=True), r"joint1\)\.dh\.alpha: expected a number"),
    (lambda d: d.update(joints=[]), r"joints: expected a non-empty list"),
    (lambda d: d.update(gravity=[0, 0]), r"gravity: expected a list of 3 numbers"),
])
def test_bad_description_names_file_joint_and_key(document, tmp_path, edit, message):
    doc = copy.deepcopy(document)
    edit(doc)
    with pytest.raises(DescriptionError, match=message) as info:
        _load(doc, tmp_path)
    assert str(tmp_path / "robot.yaml") in str(info.value)


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(DescriptionError, match="cannot read file"):
        Robot.from_yaml(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(DescriptionError, match="not valid YAML"):
        Robot.from_yaml(bad)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(DescriptionError, match=r"\(top level\): expected a mapping"):
        Robot.from_yaml(empty)


def test_massless_link_and_optional_blocks(tmp_path):
    doc = {"name": "one", "joints": [{"name": "j", "dh": {"a": 1.0, "alpha": 0.0, "d": 0.0},
                                      "link": {"mass": 0.0, "com": [0, 0, 0],
                                               "inertia": [0, 0, 0, 0, 0, 0]}}]}
    robot = _load(doc, tmp_path)
    assert robot.n == 1 and robot.joints[0].limits.position is None
    assert math.isinf(robot.velocity_limits[0])


def test_description_is_immutable(robot):
    with pytest.raises(Exception):
        robot.name = "other"
    with pytest.raises(ValueError):
        robot.dh[0, 0] = 1.0
