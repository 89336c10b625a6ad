"""`colcon build` produces the layout `ros2 run arm_motion <exe>` and `ros2 launch` read."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
EXECUTABLES = ("simulator", "controller", "planner", "recorder", "arm-motion")


@pytest.mark.timeout(180)
def test_colcon_build_installs_the_ament_layout(tmp_path):
    colcon = Path(sys.executable).parent / "colcon"
    if not colcon.is_file():
        colcon = shutil.which("colcon")
    assert colcon, "colcon is a test dependency (colcon-common-extensions)"
    source = tmp_path / "src" / "arm_motion"
    shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(
        ".venv", ".git", "runs", "build", "install", "log", "__pycache__", "*.egg-info"))
    result = subprocess.run([str(colcon), "build", "--base-paths", str(tmp_path / "src"),
                             "--build-base", str(tmp_path / "build"),
                             "--install-base", str(tmp_path / "install")],
                            cwd=tmp_path, capture_output=True, text=True, timeout=170)
    assert result.returncode == 0, result.stdout + result.stderr
    prefix = tmp_path / "install" / "arm_motion"
    for exe in EXECUTABLES:
        assert os.access(prefix / "lib" / "arm_motion" / exe, os.X_OK), exe
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "arm_motion").is_file()
    share = prefix / "share" / "arm_motion"
    for relative in ("package.xml", "config/robot.yaml", "config/gains.yaml", "config/fastdds.xml",
                     "config/scenarios/step.yaml", "config/scenarios/pick_place.yaml",
                     "launch/arm.launch.py"):
        assert (share / relative).is_file(), relative
    # the installed code finds its config in share/arm_motion, not in the source tree
    site = next(prefix.glob("lib/python3*/site-packages"))
    env = dict(os.environ, PYTHONPATH=str(site))
    probe = subprocess.run([sys.executable, "-c", "import arm_model; print(arm_model.config_dir())"],
                           env=env, capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert probe.stdout.strip() == str(share / "config"), probe.stderr
