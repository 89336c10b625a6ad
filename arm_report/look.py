"""How the arm is shown, the same in the browser viewer (``arm-motion view``) and in a run's
arm.gif: the landmarks' colours and sizes and the starting camera."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from arm_model import Robot

# Colours (RGB 0..255). The base and flange balls are the picture's landmarks: the browser
# test finds them by colour, so keep them apart from the links' orange and the axes' colours.
BASE_COLOUR = (0, 200, 220)       # cyan ball at base_link's origin
FLANGE_COLOUR = (220, 0, 220)     # magenta ball at tool0's origin
PLANNED_COLOUR = (40, 160, 60)
TRACE_COLOUR = (30, 90, 220)
AXIS_COLOUR = (60, 60, 60)
BASE_BALL_M = 0.07
FLANGE_BALL_M = 0.05


@dataclass(frozen=True)
class Camera:
    """Where the page's camera starts: position and look_at (3,) m, base frame, +z up;
    fov: vertical field of view, rad (as three.js and viser take it)."""

    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    fov: float = math.radians(50.0)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)


def default_camera(robot: Robot) -> Camera:
    """A three-quarter view of the whole workspace: from the (+x, -y, +z) side, looking at the
    base, far enough back for the arm at full reach."""
    target = (0.0, 0.0, 0.0)
    distance = 1.9 * reach(robot)
    direction = np.array([1.0, -1.2, 0.55])
    direction /= np.linalg.norm(direction)
    position = tuple(float(x) for x in np.array(target) + distance * direction)
    return Camera(position=position, look_at=target)


def reach(robot: Robot) -> float:
    """An upper bound of the flange's distance from the base origin, m."""
    return float(np.sum(np.abs(robot.dh[:, 0])) + np.sum(np.abs(robot.dh[:, 2])))
