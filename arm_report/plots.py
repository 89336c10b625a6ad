"""Plots of a run like the paper's figures 8-15, and ``arm.gif``, from arrays (ROS-free).

Figures are built on ``matplotlib.figure.Figure`` with the Agg canvas directly, never pyplot:
no GUI backend, no global figure state, safe in worker processes. Angles are plotted in
degrees, positions in metres, torques in N m, against time in seconds.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from arm_bag import Tracking, join_tracking, planned_positions, read_bag

_COLUMNS = 3
_DPI = 100


def _figure(width: float, height: float, layout: str | None = "constrained") -> Figure:
    fig = Figure(figsize=(width, height), dpi=_DPI, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def _joint_grid(n: int, title: str) -> tuple[Figure, list]:
    rows = math.ceil(n / _COLUMNS)
    fig = _figure(4.0 * min(n, _COLUMNS), 2.6 * rows)
    axes = fig.subplots(rows, min(n, _COLUMNS), squeeze=False, sharex=True).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.suptitle(title)
    for ax in axes[-_COLUMNS:]:
        ax.set_xlabel("time (s)")
    return fig, list(axes[:n])


def save(fig: Figure, path: str | Path) -> Path:
    """Write a figure as PNG; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    return path


# ----------------------------------------------------------------------------------------------
# Joint space (figures 8, 10-13, 15)


def joint_tracking_figure(t, q, q_d, joint_names, title="Joint tracking") -> Figure:
    """Desired (dashed) and actual (solid) joint angles, one subplot per joint, degrees.

    t: (N,) s; q, q_d: (N, n) rad.
    """
    fig, axes = _joint_grid(len(joint_names), title)
    for j, ax in enumerate(axes):
        ax.plot(t, np.degrees(q_d[:, j]), "--", label="desired")
        ax.plot(t, np.degrees(q[:, j]), label="actual")
        ax.set_title(joint_names[j])
        ax.set_ylabel("angle (deg)")
    axes[0].legend(loc="best")
    return fig


def tracking_error_figure(t, q, q_d, joint_names, title="Tracking error e = q_d - q") -> Figure:
    """e = q_d - q per joint, degrees. t: (N,) s; q, q_d: (N, n) rad."""
    fig, axes = _joint_grid(len(joint_names), title)
    error = np.degrees(np.asarray(q_d) - np.asarray(q))
    for j, ax in enumerate(axes):
        ax.plot(t, error[:, j])
        ax.set_title(joint_names[j])
        ax.set_ylabel("error (deg)")
    return fig


def torque_figure(t, tau, joint_names, title="Joint torques") -> Figure:
    """Applied torque per joint, N m. t: (N,) s; tau: (N, n) N m."""
    fig, axes = _joint_grid(len(joint_names), title)
    for j, ax in enumerate(axes):
        ax.plot(t, tau[:, j])
        ax.set_title(joint_names[j])
        ax.set_ylabel("torque (N m)")
    return fig


def reference_figure(t, qd_d, qdd_d, joint_names,
                     title="Reference: desired velocity and acceleration") -> Figure:
    """Desired velocity (deg/s) and acceleration (deg/s^2), two rows per joint's column.

    t: (N,) s; qd_d: (N, n) rad/s; qdd_d: (N, n) rad/s^2.
    """
    n = len(joint_names)
    fig = _figure(2.6 * n, 5.0)
    axes = fig.subplots(2, n, squeeze=False, sharex=True)
    fig.suptitle(title)
    for j in range(n):
        axes[0, j].plot(t, np.degrees(qd_d[:, j]))
        axes[0, j].set_title(joint_names[j])
        axes[1, j].plot(t, np.degrees(qdd_d[:, j]), color="C1")
        axes[1, j].set_xlabel("time (s)")
    axes[0, 0].set_ylabel("velocity (deg/s)")
    axes[1, 0].set_ylabel("acceleration (deg/s$^2$)")
    return fig


# ----------------------------------------------------------------------------------------------
# Cartesian space (figure 9) and the path in 3D


