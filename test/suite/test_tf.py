"""/tf: the URDF's joint transforms, their CDR, and the /tf a run's bag carries, against fkine."""
import numpy as np
import pytest
import yaml

from arm_model import Robot
from arm_model.urdf import joint_transforms, link_names, robot_urdf
from arm_bag.tf import TF_MESSAGE, TfEncoder, matrix, read_tf
from arm_ros import contract

# What `ros2 topic info -v /tf` reports for robot_state_publisher's /tf on ROS 2 Jazzy
# (the type's RIHS01 hash, from its type description).
JAZZY_TF_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"


def _configurations(robot, rng, count):
    low = np.array([lim[0] for lim in robot.position_limits])
    high = np.array([lim[1] for lim in robot.position_limits])
    return rng.uniform(low, high, size=(count, robot.n))


def _chain(transforms):
    out = np.eye(4)
    for joint in transforms:
        out = out @ joint.transform
    return out


def test_joint_transforms_are_the_urdf_joints_and_compose_to_fkine(robot, rng):
    yourdfpy = pytest.importorskip("yourdfpy")
    import io
    urdf = yourdfpy.URDF.load(io.StringIO(robot_urdf(robot)), load_meshes=False)
    names = link_names(robot.n)
    for q in _configurations(robot, rng, 20):
        transforms = joint_transforms(robot, q)
        assert [j.joint for j in transforms] == [*robot.joint_names, "flange"]
        assert [(j.parent, j.child) for j in transforms] == list(zip(names[:-1], names[1:]))
        np.testing.assert_allclose(_chain(transforms), robot.fkine(q), rtol=0, atol=1e-12)
        # each one is what an independent URDF parser computes for that joint
        urdf.update_cfg(q)
        for joint in transforms:
            np.testing.assert_allclose(joint.transform,
                                       urdf.get_transform(joint.child, joint.parent),
                                       rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="expected 6 joint angles"):
        joint_transforms(robot, np.zeros(5))


def test_tf_cdr_is_rosbags_jazzy_serialization_and_decodes_to_fkine(robot, rng):
    encoder = TfEncoder(robot)
    typestore = encoder.store
    for k, q in enumerate(_configurations(robot, rng, 10)):
        stamp = 1_234_000_000 * k + 987_654_321
        data = encoder.cdr(q, stamp)
        assert data == bytes(typestore.serialize_cdr(encoder.message(q, stamp), TF_MESSAGE))
        msg = typestore.deserialize_cdr(data, TF_MESSAGE)
        chain = np.eye(4)
        for t, joint in zip(msg.transforms, joint_transforms(robot, q)):
            assert (t.header.frame_id, t.child_frame_id) == (joint.parent, joint.child)
            assert t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec == stamp
            r = t.transform.rotation
            assert r.x ** 2 + r.y ** 2 + r.z ** 2 + r.w ** 2 == pytest.approx(1.0, abs=1e-15)
            pose = matrix([t.transform.translation.x, t.transform.translation.y,
                           t.transform.translation.z], [r.x, r.y, r.z, r.w])
            np.testing.assert_allclose(pose, joint.transform, rtol=0, atol=1e-12)
            chain = chain @ pose
        np.testing.assert_allclose(chain, robot.fkine(q), rtol=0, atol=1e-12)


@pytest.mark.timeout(180)
def test_a_runs_bag_has_tf_for_every_state_equal_to_fkine(tmp_path, monkeypatch, ros_domain):
    """arm-motion run's bag: each /joint_states sample has its /tf (same stamp, same bag time),
    base_link -> tool0 composed from it is fkine(q) to 1e-9, and the type hash is Jazzy's."""
    from arm_motion import orchestrator
    from arm_bag import read_bag
    monkeypatch.setenv("ROS_DOMAIN_ID", str(ros_domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    scenario = tmp_path / "short_step.yaml"
    scenario.write_text(yaml.safe_dump({
        "name": "short_step", "type": "step", "duration": 0.3, "initial_positions_deg": [0] * 6,
        "target_deg": [30, -45, 60, 20, 45, -30]}))
    result = orchestrator.run(orchestrator.RunOptions(
        scenario=str(scenario), out=str(tmp_path / "run"), progress=False, plots=False))
    robot = Robot.default()
    bag = read_bag(result.bag)
    states = bag[contract.JOINT_STATES.name]
    samples = read_tf(result.bag)
    assert bag.types[contract.TF.name] == TF_MESSAGE
    assert len(samples) == len(states) == bag.counts[contract.TF.name] >= 301
    from rosbags.rosbag2 import Reader
    with Reader(result.bag) as reader:
        state_receive_ns = [t for _, t, _ in reader.messages(
            connections=[c for c in reader.connections if c.topic == contract.JOINT_STATES.name])]
    names = link_names(robot.n)
    for k, sample in enumerate(samples):
        assert sample.stamp_ns == states.stamp_ns[k]
        assert sample.receive_ns == state_receive_ns[k]
        assert sorted(sample.transforms) == sorted(names[1:])
        np.testing.assert_allclose(sample.compose("base_link", "tool0"),
                                   robot.fkine(states.position[k]), rtol=0, atol=1e-9)
    # the robot description is in the bag, latched, and is the plant's URDF
    assert bag[contract.ROBOT_DESCRIPTION.name] == [robot_urdf(robot)]
    metadata = yaml.safe_load((result.bag / "metadata.yaml").read_text())
    topics = {t["topic_metadata"]["name"]: t["topic_metadata"]
              for t in metadata["rosbag2_bagfile_information"]["topics_with_message_count"]}
    assert topics[contract.TF.name]["type_description_hash"] == JAZZY_TF_HASH
    assert topics[contract.ROBOT_DESCRIPTION.name]["offered_qos_profiles"][0]["durability"] == \
        "transient_local"
