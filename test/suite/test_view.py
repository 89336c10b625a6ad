"""``arm-motion view`` in a real browser: headless Chromium (Debian's package) over the DevTools
protocol, on 127.0.0.1 only.

The viewer replays a recorded run; the test screenshots the page and finds the base and flange
balls by colour: their centres must be within a few pixels of base_link's origin and of
fkine(q) projected through the camera the viewer sets (a pinhole computed here). Dragging the
time slider must move the flange in the picture to fkine of the sample at the new time, and
the panel must show that sample's tracking error from the bag.
"""
import base64
import io
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = shutil.which("chromium")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="Debian's chromium is not installed (make test installs it with "
                             "apt-get when run as root; as another user: apt-get install chromium)")

WIDTH, HEIGHT = 1280, 800
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync",
                  # WebGL in software (SwiftShader): there is no GPU here
                  "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                  # nothing but loopback resolves: the page can reach no other host
                  "--host-resolver-rules=MAP * ~NOTFOUND , EXCLUDE 127.0.0.1",
                  "--remote-debugging-address=127.0.0.1", "--remote-debugging-port=0",
                  f"--window-size={WIDTH},{HEIGHT}", "--force-device-scale-factor=1"]
# The landmark colours of arm_motion.view: hue in degrees
BASE_HUE, FLANGE_HUE, PATH_HUE = 185.5, 300.0, 130.0
PIXEL_TOLERANCE = 3.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen, timeout: float = 10.0) -> None:
    """End a process by its PID: SIGINT, then SIGKILL after the timeout."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5.0)


class DevTools:
    """A minimal Chrome DevTools protocol client over one page's websocket."""

    def __init__(self, ws_url: str):
        from websockets.sync.client import connect
        assert ws_url.startswith("ws://127.0.0.1:"), ws_url
        self.ws = connect(ws_url, max_size=None, open_timeout=10)
        self.next_id = 0

    def call(self, method: str, **params):
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            message = json.loads(self.ws.recv(timeout=60))
            if message.get("id") == self.next_id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message["result"]

    def evaluate(self, expression: str):
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return result["result"].get("value")

    def screenshot(self) -> np.ndarray:
        from PIL import Image
        data = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        return np.array(Image.open(io.BytesIO(data)).convert("RGB"))

    def close(self) -> None:
        self.ws.close()


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    """A pick-and-place run over DDS (lockstep), recorded to a bag; no plots."""
    from arm_motion import orchestrator
    from arm_motion.processes import fresh_domain_id, release_domain_id
    domain = fresh_domain_id()
    previous = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    os.environ.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    try:
        out = tmp_path_factory.mktemp("view") / "run"
        orchestrator.run(orchestrator.RunOptions(scenario="pick_place", out=str(out),
                                                 progress=False, plots=False))
    finally:
        for key, value in previous.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        release_domain_id(domain)
    return out


@pytest.fixture
def viewer(tmp_path):
    """Start ``arm-motion view ARGS`` on a free port of 127.0.0.1; returns its URL."""
    started = []

    def start(*args, env=None):
        port = _free_port()
        log = open(tmp_path / f"viewer-{port}.log", "w+")
        proc = subprocess.Popen([sys.executable, "-m", "arm_motion", "view", *map(str, args),
                                 "--host", "127.0.0.1", "--port", str(port)],
                                stdout=log, stderr=subprocess.STDOUT, env=env)
        started.append(proc)
        url = f"http://127.0.0.1:{port}/"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            log.seek(0)
            text = log.read()
            if url in text:
                return url
            assert proc.poll() is None, text
            time.sleep(0.2)
        pytest.fail(f"the viewer printed no URL {url} within 60 s:\n{text}")

    yield start
    for proc in started:
        _stop(proc)
        assert proc.returncode == 0, f"the viewer did not end cleanly ({proc.returncode})"