def euler_zyz(r: np.ndarray) -> np.ndarray:
    """ZYZ Euler angles (phi, theta, psi) rad of rotations (N, 3, 3), theta in [0, pi].

    Paper eq. (6)-(8): phi = atan2(r23, r13), theta = atan2(sqrt(r13^2 + r23^2), r33),
    psi = atan2(r32, -r31). At theta = 0 or pi only phi +- psi is defined: phi is set to 0.
    """
    r = np.asarray(r)
    s = np.hypot(r[:, 0, 2], r[:, 1, 2])
    theta = np.arctan2(s, r[:, 2, 2])
    regular = s > 1e-9
    phi = np.where(regular, np.arctan2(r[:, 1, 2], r[:, 0, 2]), 0.0)
    # Singular: R = Rz(phi) Ry(theta) Rz(psi) with phi = 0, Ry(0) = I or Ry(pi) = diag(-1, 1, -1).
    flip = np.where(r[:, 2, 2] < 0.0, -1.0, 1.0)
    psi = np.where(regular, np.arctan2(r[:, 2, 1], -r[:, 2, 0]),
                   np.arctan2(-flip * r[:, 0, 1], flip * r[:, 0, 0]))
    return np.column_stack([phi, theta, psi])


def euler_rpy(r: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw rad (R = Rz(yaw) Ry(pitch) Rx(roll)) of rotations (N, 3, 3)."""
    r = np.asarray(r)
    return np.column_stack([np.arctan2(r[:, 2, 1], r[:, 2, 2]),
                            np.arctan2(-r[:, 2, 0], np.hypot(r[:, 2, 1], r[:, 2, 2])),
                            np.arctan2(r[:, 1, 0], r[:, 0, 0])])


def orientation_angles(r: np.ndarray) -> tuple[np.ndarray, tuple[str, str, str]]:
    """(N, 3) rad angles of rotations (N, 3, 3) and their names, ZYZ or RPY.

    ZYZ (the paper's) unless the run comes nearer its singularity (theta = 0 or pi, e.g. a tool
    pointing straight down) than RPY's (pitch = +-90 deg), where the angles jump meaninglessly.
    Angles are unwrapped in time so a crossing of +-180 deg does not draw a vertical line.
    """
    zyz, rpy = euler_zyz(r), euler_rpy(r)
    if np.min(np.abs(np.sin(zyz[:, 1]))) >= np.min(np.abs(np.cos(rpy[:, 1]))):
        return np.unwrap(zyz, axis=0), ("phi (Z)", "theta (Y)", "psi (Z)")
    return np.unwrap(rpy, axis=0), ("roll (X)", "pitch (Y)", "yaw (Z)")


def flange_poses(robot, q) -> np.ndarray:
    """(N, 4, 4) flange poses (DH frame n, base frame) of joint angles q (N, n) rad."""
    return np.array([robot.fkine(qk) for qk in q])


def end_effector_figure(t, robot, q, q_d=None, title="End effector") -> Figure:
    """Flange position (m) and orientation (deg) against time; desired dashed when q_d given.

    t: (N,) s; q, q_d: (N, n) rad. Orientation convention as ``orientation_angles`` picks it
    from the actual motion (the desired one is shown in the same convention).
    """
    poses = flange_poses(robot, q)
    angles, labels = orientation_angles(poses[:, :3, :3])
    use_zyz = labels[0].startswith("phi")
    fig = _figure(12.0, 5.0)
    axes = fig.subplots(2, 3, squeeze=False, sharex=True)
    fig.suptitle(title)
    desired = None
    if q_d is not None:
        desired = flange_poses(robot, q_d)
        d_angles = np.unwrap((euler_zyz if use_zyz else euler_rpy)(desired[:, :3, :3]), axis=0)
    for k, axis in enumerate("xyz"):
        ax = axes[0, k]
        if desired is not None:
            ax.plot(t, desired[:, k, 3], "--", label="desired")
        ax.plot(t, poses[:, k, 3], label="actual")
        ax.set_title(f"{axis} (m)")
        ax = axes[1, k]
        if desired is not None:
            ax.plot(t, np.degrees(d_angles[:, k]), "--", label="desired")
        ax.plot(t, np.degrees(angles[:, k]), label="actual")
        ax.set_title(f"{labels[k]} (deg)")
        ax.set_xlabel("time (s)")
    axes[0, 0].legend(loc="best")
    return fig


def path_3d_figure(executed, planned=None, desired=None,
                   title="End-effector path (base frame)") -> Figure:
    """3D view of flange paths (P, 3) m: planned knots, desired (sampled) and executed."""
    fig = _figure(6.0, 6.0)
    ax = fig.add_subplot(projection="3d")
    if planned is not None and len(planned):
        ax.plot(planned[:, 0], planned[:, 1], planned[:, 2], "o--", ms=3, label="planned")
    if desired is not None:
        ax.plot(desired[:, 0], desired[:, 1], desired[:, 2], ":", label="desired")
    ax.plot(executed[:, 0], executed[:, 1], executed[:, 2], label="executed")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    _equal_axes(ax, [p for p in (executed, planned, desired) if p is not None and len(p)])
    ax.legend(loc="best")
    ax.set_title(title)
    return fig


def _equal_axes(ax, point_sets, margin: float = 1.0) -> None:
    """Cube limits (m) holding every point of the (P, 3) sets, half-width scaled by margin."""
    points = np.vstack(point_sets)
    centre = 0.5 * (points.max(axis=0) + points.min(axis=0))
    half = margin * max(0.5 * float(np.max(points.max(axis=0) - points.min(axis=0))), 1e-3)
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - half, c + half)


# ----------------------------------------------------------------------------------------------
# Animation (the paper's Simscape video)


def frame_indices(count: int, max_frames: int) -> np.ndarray:
    """At most max_frames sample indices spread evenly over count samples, first and last kept."""
    if count <= 0:
        raise ValueError("no samples to animate")
    return np.unique(np.linspace(0, count - 1, min(count, max_frames)).round().astype(int))


_GIF_PX = 640
_LIGHT_AMBIENT = 0.4


def _rgb(colour) -> np.ndarray:
    return np.asarray(colour[:3], dtype=float) / 255.0


class ArmSolids:
    """The viewer's arm (``arm_motion.view``) as triangles for matplotlib: the URDF's visuals
    (yourdfpy's meshes and material colours) and the base and flange balls, posed by the URDF's
    forward kinematics, shaded by a Lambert light from beside the camera."""

    def __init__(self, robot, urdf_text: str | None = None, camera=None):
        import io

        import trimesh
        import yourdfpy

        from arm_model.urdf import robot_urdf
        from arm_report import look

        self.urdf = yourdfpy.URDF.load(io.StringIO(urdf_text or robot_urdf(robot)),
                                       build_scene_graph=True, load_meshes=True)
        self.camera = camera or look.default_camera(robot)
        eye = np.asarray(self.camera.position, dtype=float) - np.asarray(self.camera.look_at)
        eye /= np.linalg.norm(eye)
        left = np.cross(eye, [0.0, 0.0, 1.0])  # seen from the camera, to the left
        light = eye + 0.7 * left / np.linalg.norm(left) + np.array([0.0, 0.0, 0.9])
        self.light = light / np.linalg.norm(light)  # from above, left of the camera
        self.base_ball = trimesh.creation.icosphere(subdivisions=2, radius=look.BASE_BALL_M)
        self.flange_ball = trimesh.creation.icosphere(subdivisions=2, radius=look.FLANGE_BALL_M)
        self.ball_colours = (_rgb(look.BASE_COLOUR), _rgb(look.FLANGE_COLOUR))

    def triangles(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(F, 3, 3) m triangles in the base frame and their shaded RGB colours (F, 3) at q."""
        self.urdf.update_cfg(np.asarray(q, dtype=float))
        parts, colours = [], []
        for mesh in self.urdf.scene.dump():
            parts.append(mesh.triangles)
            colours.append(np.repeat(_rgb(mesh.visual.main_color)[None], len(mesh.faces), 0))
        tool = self.urdf.get_transform("tool0", "base_link")
        for ball, colour, pose in ((self.base_ball, self.ball_colours[0], np.eye(4)),
                                   (self.flange_ball, self.ball_colours[1], tool)):
            parts.append(ball.triangles + pose[:3, 3])
            colours.append(np.repeat(colour[None], len(ball.faces), 0))
        triangles, colours = np.concatenate(parts), np.concatenate(colours)
        normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        lit = _LIGHT_AMBIENT + (1.0 - _LIGHT_AMBIENT) * np.clip(normals @ self.light, 0.0, 1.0)
        return triangles, colours * lit[:, None]

    def view(self, ax) -> None:
        """Look at the scene as the viewer's camera does: its direction and field of view."""
        eye = np.asarray(self.camera.position, dtype=float) - np.asarray(self.camera.look_at)
        ax.view_init(elev=math.degrees(math.atan2(eye[2], math.hypot(eye[0], eye[1]))),
                     azim=math.degrees(math.atan2(eye[1], eye[0])))
        ax.set_proj_type("persp", focal_length=1.0 / math.tan(0.5 * self.camera.fov))


def animate_arm(robot, t, q, path, planned=None, max_frames: int = 100,
                fps: float | None = None, urdf_text: str | None = None) -> Path:
    """Write a 640 x 640 px GIF of the arm as ``arm-motion view`` shows it: the URDF's links as
    shaded solids (``urdf_text``, default the URDF of ``robot``), the base and flange balls,
    seen from the viewer's camera direction, the planned flange path (green) and the executed
    trace (blue) growing behind the flange.

    t: (N,) s; q: (N, n) rad; planned: (P, 3) m, base frame. At most max_frames frames; fps
    default: real time, kept within 5..25 frames per second.
    """
    from matplotlib.animation import PillowWriter
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from arm_report import look

    t = np.asarray(t, dtype=float)
    index = frame_indices(len(t), max_frames)
    q = np.asarray(q, dtype=float)[index]
    solids = ArmSolids(robot, urdf_text)
    trace = np.array([robot.fkine(qk)[:3, 3] for qk in q])
    if fps is None:
        span = float(t[index[-1]] - t[index[0]])
        fps = len(index) / span if span > 0 else 10.0
    fps = float(np.clip(fps, 5.0, 25.0))

    # No layout engine: re-running it on every frame would dominate the time to write the GIF.
    fig = _figure(_GIF_PX / _DPI, _GIF_PX / _DPI, layout=None)
    ax = fig.add_axes((0.0, 0.0, 1.0, 0.94), projection="3d")
    solids.view(ax)
    origins = np.array([robot.frames(qk)[:, :3, 3] for qk in q]).reshape(-1, 3)
    _equal_axes(ax, [origins] + ([planned] if planned is not None and len(planned) else []),
                margin=1.15)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.set_axis_off()
    if planned is not None and len(planned):
        ax.plot(planned[:, 0], planned[:, 1], planned[:, 2], color=_rgb(look.PLANNED_COLOUR),
                lw=1.5, label="planned path")
    (executed,) = ax.plot([], [], [], color=_rgb(look.TRACE_COLOUR), lw=1.5, label="executed")
    label = fig.suptitle("", y=0.98)
    ax.legend(loc="upper left", fontsize="small")
    arm = None

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # The writer driven directly: FuncAnimation would draw every frame twice.
    writer = PillowWriter(fps=fps)
    with writer.saving(fig, str(path), dpi=_DPI):
        for k, qk in enumerate(q):
            if arm is not None:
                arm.remove()
            triangles, colours = solids.triangles(qk)
            arm = ax.add_collection3d(Poly3DCollection(triangles, facecolors=colours,
                                                       edgecolors=colours, linewidths=0.3))
            executed.set_data_3d(trace[:k + 1, 0], trace[:k + 1, 1], trace[:k + 1, 2])
            label.set_text(f"t = {t[index[k]]:.2f} s")
            writer.grab_frame()
    return path


# ----------------------------------------------------------------------------------------------
# All of a run


PLOT_FILES = ("joint_tracking.png", "tracking_error.png", "torques.png", "reference.png",
              "end_effector.png", "path_3d.png", "arm.gif")


def plot_run(tracking: Tracking, robot, out_dir: str | Path, planned=None, title: str = "",
             max_frames: int = 100) -> dict[str, Path]:
    """Every plot of a run into out_dir (names: PLOT_FILES); returns {file name: path}.

    planned: (P, 3) m, the planned flange path (knots of /arm_planner/planned_path).
    """
    out = Path(out_dir)
    prefix = f"{title}: " if title else ""
    tr, names = tracking, tracking.joint_names
    executed = flange_poses(robot, tr.q)[:, :3, 3]
    desired = flange_poses(robot, tr.q_d)[:, :3, 3]
    figures = {
        "joint_tracking.png": joint_tracking_figure(tr.t, tr.q, tr.q_d, names,
                                                    f"{prefix}joint tracking"),
        "tracking_error.png": tracking_error_figure(tr.t, tr.q, tr.q_d, names,
                                                    f"{prefix}tracking error e = q_d - q"),
        "torques.png": torque_figure(tr.t, tr.tau, names, f"{prefix}joint torques"),
        "reference.png": reference_figure(tr.t, tr.qd_d, tr.qdd_d, names,
                                          f"{prefix}desired velocity and acceleration"),
        "end_effector.png": end_effector_figure(tr.t, robot, tr.q, tr.q_d,
                                                f"{prefix}end effector"),
        "path_3d.png": path_3d_figure(executed, planned, desired, f"{prefix}end-effector path"),
    }
    written = {name: save(fig, out / name) for name, fig in figures.items()}
    written["arm.gif"] = animate_arm(robot, tr.t, tr.q, out / "arm.gif", planned,
                                     max_frames=max_frames)
    return written


def plots_from_bag(bag_path: str | Path, robot, out_dir: str | Path, title: str = "",
                   max_frames: int = 100) -> dict[str, Path]:
    """``plot_run`` on a recorded run (state joined with the reference by stamp)."""
    bag = read_bag(bag_path)
    return plot_run(join_tracking(bag), robot, out_dir, planned_positions(bag), title,
                    max_frames)
