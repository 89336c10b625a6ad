"""``arm-motion view``: the arm in 3D in a web browser, with viser (ROS-free except ``--live``).

Three ways in, one scene (``ArmScene``):

- ``view RUN_DIR``: a recorded run replayed from its bag: the arm from the bag's
  ``/robot_description`` URDF (links as shaded solids), the joint axes, the base and flange
  frames, the planned path (``/arm_planner/planned_path``), the executed flange trace up to the
  current time, the desired flange pose (fkine of the controller's reference q_d), a time
  slider with play/pause and speed, and the tracking error at the current time beside them.
- ``view --live``: the running suite over DDS (``/joint_states``,
  ``/arm_planner/planned_path``, the controller's reference), on ``ROS_DOMAIN_ID``; discovery
  on localhost only, as every node of the suite.
- ``view --robot FILE`` (or no argument): the model alone: one slider per joint (forward
  kinematics) and a draggable flange target solved with the model's ``ikine``, seeded with the
  current joints (the branch found, or why there is none, is shown; nothing is raised).

The page is served on 127.0.0.1 by default (``--host`` to change), the URL is printed, Ctrl-C
(or SIGTERM) ends it cleanly. The solids' and frames' poses come from the URDF (yourdfpy's
forward kinematics of the URDF in the scene), the flange trace and desired pose from the
model's ``fkine``; the tests hold the picture to ``fkine``.
"""
from __future__ import annotations

import io
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from arm_model import IKError, Robot
from arm_report.look import (AXIS_COLOUR, BASE_BALL_M, BASE_COLOUR, FLANGE_BALL_M,  # noqa: F401
                              FLANGE_COLOUR, PLANNED_COLOUR, TRACE_COLOUR, Camera,
                              default_camera, reach)
from arm_model.urdf import link_names, robot_urdf
from arm_ros import contract

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080
SPEEDS = ("0.1", "0.25", "0.5", "1", "2", "4")
_MAX_TRACE_POINTS = 600
_FRAME_PERIOD_S = 1.0 / 30.0  # playback and live redraws


def _load_urdf(text: str):
    import yourdfpy
    return yourdfpy.URDF.load(io.StringIO(text), build_scene_graph=True, load_meshes=True)