@pytest.fixture
def browser(tmp_path):
    """Headless Chromium with a fresh profile, driven over the DevTools protocol."""
    profile = tmp_path / "chromium-profile"
    proc = subprocess.Popen([CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
                             "about:blank"], stdout=subprocess.DEVNULL,
                            stderr=open(tmp_path / "chromium.log", "w"))
    try:
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while not port_file.is_file() or len(port_file.read_text().split()) < 2:
            assert proc.poll() is None and time.monotonic() < deadline, \
                (tmp_path / "chromium.log").read_text()
            time.sleep(0.1)
        port = int(port_file.read_text().split()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as reply:
            pages = [t for t in json.load(reply) if t["type"] == "page"]
        tools = DevTools(pages[0]["webSocketDebuggerUrl"])
        tools.call("Emulation.setDeviceMetricsOverride", width=WIDTH, height=HEIGHT,
                   deviceScaleFactor=1, mobile=False)
        yield tools
        tools.close()
    finally:
        _stop(proc)


# ----------------------------------------------------------------------------------------------
# Reading the picture


def _hsv(image: np.ndarray) -> np.ndarray:
    from matplotlib.colors import rgb_to_hsv
    return rgb_to_hsv(image.astype(float) / 255.0)


def _hue_pixels(image: np.ndarray, hue_deg: float, tolerance_deg: float = 12.0) -> np.ndarray:
    """Pixels of one saturated colour (hue within the tolerance)."""
    hsv = _hsv(image)
    distance = np.abs((hsv[..., 0] * 360.0 - hue_deg + 180.0) % 360.0 - 180.0)
    return (distance < tolerance_deg) & (hsv[..., 1] > 0.45) & (hsv[..., 2] > 0.2)


def _hue_mask(image: np.ndarray, hue_deg: float, tolerance_deg: float = 12.0) -> np.ndarray:
    """The largest connected region of one landmark colour (holes, e.g. a highlight, filled)."""
    from scipy import ndimage
    mask = _hue_pixels(image, hue_deg, tolerance_deg)
    labels, count = ndimage.label(mask)
    if count == 0:
        return mask
    sizes = ndimage.sum(mask, labels, range(1, count + 1))
    return ndimage.binary_fill_holes(labels == 1 + int(np.argmax(sizes)))


def _centre(image: np.ndarray, hue_deg: float, min_points: int = 40) -> np.ndarray | None:
    """(x, y) px centre of a landmark ball: a circle fitted (least squares) to the background
    pixels that ring its silhouette, so parts of the arm in front of the ball (whose edges
    are not background) do not pull the centre; None when too little of it is seen."""
    from scipy import ndimage
    mask = _hue_mask(image, hue_deg)
    if mask.sum() < 80:
        return None
    hsv = _hsv(image)
    background = (hsv[..., 1] < 0.2) & (hsv[..., 2] > 0.6)  # white page, grid, shadow
    ring = (ndimage.binary_dilation(mask, iterations=3)
            & ~ndimage.binary_dilation(mask, iterations=1) & background)
    ys, xs = np.nonzero(ring)
    if len(xs) < min_points:
        return None
    # x^2 + y^2 + D x + E y + F = 0 (Kasa): the centre is (-D/2, -E/2)
    a = np.column_stack([xs, ys, np.ones_like(xs)]).astype(float)
    (d, e, _), *_ = np.linalg.lstsq(a, -(xs.astype(float) ** 2 + ys.astype(float) ** 2),
                                    rcond=None)
    return np.array([-0.5 * d, -0.5 * e])


def _project(camera, point, rect) -> np.ndarray:
    """Pixel (x, y) in the screenshot of a point (3,) m: a pinhole at camera.position looking
    at camera.look_at, up +z, vertical fov, over the canvas rectangle (left, top, w, h)."""
    position, target, up = (np.asarray(v, dtype=float) for v in
                            (camera.position, camera.look_at, camera.up))
    forward = (target - position) / np.linalg.norm(target - position)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    upward = np.cross(right, forward)
    d = np.asarray(point, dtype=float) - position
    focal = 0.5 * rect["height"] / math.tan(0.5 * camera.fov)
    depth = d @ forward
    return np.array([rect["left"] + 0.5 * rect["width"] + focal * (d @ right) / depth,
                     rect["top"] + 0.5 * rect["height"] - focal * (d @ upward) / depth])


def _settled(tools: DevTools, ready, timeout: float = 90.0, between=None) -> np.ndarray:
    """The first screenshot for which ``ready(image)`` holds and that equals the next one;
    ``between()`` is called before each screenshot."""
    deadline = time.monotonic() + timeout
    previous = None
    while time.monotonic() < deadline:
        if between is not None:
            between()
        try:
            image = tools.screenshot()
        except RuntimeError:  # "Not attached to an active page" while the page (re)loads
            time.sleep(0.5)
            continue
        if ready(image) and previous is not None and np.array_equal(image, previous):
            return image
        previous = image if ready(image) else None
        time.sleep(0.5)
    pytest.fail(f"the page did not settle within {timeout} s")


def _save(image: np.ndarray, path: Path) -> None:
    from PIL import Image
    Image.fromarray(image).save(path)


# ----------------------------------------------------------------------------------------------


@pytest.mark.timeout(400)
def test_replay_in_chromium_puts_the_arm_where_fkine_does(recorded_run, viewer, browser,
                                                          tmp_path):
    from arm_bag import join_tracking, read_bag
    from arm_motion.view import default_camera, run_robot

    robot = run_robot(recorded_run)
    tracking = join_tracking(read_bag(recorded_run / "bag"))
    t = tracking.t - tracking.t[0]
    camera = default_camera(robot)

    url = viewer(recorded_run)
    browser.call("Page.enable")
    browser.call("Page.navigate", url=url)
    first = _settled(browser, lambda im: _centre(im, FLANGE_HUE) is not None
                     and _centre(im, BASE_HUE) is not None
                     and "t = 0.000 s" in (browser.evaluate("document.body.innerText") or ""))
    _save(first, tmp_path / "replay-start.png")
    rect = browser.evaluate("""(() => {
        const c = [...document.querySelectorAll('canvas')].sort(
            (a, b) => b.width * b.height - a.width * a.height)[0].getBoundingClientRect();
        return {left: c.left, top: c.top, width: c.width, height: c.height}; })()""")
    assert rect["width"] > 0.9 * WIDTH and rect["height"] > 0.9 * HEIGHT, rect

    base = _project(camera, [0.0, 0.0, 0.0], rect)
    flange = _project(camera, robot.fkine(tracking.q[0])[:3, 3], rect)
    seen_base, seen_flange = _centre(first, BASE_HUE), _centre(first, FLANGE_HUE)
    assert np.linalg.norm(seen_base - base) < PIXEL_TOLERANCE, (seen_base, base)
    assert np.linalg.norm(seen_flange - flange) < PIXEL_TOLERANCE, (seen_flange, flange)

    # drag the time slider's thumb to 70 % of its track
    track = browser.evaluate("""(() => {
        const t = document.querySelector('[role=slider]');
        const root = t.closest('.mantine-Slider-root').getBoundingClientRect();
        const b = t.getBoundingClientRect();
        return {x: b.left + b.width / 2, y: b.top + b.height / 2, left: root.left,
                width: root.width}; })()""")
    target_x = track["left"] + 0.7 * track["width"]
    for kind, x in (("mousePressed", track["x"]), ("mouseMoved", 0.5 * (track["x"] + target_x)),
                    ("mouseMoved", target_x), ("mouseReleased", target_x)):
        browser.call("Input.dispatchMouseEvent", type=kind, x=x, y=track["y"], button="left",
                     buttons=0 if kind == "mouseReleased" else 1, clickCount=1)
    value = float(browser.evaluate("document.querySelector('[role=slider]')"
                                   ".getAttribute('aria-valuenow')"))
    assert 0.5 * t[-1] < value < 0.9 * t[-1], value
    k = int(np.nonzero(t <= value + 1e-9)[0][-1])  # the last sample at or before the time
    moved = _settled(browser, lambda im: f"t = {t[k]:.3f} s" in
                     (browser.evaluate("document.body.innerText") or ""))
    _save(moved, tmp_path / "replay-moved.png")
    seen_moved = _centre(moved, FLANGE_HUE)
    expected = _project(camera, robot.fkine(tracking.q[k])[:3, 3], rect)
    assert np.linalg.norm(seen_moved - expected) < PIXEL_TOLERANCE, (seen_moved, expected)
    assert np.linalg.norm(expected - flange) > 20.0  # the flange moved in the picture
    assert np.linalg.norm(_centre(moved, BASE_HUE) - base) < PIXEL_TOLERANCE
    # the tracking error beside it is the bag's at that sample
    text = browser.evaluate("document.body.innerText")
    e = np.degrees(tracking.q_d[k] - tracking.q[k])
    for name, value in zip(robot.joint_names, e):
        assert f"{name} {value:+.3e}" in text, (name, text)


def _canvas(tools: DevTools) -> dict:
    return tools.evaluate("""(() => {
        const c = [...document.querySelectorAll('canvas')].sort(
            (a, b) => b.width * b.height - a.width * a.height)[0].getBoundingClientRect();
        return {left: c.left, top: c.top, width: c.width, height: c.height}; })()""")


def _both_balls(image) -> bool:
    return _centre(image, FLANGE_HUE) is not None and _centre(image, BASE_HUE) is not None


@pytest.mark.timeout(240)
def test_live_view_in_chromium_shows_the_state_on_the_wire(viewer, browser, ros_context,
                                                           ros_domain, tmp_path):
    """view --live on the test's domain: a state published by the test is drawn at fkine, a
    planned path through its points."""
    rclpy = pytest.importorskip("rclpy")
    from sensor_msgs.msg import JointState

    from arm_model import Robot
    from arm_motion.processes import ros_environment
    from arm_motion.view import default_camera

    robot = Robot.default()
    q = np.radians([40.0, -35.0, 55.0, 25.0, 50.0, -20.0])
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as PathMsg

    from arm_ros import contract
    from arm_ros.qos import writer_qos
    node = rclpy.create_node("live_probe", context=ros_context)
    publisher = node.create_publisher(JointState, contract.JOINT_STATES.name,
                                      writer_qos(contract.JOINT_STATES.qos))
    msg = JointState(name=robot.joint_names, position=list(q))
    msg.header.stamp.sec = 2
    # a planned path away from the arm, latched as the planner publishes it
    ends = np.array([[0.25, 0.45, -0.3], [0.55, 0.45, -0.3]])
    path = PathMsg()
    path.header.frame_id = "base_link"
    for point in ends:
        pose = PoseStamped()
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = map(float, point)
        pose.pose.orientation.w = 1.0
        path.poses.append(pose)
    node.create_publisher(PathMsg, contract.PLANNED_PATH.name,
                          writer_qos(contract.PLANNED_PATH.qos)).publish(path)
    url = viewer("--live", env=ros_environment(ros_domain))
    browser.call("Page.navigate", url=url)
    image = _settled(browser, lambda im: _both_balls(im) and "live: t = 2.000 s" in
                     (browser.evaluate("document.body.innerText") or ""),
                     between=lambda: publisher.publish(msg))
    _save(image, tmp_path / "live.png")
    rect, camera = _canvas(browser), default_camera(robot)
    seen_base, seen_flange = _centre(image, BASE_HUE), _centre(image, FLANGE_HUE)
    base = _project(camera, [0.0, 0.0, 0.0], rect)
    flange = _project(camera, robot.fkine(q)[:3, 3], rect)
    assert np.linalg.norm(seen_base - base) < PIXEL_TOLERANCE, (seen_base, base)
    assert np.linalg.norm(seen_flange - flange) < PIXEL_TOLERANCE, (seen_flange, flange)
    # the planned path is drawn (green) through its points' projections
    ys, xs = np.nonzero(_hue_pixels(image, PATH_HUE))
    for point in (ends[0] * 0.75 + ends[1] * 0.25, ends.mean(axis=0)):
        expected = _project(camera, point, rect)
        nearest = np.min(np.hypot(xs - expected[0], ys - expected[1]))
        assert nearest < PIXEL_TOLERANCE, (point, expected, nearest)
    node.destroy_node()


@pytest.mark.timeout(240)
def test_model_view_in_chromium_draws_fkine_of_the_sliders(viewer, browser, tmp_path):
    """view --robot FILE: the arm at the sliders' joints (all zero at start) where fkine puts it,
    one slider per joint."""
    from arm_model import Robot, config_file
    from arm_motion.view import default_camera

    robot_file = config_file("robot.yaml")
    robot = Robot.from_yaml(robot_file)
    url = viewer("--robot", robot_file)
    browser.call("Page.navigate", url=url)
    image = _settled(browser, lambda im: _both_balls(im) and "forward kinematics" in
                     (browser.evaluate("document.body.innerText") or ""))
    _save(image, tmp_path / "model.png")
    assert browser.evaluate("document.querySelectorAll('[role=slider]').length") == robot.n
    rect, camera = _canvas(browser), default_camera(robot)
    seen_base, seen_flange = _centre(image, BASE_HUE), _centre(image, FLANGE_HUE)
    base = _project(camera, [0.0, 0.0, 0.0], rect)
    flange = _project(camera, robot.fkine(np.zeros(robot.n))[:3, 3], rect)
    assert np.linalg.norm(seen_base - base) < PIXEL_TOLERANCE, (seen_base, base)
    assert np.linalg.norm(seen_flange - flange) < PIXEL_TOLERANCE, (seen_flange, flange)
