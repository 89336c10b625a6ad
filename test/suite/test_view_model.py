"""The viewer's model mode and its errors, in process (no browser): the joint sliders drive
fkine, the dragged target is solved with ikine (a failure shown, not raised)."""
import socket
import subprocess
import sys

import numpy as np
import pytest

viser = pytest.importorskip("viser")

from arm_motion.view import ArmScene, ModelView, _wxyz, branch  # noqa: E402


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def server():
    srv = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    yield srv
    srv.stop()


def test_sliders_drive_fkine_and_the_target_is_solved_by_ikine(robot, server):
    scene = ArmScene(server, robot)
    model = ModelView(scene)
    # sliders (degrees) -> the arm and the target at fkine
    q = np.array([30.0, -45.0, 60.0, 20.0, 45.0, -30.0])
    for slider, value in zip(model.sliders, q):
        slider.value = value  # each change runs the callback, as a drag in the page does
    np.testing.assert_allclose(scene.q, np.radians(q), rtol=0, atol=1e-12)
    pose = robot.fkine(np.radians(q))
    np.testing.assert_allclose(model.target.position, pose[:3, 3], rtol=0, atol=1e-9)
    flange = scene.urdf.get_transform("tool0", "base_link")  # what the scene draws
    np.testing.assert_allclose(flange, pose, rtol=0, atol=1e-9)
    assert "forward kinematics" in model.status.content

    # the target dragged to another reachable pose: ikine from the current joints
    goal = robot.fkine(np.radians([10.0, -30.0, 70.0, -15.0, 35.0, 5.0]))
    model.target.wxyz, model.target.position = _wxyz(goal[:3, :3]), goal[:3, 3]
    model.on_target()
    np.testing.assert_allclose(robot.fkine(scene.q), goal, rtol=0, atol=1e-9)
    np.testing.assert_allclose(scene.q, robot.ikine(goal, np.radians(q)), rtol=0, atol=1e-9)
    np.testing.assert_allclose([s.value for s in model.sliders], np.degrees(scene.q), atol=0.05)
    assert "IK solved" in model.status.content
    assert branch(robot, scene.q) in model.status.content

    # an unreachable target: the failure is shown, the arm stays
    before = scene.q.copy()
    model.target.position = (3.0, 0.0, 0.0)
    model.on_target()
    assert model.status.content.startswith("**IK failed**")
    np.testing.assert_array_equal(scene.q, before)


def test_branch_names_the_elbow_and_wrist_signs(robot):
    assert "elbow q3 +" in branch(robot, np.radians([0, -30, 60, 0, 40, 0]))
    assert "elbow q3 -" in branch(robot, np.radians([0, -30, -60, 0, 40, 0]))
    assert "wrist q5 - (flipped)" in branch(robot, np.radians([0, -30, 60, 0, -40, 0]))


def test_a_directory_without_a_bag_is_one_line_and_exit_2(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "arm_motion", "view", str(tmp_path / "none"),
                           "--port", str(_free_port())], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("arm-motion: error: ") and len(proc.stderr.splitlines()) == 1
    assert "no such bag directory" in proc.stderr


