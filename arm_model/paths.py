"""Where the shipped configuration lives, in a source tree, a pip install or a colcon install."""
from __future__ import annotations

import sys
from pathlib import Path

_PACKAGE = "arm_motion"


def config_dir() -> Path:
    """The ``config/`` folder: source checkout first, then ``share/arm_motion/config``."""
    here = Path(__file__).resolve()
    candidates = [here.parents[1] / "config"]
    # colcon: install/arm_motion/lib/pythonX/site-packages/arm_model -> install/arm_motion/share
    candidates += [parent / "share" / _PACKAGE / "config" for parent in here.parents]
    candidates.append(Path(sys.prefix) / "share" / _PACKAGE / "config")
    for candidate in candidates:
        if (candidate / "robot.yaml").is_file():
            return candidate
    raise FileNotFoundError(f"arm_motion's config/ folder not found; looked in "
                            f"{[str(c) for c in candidates[:3]]}")


def config_file(*parts: str) -> Path:
    """A file under ``config/``, e.g. ``config_file('scenarios', 'step.yaml')``."""
    return config_dir().joinpath(*parts)