def _wxyz(rotation: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation
    x, y, z, w = Rotation.from_matrix(rotation).as_quat()
    return np.array([w, x, y, z])


def _segments(points: np.ndarray) -> np.ndarray:
    """(P, 3) polyline -> (P-1, 2, 3) segments (a single point: one zero-length segment)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(points) < 2:
        points = np.vstack([points, points]) if len(points) else np.zeros((2, 3))
    return np.stack([points[:-1], points[1:]], axis=1)


class ArmScene:
    """The arm in a viser scene: URDF solids, joint axes, base and flange frames, and
    optional planned path, executed trace and desired flange pose."""

    def __init__(self, server, robot: Robot, urdf_text: str | None = None,
                 camera: Camera | None = None, floor_z: float | None = None):
        """floor_z: height of the ground grid, m (default 0.4 reach below the base: this arm
        works below its base); it must be below everything shown, or it hides it."""
        from viser.extras import ViserUrdf

        self.server = server
        self.robot = robot
        self.camera = camera or default_camera(robot)
        self.urdf = _load_urdf(urdf_text or robot_urdf(robot))
        self.names = link_names(robot.n)
        server.gui.configure_theme(control_layout="floating", show_share_button=False,
                                   dark_mode=False)
        scene = server.scene
        scene.set_up_direction("+z")
        initial = server.initial_camera
        initial.position, initial.look_at = self.camera.position, self.camera.look_at
        initial.up, initial.fov = self.camera.up, self.camera.fov
        floor = -0.4 * reach(robot) if floor_z is None else floor_z
        scene.add_grid("/ground", width=2.0, height=2.0, cell_size=0.1, plane="xy",
                       position=(0.0, 0.0, floor))
        self.arm = ViserUrdf(server, self.urdf, root_node_name="/arm")
        scene.add_icosphere("/base_ball", radius=BASE_BALL_M, color=BASE_COLOUR)
        self.flange = scene.add_frame("/flange", axes_length=0.12, axes_radius=0.006)
        scene.add_icosphere("/flange/ball", radius=FLANGE_BALL_M, color=FLANGE_COLOUR)
        self.axes = scene.add_line_segments("/joint_axes", _segments(np.zeros((2, 3))),
                                            AXIS_COLOUR, thickness=0.008)
        self.desired = None
        self.planned = None
        self.trace = None
        self.q = np.zeros(robot.n)

    # -- what is drawn ------------------------------------------------------
    def show(self, q) -> None:
        """The arm at joint angles q (n,) rad: solids, joint axes and flange frame."""
        self.q = np.asarray(q, dtype=float)
        self.arm.update_cfg(self.q)
        segments = []
        for name in self.names[1:-1]:  # link<i>: z is joint i's axis, through its origin
            pose = self.urdf.get_transform(name, "base_link")
            segments.append([pose[:3, 3] - 0.1 * pose[:3, 2], pose[:3, 3] + 0.1 * pose[:3, 2]])
        self.axes.points = np.array(segments)
        tool = self.urdf.get_transform(self.names[-1], "base_link")
        self.flange.wxyz, self.flange.position = _wxyz(tool[:3, :3]), tool[:3, 3]

    def show_planned(self, points) -> None:
        """The planned flange path (P, 3) m, base frame, as a green polyline."""
        if points is None or not len(points):
            return
        if self.planned is not None:
            self.planned.remove()
        self.planned = self.server.scene.add_line_segments(
            "/planned_path", _segments(points), PLANNED_COLOUR, thickness=0.005)

    def show_trace(self, points) -> None:
        """The executed flange path so far (P, 3) m, as a blue polyline (thinned)."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        if len(points) > _MAX_TRACE_POINTS:
            points = points[np.linspace(0, len(points) - 1, _MAX_TRACE_POINTS).astype(int)]
        if self.trace is None:
            self.trace = self.server.scene.add_line_segments(
                "/executed_trace", _segments(points), TRACE_COLOUR, thickness=0.004)
        else:
            self.trace.points = _segments(points)

    def show_desired(self, q_desired) -> None:
        """The desired flange pose, fkine(q_d), as a frame of thin axes."""
        pose = self.robot.fkine(q_desired)
        if self.desired is None:
            self.desired = self.server.scene.add_frame("/desired_flange", axes_length=0.09,
                                                       axes_radius=0.003)
        self.desired.wxyz, self.desired.position = _wxyz(pose[:3, :3]), pose[:3, 3]


# ----------------------------------------------------------------------------------------------
# Replay of a recorded run


@dataclass(frozen=True)
class Recording:
    """What the replay shows, from a run's bag. t: (N,) s sim time; q, q_d: (N, n) rad
    (q_d None without the controller's reference); planned: (P, 3) m or None; urdf: text."""

    t: np.ndarray
    joint_names: list[str]
    q: np.ndarray
    q_d: np.ndarray | None
    planned: np.ndarray | None
    urdf: str | None


def run_robot(run_dir: Path) -> Robot:
    """The plant's robot of a run (its parameters.yaml), else the default robot."""
    import yaml
    params = run_dir / "parameters.yaml"
    if params.is_file():
        data = yaml.safe_load(params.read_text()) or {}
        path = (data.get("arm_simulator", {}).get("ros__parameters", {})
                .get("robot_description_file"))
        if path:
            return Robot.from_yaml(path)
    return Robot.default()


def load_recording(run_dir: str | Path) -> Recording:
    """A run directory (or its bag directory) -> what the replay shows; BagError / ValueError
    naming what is missing."""
    from arm_bag import BagError, join_tracking, planned_positions, read_bag

    run_dir = Path(run_dir)
    bag_dir = run_dir / "bag" if (run_dir / "bag").is_dir() else run_dir
    bag = read_bag(bag_dir)
    state, reference = contract.JOINT_STATES.name, contract.REFERENCE.name
    if state not in bag or not len(bag[state]):
        raise BagError(f"{bag_dir}: no {state} in the bag: nothing to replay")
    if reference in bag:
        tracking = join_tracking(bag)
        t, names, q, q_d = tracking.t, tracking.joint_names, tracking.q, tracking.q_d
    else:
        states = bag[state]
        t, names, q, q_d = states.stamp, states.names, states.position, None
    description = bag[contract.ROBOT_DESCRIPTION.name] \
        if contract.ROBOT_DESCRIPTION.name in bag else []
    planned = planned_positions(bag) if contract.PLANNED_PATH.name in bag else None
    return Recording(np.asarray(t), list(names), np.asarray(q), q_d, planned,
                     description[-1] if description else None)


def _ordered(names: list[str], robot: Robot, where: str) -> list[int]:
    if sorted(names) != sorted(robot.joint_names):
        raise ValueError(f"{where}: joint names {names} are not the robot's {robot.joint_names}")
    return [names.index(name) for name in robot.joint_names]


class Replay:
    """The replay's state and GUI: the time slider drives everything shown."""

    def __init__(self, scene: ArmScene, recording: Recording):
        self.scene, self.rec = scene, recording
        robot = scene.robot
        index = _ordered(recording.joint_names, robot, f"the bag's {contract.JOINT_STATES.name}")
        self.q = recording.q[:, index]
        self.q_d = None if recording.q_d is None else recording.q_d[:, index]
        self.t = recording.t - recording.t[0]
        self.flange = np.array([robot.fkine(q)[:3, 3] for q in self.q])
        self.desired_flange = (None if self.q_d is None else
                               np.array([robot.fkine(q)[:3, 3] for q in self.q_d]))
        self.playing = False
        self.lock = threading.Lock()
        scene.show_planned(recording.planned)
        gui = scene.server.gui
        duration = float(self.t[-1])
        self.step = float(np.median(np.diff(self.t))) if len(self.t) > 1 else 0.001
        self.slider = gui.add_slider("time (s)", min=0.0, max=round(duration, 6),
                                     step=self.step, initial_value=0.0)
        self.play = gui.add_button("Play")
        self.speed = gui.add_dropdown("speed (x real time)", SPEEDS, initial_value="1")
        self.error = gui.add_markdown("")
        self.slider.on_update(lambda _event: self.render(self.slider.value))
        self.play.on_click(lambda _event: self.toggle())
        self.render(0.0)
        self._thread = threading.Thread(target=self._player, daemon=True)
        self._thread.start()

    def sample(self, time_s: float) -> int:
        """Index of the last sample at or before time_s (s from the run's start)."""
        return int(np.clip(np.searchsorted(self.t, time_s + 1e-9, side="right") - 1, 0,
                           len(self.t) - 1))

    def render(self, time_s: float) -> None:
        with self.lock:
            k = self.sample(float(time_s))
            scene = self.scene
            scene.show(self.q[k])
            scene.show_trace(self.flange[:k + 1])
            lines = [f"**t = {self.t[k]:.3f} s** (sample {k + 1} of {len(self.t)})", ""]
            if self.q_d is not None:
                scene.show_desired(self.q_d[k])
                e = np.degrees(self.q_d[k] - self.q[k])
                flange_mm = 1e3 * np.linalg.norm(self.desired_flange[k] - self.flange[k])
                lines += ["tracking error e = q_d - q, deg:  "]
                lines += [f"`{name}` {x:+.3e}  " for name, x in zip(scene.robot.joint_names, e)]
                lines += ["", f"flange position error: {flange_mm:.3f} mm"]
            self.error.content = "\n".join(lines)

    def toggle(self) -> None:
        self.playing = not self.playing
        if self.playing and self.slider.value >= self.slider.max:
            self.slider.value = 0.0
        self.play.label = "Pause" if self.playing else "Play"

    def _player(self) -> None:
        last = time.monotonic()
        while True:
            time.sleep(_FRAME_PERIOD_S)
            now = time.monotonic()
            if self.playing:
                value = min(self.slider.value + float(self.speed.value) * (now - last),
                            self.slider.max)
                self.slider.value = value  # its callback renders
                if value >= self.slider.max:
                    self.playing = False
                    self.play.label = "Play"
            last = now


# ----------------------------------------------------------------------------------------------
# The model alone: joint sliders and an IK target


def branch(robot: Robot, q) -> str:
    """Which inverse-kinematics branch q (n,) rad is on, in words (shoulder, elbow, wrist)."""
    frames = robot.frames(q)
    wrist = frames[min(3, robot.n)][:3, 3]
    shoulder = "front" if wrist[0] * math.cos(q[0]) + wrist[1] * math.sin(q[0]) >= 0 else "back"
    elbow = "+" if q[2] >= 0 else "-"
    wrist_sign = "+" if robot.n < 5 or q[4] >= 0 else "- (flipped)"
    return f"shoulder {shoulder}, elbow q3 {elbow}, wrist q5 {wrist_sign}"


class ModelView:
    """One slider per joint (forward kinematics) and a draggable flange target (ikine)."""

    def __init__(self, scene: ArmScene):
        self.scene = scene
        robot = scene.robot
        gui = scene.server.gui
        self.busy = False
        self.sliders = []
        for name, limits in zip(robot.joint_names, robot.position_limits):
            low, high = limits if limits is not None else (-math.pi, math.pi)
            slider = gui.add_slider(f"{name} (deg)", min=round(math.degrees(low), 3),
                                    max=round(math.degrees(high), 3), step=0.1, initial_value=0.0)
            slider.on_update(lambda _event: self.on_joints())
            self.sliders.append(slider)
        self.status = gui.add_markdown("")
        pose = robot.fkine(np.zeros(robot.n))
        self.target = scene.server.scene.add_transform_controls(
            "/target", scale=0.25, wxyz=_wxyz(pose[:3, :3]), position=pose[:3, 3])
        self.target.on_update(lambda _event: self.on_target())
        self.on_joints()

    def _q(self) -> np.ndarray:
        return np.radians([s.value for s in self.sliders])

    def on_joints(self) -> None:
        """The sliders moved: forward kinematics; the target follows the flange."""
        if self.busy:
            return
        q = self._q()
        self.scene.show(q)
        pose = self.scene.robot.fkine(q)
        self.busy = True
        try:
            self.target.wxyz, self.target.position = _wxyz(pose[:3, :3]), pose[:3, 3]
        finally:
            self.busy = False
        self.status.content = self._describe(q, "forward kinematics")

    def on_target(self) -> None:
        """The target moved: ikine from the current joints; a failure is shown, not raised."""
        if self.busy:
            return
        from scipy.spatial.transform import Rotation
        w, x, y, z = self.target.wxyz
        pose = np.eye(4)
        pose[:3, :3] = Rotation.from_quat([x, y, z, w]).as_matrix()
        pose[:3, 3] = self.target.position
        try:
            q = self.scene.robot.ikine(pose, self._q())
        except IKError as error:  # shown, not raised: the arm stays where it was
            self.status.content = f"**IK failed**: {error}"
            return
        self.busy = True
        try:
            for slider, value in zip(self.sliders, np.degrees(q)):
                slider.value = float(round(value, 1))
        finally:
            self.busy = False
        self.scene.show(q)
        self.status.content = self._describe(q, "IK solved, branch nearest the previous joints")

    def _describe(self, q, how: str) -> str:
        pose = self.scene.robot.fkine(q)
        return (f"**{how}**: {branch(self.scene.robot, q)}\n\n"
                f"flange m: {pose[0, 3]:+.4f} {pose[1, 3]:+.4f} {pose[2, 3]:+.4f}")


# ----------------------------------------------------------------------------------------------
# Live over DDS


class LiveView:
    """The running suite (``arm_ros.live.LiveFeed``): the newest state, the flange trace since
    the viewer started, the planned path and the desired pose from the controller's
    reference."""

    def __init__(self, scene: ArmScene, domain: int | None = None):
        from arm_ros.live import LiveFeed

        self.scene = scene
        self.feed = LiveFeed(scene.robot.joint_names, domain)
        self.trace: list[np.ndarray] = []
        self.status = scene.server.gui.add_markdown(
            f"waiting for {contract.JOINT_STATES.name} ...")
        self.state = self.reference = None

    def spin_once(self, timeout: float) -> None:
        """Take what arrived for up to ``timeout`` s, then redraw from the newest sample."""
        self.feed.spin(timeout)
        state, states, reference, planned, problem = self.feed.take()
        robot = self.scene.robot
        self.trace += [robot.fkine(q)[:3, 3] for q in states]
        if planned is not None:
            self.scene.show_planned(planned)
        if problem is not None:
            self.status.content = f"**{problem}**"
        self.state = state or self.state
        self.reference = reference if reference is not None else self.reference
        if state is None:
            return
        stamp, q = state
        self.scene.show(q)
        self.scene.show_trace(np.array(self.trace))
        lines = [f"**live: t = {stamp:.3f} s**"]
        if self.reference is not None:
            self.scene.show_desired(self.reference)
            lines += ["", "e = q_d - q, deg: " + " ".join(
                f"{x:+.2e}" for x in np.degrees(self.reference - q))]
        self.status.content = "\n".join(lines)

    def close(self) -> None:
        self.feed.close()


# ----------------------------------------------------------------------------------------------
# Serving


class _Stop(Exception):
    pass


def _raise_stop(_signum, _frame):
    raise _Stop()


def serve(mode: str, *, run_dir: str | None = None, robot_file: str | None = None,
          host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, domain: int | None = None,
          out=sys.stdout) -> int:
    """Serve the viewer until Ctrl-C or SIGTERM; returns 0. mode: replay | live | model."""
    import viser

    robot = Robot.from_yaml(robot_file) if robot_file else None
    recording = None
    if mode == "replay":
        recording = load_recording(run_dir)  # errors before the server starts
        robot = robot or run_robot(Path(run_dir))
    robot = robot or Robot.default()
    floor = None
    if recording is not None:  # below the lowest point of the arm and of the path in the run
        lowest = min([float(np.min(robot.frames(q)[:, 2, 3])) for q in recording.q[::50]]
                     + ([float(np.min(recording.planned[:, 2]))]
                        if recording.planned is not None and len(recording.planned) else []))
        floor = min(-0.4 * reach(robot), lowest - 0.1)
    server = viser.ViserServer(host=host, port=port, verbose=False)
    if port and server.get_port() != port:  # viser moves on to the next free port: we do not
        server.stop()
        raise ValueError(f"view: port {port} on {host} is in use; choose another with --port")
    # Our own handlers for both: a process started in the background may have SIGINT ignored
    previous = {sig: signal.signal(sig, _raise_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    live = None
    try:
        scene = ArmScene(server, robot, recording.urdf if recording else None, floor_z=floor)
        if mode == "replay":
            Replay(scene, recording)
            what = f"replay of {run_dir}"
        elif mode == "live":
            live = LiveView(scene, domain)
            what = "live view of the running suite"
        else:
            ModelView(scene)
            what = f"model {robot.name}"
        print(f"arm-motion view: {what} at http://{host}:{server.get_port()}/ "
              f"(Ctrl-C to stop)", file=out, flush=True)
        while True:
            if live is not None:
                live.spin_once(_FRAME_PERIOD_S)
            else:
                time.sleep(0.2)
    except (KeyboardInterrupt, _Stop):
        print("arm-motion view: stopped", file=out, flush=True)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if live is not None:
            live.close()
        server.stop()
    return 0
