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


def resolve_config_path(value: str | Path, default: str | None = None) -> Path:
    """The one rule for every file parameter and option of the suite (robot descriptions,
    scenarios, parameter files): "" = ``config/<default>``; an absolute path as given; a
    relative one against ``config/`` if the file is there, else against the working directory.

    Raises ConfigFileNotFound naming every place looked in (``looked_in``).
    """
    text = str(value)
    if not text:
        if default is None:
            raise FileNotFoundError("expected a file path, got ''")
        return config_file(default)
    path = Path(text).expanduser()
    candidates = [path] if path.is_absolute() else [config_dir() / path, Path.cwd() / path]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise ConfigFileNotFound(text, candidates)


class ConfigFileNotFound(FileNotFoundError):
    """A file parameter names no file; ``looked_in`` lists the paths tried."""

    def __init__(self, value: str, looked_in: list[Path]):
        self.value = value
        self.looked_in = looked_in
        super().__init__(f"{value}: cannot read file: no such file (looked for {self.places})")

    @property
    def places(self) -> str:
        return ", ".join(str(p) for p in self.looked_in)