@pytest.mark.timeout(240)
def test_run_with_view_serves_live_then_the_replay_until_interrupted(tmp_path, ros_domain):
    """arm-motion run --view: the live viewer is up before the nodes (its URL printed), the run
    completes, then the same URL serves the replay until SIGINT, which ends it with 0."""
    import signal
    import time
    import urllib.request

    import yaml

    from arm_motion.processes import ros_environment
    scenario = tmp_path / "short_step.yaml"
    scenario.write_text(yaml.safe_dump({
        "name": "short_step", "type": "step", "duration": 0.3, "initial_positions_deg": [0] * 6,
        "target_deg": [30, -45, 60, 20, 45, -30]}))
    port = _free_port()
    url = f"http://127.0.0.1:{port}/"
    log = open(tmp_path / "run.log", "w+")
    proc = subprocess.Popen([sys.executable, "-m", "arm_motion", "run", "--scenario", str(scenario),
                             "--out", str(tmp_path / "run"), "--quiet", "--no-plots", "--view",
                             "--view-port", str(port)], stdout=log, stderr=subprocess.STDOUT,
                            env=ros_environment(ros_domain))
    try:
        deadline = time.monotonic() + 180
        text = ""
        while f"replay of {tmp_path / 'run'} at {url}" not in text:
            assert proc.poll() is None and time.monotonic() < deadline, text
            time.sleep(0.3)
            log.seek(0)
            text = log.read()
        assert f"live view of the run: {url}" in text
        assert text.index("live view of the run") < text.index("step CTC")  # before the result
        with urllib.request.urlopen(url, timeout=10) as reply:
            assert reply.status == 200 and b"<html" in reply.read().lower()
        viewer_log = (tmp_path / "run" / "logs" / "viewer.log").read_text()
        assert f"live view of the running suite at {url}" in viewer_log
        proc.send_signal(signal.SIGINT)
        assert proc.wait(20) == 0
        # the live viewer was ended by PID after the run, cleanly
        viewer_log = (tmp_path / "run" / "logs" / "viewer.log").read_text()
        assert "arm-motion view: stopped" in viewer_log and "Traceback" not in viewer_log
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)


def test_a_busy_port_is_one_line_and_exit_2(tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        proc = subprocess.run([sys.executable, "-m", "arm_motion", "view", "--port", str(port)],
                              capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert f"arm-motion: error: view: port {port} on 127.0.0.1 is in use" in proc.stderr


def _recording(robot, duration=1.0, rate=100):
    from arm_motion.view import Recording
    t = 5.0 + np.arange(int(duration * rate) + 1) / rate  # sim time need not start at 0
    q = np.radians([30.0, -45.0, 60.0, 20.0, 45.0, -30.0]) * (t - t[0])[:, None] / duration
    q_d = q + np.radians(1e-3) * np.arange(1, robot.n + 1)
    planned = np.array([robot.fkine(qk)[:3, 3] for qk in q[::10]])
    # joint names in another order than the robot's: the replay reorders them
    order = list(reversed(range(robot.n)))
    return Recording(t, [robot.joint_names[j] for j in order], q[:, order], q_d[:, order],
                     planned, None)


def test_replay_slider_play_pause_and_speed(robot, server):
    import time

    from arm_motion.view import Replay
    replay = Replay(ArmScene(server, robot), _recording(robot))
    q_end = np.radians([30.0, -45.0, 60.0, 20.0, 45.0, -30.0])
    assert replay.slider.max == pytest.approx(1.0)
    replay.slider.value = 0.505  # between samples: the last one at or before it is shown
    np.testing.assert_allclose(replay.scene.q, 0.5 * q_end, rtol=0, atol=1e-12)
    np.testing.assert_allclose(replay.scene.urdf.get_transform("tool0", "base_link"),
                               robot.fkine(0.5 * q_end), rtol=0, atol=1e-9)
    text = replay.error.content
    assert "t = 0.500 s" in text and "sample 51 of 101" in text
    for j, name in enumerate(robot.joint_names):
        assert f"`{name}` {1e-3 * (j + 1):+.3e}" in text
    # Play runs to the end and stops there; Pause holds the time
    replay.speed.value = "4"
    replay.toggle()
    assert replay.play.label == "Pause"
    deadline = time.monotonic() + 20
    while replay.playing and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not replay.playing and replay.play.label == "Play"
    assert replay.slider.value == pytest.approx(1.0)
    np.testing.assert_allclose(replay.scene.q, q_end, rtol=0, atol=1e-12)
    replay.toggle()  # from the end, Play starts again from 0
    assert replay.playing and replay.slider.value < 0.5
    replay.toggle()
    held = replay.slider.value
    time.sleep(0.3)
    assert not replay.playing and replay.slider.value == held
