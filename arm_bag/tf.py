"""``/tf`` as robot_state_publisher would publish it, as rosbag2 CDR (ROS-free, via ``rosbags``).

``tf_cdr(robot, q, stamp_ns)`` is one ``tf2_msgs/msg/TFMessage``: a TransformStamped per URDF
joint of ``arm_model.urdf.robot_urdf(robot)`` (joint1 .. joint<n> and the fixed ``flange``),
header.frame_id = the parent link, child_frame_id = the child link, all stamped with the
state's sim time. It is serialized with rosbags' ROS 2 Jazzy type store, so no tf2_msgs Python
package is needed and the bag carries Jazzy's type hash for the type. ``read_tf`` decodes the
``/tf`` of a bag back into 4x4 matrices.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from arm_model.urdf import joint_transforms
from arm_bag.types import typestore
from arm_ros import contract

TF_MESSAGE = "tf2_msgs/msg/TFMessage"


def quaternion_xyzw(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (3, 3) (Shepperd's method)."""
    from scipy.spatial.transform import Rotation
    quat = Rotation.from_matrix(r).as_quat()  # x, y, z, w
    return -quat if quat[3] < 0.0 else quat


def matrix(translation, quat_xyzw) -> np.ndarray:
    """4x4 pose of a translation (3,) m and a unit quaternion (x, y, z, w)."""
    from scipy.spatial.transform import Rotation
    out = np.eye(4)
    out[:3, :3] = Rotation.from_quat(quat_xyzw).as_matrix()
    out[:3, 3] = translation
    return out


class TfEncoder:
    """Serializes the transforms of one robot's URDF at given joint angles, one message a call.

    ``cdr(q, stamp_ns)`` is what the recorder calls for every /joint_states sample, so it is
    built for speed (about 20 us): the frame names never change, so the CDR bytes are laid out
    once (XCDR1 little endian, as rosbags and the RMWs write it) and each call packs the stamps
    and the seven numbers of each transform into their places. A revolute joint's transform
    is origin Rz(q_i): its translation is the origin's and its rotation the quaternion product
    q_origin (x) (0, 0, sin(q_i / 2), cos(q_i / 2)). ``message`` builds the same message as a
    rosbags object (the tests hold ``cdr`` to rosbags' own serialization of it, byte for byte).
    """

    def __init__(self, robot):
        self.robot = robot
        self.store = typestore()
        at_zero = joint_transforms(robot, np.zeros(robot.n))
        self.frames = [(j.parent, j.child) for j in at_zero]
        self._translation = np.array([j.transform[:3, 3] for j in at_zero])
        self._origin_quat = np.array([quaternion_xyzw(j.transform[:3, :3]) for j in at_zero])
        self._template, self._stamp_at, self._pose_at = self._layout()

    def _layout(self) -> tuple[bytearray, list[int], list[int]]:
        buf = bytearray(b"\x00\x01\x00\x00")  # encapsulation: CDR little endian

        def align(size: int) -> None:
            buf.extend(b"\x00" * (-(len(buf) - 4) % size))  # alignment counts after the header

        def string(text: str) -> None:
            align(4)
            data = text.encode() + b"\x00"
            buf.extend(struct.pack("<I", len(data)) + data)

        buf.extend(struct.pack("<I", len(self.frames)))
        stamps, poses = [], []
        for parent, child in self.frames:
            align(4)
            stamps.append(len(buf))
            buf.extend(b"\x00" * 8)  # int32 sec, uint32 nanosec
            string(parent)
            string(child)
            align(8)
            poses.append(len(buf))
            buf.extend(b"\x00" * 56)  # translation x y z, rotation x y z w: float64
        return buf, stamps, poses

    def poses(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Translations (n+1, 3) m and unit quaternions (n+1, 4) (x, y, z, w) of the URDF's
        joints at q (n,) rad, T(parent <- child), in ``frames`` order."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.robot.n,):
            raise ValueError(f"expected {self.robot.n} joint angles, got shape {q.shape}")
        half = np.append(0.5 * q, 0.0)  # the flange is fixed
        s, c = np.sin(half), np.cos(half)
        px, py, pz, pw = self._origin_quat.T
        quat = np.column_stack([px * c + py * s, py * c - px * s, pz * c + pw * s,
                                pw * c - pz * s])
        return self._translation, quat

    def cdr(self, q, stamp_ns: int) -> bytes:
        """The TFMessage of joint angles q (n,) rad stamped stamp_ns (int ns), as CDR bytes."""
        translation, quat = self.poses(q)
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        buf = bytearray(self._template)
        for k, (stamp_at, pose_at) in enumerate(zip(self._stamp_at, self._pose_at)):
            struct.pack_into("<iI", buf, stamp_at, sec, nanosec)
            struct.pack_into("<7d", buf, pose_at, *translation[k], *quat[k])
        return bytes(buf)

    def message(self, q, stamp_ns: int):
        """The same TFMessage as a rosbags object (ROS 2 Jazzy type store)."""
        types = self.store.types
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        stamp = types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
        translation, quat = self.poses(q)
        vector = types["geometry_msgs/msg/Vector3"]
        quaternion = types["geometry_msgs/msg/Quaternion"]
        transforms = [types["geometry_msgs/msg/TransformStamped"](
            header=types["std_msgs/msg/Header"](stamp=stamp, frame_id=parent),
            child_frame_id=child,
            transform=types["geometry_msgs/msg/Transform"](
                translation=vector(*map(float, translation[k])),
                rotation=quaternion(*map(float, quat[k]))))
            for k, (parent, child) in enumerate(self.frames)]
        return types[TF_MESSAGE](transforms=transforms)


def tf_cdr(robot, q, stamp_ns: int) -> bytes:
    """One TFMessage of ``robot``'s URDF joints at q (n,) rad, stamped stamp_ns, as CDR."""
    return TfEncoder(robot).cdr(q, stamp_ns)


@dataclass(frozen=True)
class TfSample:
    """One decoded TFMessage: stamp_ns of its transforms (int ns; all equal for the suite's),
    and child frame -> (parent frame, 4x4 T(parent <- child), m)."""

    stamp_ns: int
    receive_ns: int
    transforms: dict[str, tuple[str, np.ndarray]]

    def compose(self, parent: str, child: str) -> np.ndarray:
        """T(parent <- child), 4x4, by walking from child up to parent; KeyError if unlinked."""
        out = np.eye(4)
        frame = child
        while frame != parent:
            if frame not in self.transforms:
                raise KeyError(f"no transform chain from {child} up to {parent} (stops at {frame})")
            up, t = self.transforms[frame]
            out = t @ out
            frame = up
        return out


def read_tf(bag_path: str | Path, topic: str = contract.TF.name) -> list[TfSample]:
    """Every message of ``topic`` (tf2_msgs/msg/TFMessage) in a bag, in bag order."""
    from rosbags.rosbag2 import Reader

    store = typestore()
    out = []
    with Reader(Path(bag_path)) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        for _, receive_ns, data in (reader.messages(connections=connections)
                                    if connections else ()):
            msg = store.deserialize_cdr(data, TF_MESSAGE)
            stamps = {int(t.header.stamp.sec) * 1_000_000_000 + int(t.header.stamp.nanosec)
                      for t in msg.transforms}
            transforms = {}
            for t in msg.transforms:
                tr, rot = t.transform.translation, t.transform.rotation
                transforms[t.child_frame_id] = (t.header.frame_id, matrix(
                    [tr.x, tr.y, tr.z], [rot.x, rot.y, rot.z, rot.w]))
            out.append(TfSample(min(stamps) if stamps else 0, int(receive_ns), transforms))
    return out
