"""numba's cache keeps a caller's copy of a callee from another file: ``jitcache.track`` must
make a cached caller follow its callee's file (numba/numba#1833)."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CALLER = """from numba import njit
from pkg import callee
from arm_model import jitcache


@njit(cache=True)
def twice():
    return 2.0 * callee.value()


jitcache.track(globals(), callee)
"""


def _callee(value: float) -> str:
    return f"from numba import njit\n\n\n@njit(cache=True)\ndef value():\n    return {value!r}\n"


def _run(root: Path) -> str:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root), str(REPO)]),
               PYTHONDONTWRITEBYTECODE="1")  # so Python itself reads each callee afresh
    env.pop("NUMBA_CACHE_DIR", None)
    done = subprocess.run([sys.executable, "-c", "from pkg import caller; print(caller.twice())"],
                          cwd=root, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


@pytest.mark.slow  # three interpreters, each compiling
def test_a_cached_caller_follows_a_callee_changed_in_another_file(tmp_path):
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "callee.py").write_text(_callee(1.0))
    (package / "caller.py").write_text(CALLER)
    assert _run(tmp_path) == "2.0"
    assert _run(tmp_path) == "2.0"  # from the cache
    assert any(path.suffix == ".nbc" for path in (package / "__pycache__").iterdir())
    (package / "callee.py").write_text(_callee(5.0))  # the caller's file is unchanged
    assert _run(tmp_path) == "10.0"
