"""Robot description: immutable dataclasses, YAML loading and validation.

The description is the constant half of Pinocchio's Model/Data split: it is
built once, never mutated, and every algorithm receives it explicitly.

Conventions (REP 103): SI units, radians. Standard (distal) DH, paper eq. (1):
``T(i-1, i) = Rz(q_i + offset) Tz(d) Tx(a) Rx(alpha)``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from arm_model.errors import DescriptionError
from arm_model.yamlcheck import TOP_LEVEL, Reader


@dataclass(frozen=True)
class DH:
    """Standard DH parameters of one joint: a, d in m; alpha, offset in rad."""

    a: float
    alpha: float
    d: float
    offset: float = 0.0


@dataclass(frozen=True)
class Link:
    """Rigid link i.

    mass: kg. com: (3,) m, centre of mass in DH frame i.
    inertia: (3, 3) kg m^2 about the centre of mass, frame-i axes.
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class Motor:
    """Motor driving joint i, mounted on link i-1 at the origin of DH frame i-1.

    mass: kg, moves with link i-1 (ignored for joint 1: it sits on the base).
    rotor_inertia: kg m^2 about the rotor axis z(i-1).
    gear_ratio: rotor speed relative to link i-1 divided by qd_i.
    """

    mass: float = 0.0
    rotor_inertia: float = 0.0
    gear_ratio: float = 1.0


@dataclass(frozen=True)
class Friction:
    """Joint friction: viscous in N m s/rad, Coulomb in N m."""

    viscous: float = 0.0
    coulomb: float = 0.0


@dataclass(frozen=True)
class Limits:
    """Joint limits: position (lower, upper) rad, velocity rad/s, effort N m.

    ``None`` means unlimited.
    """

    position: tuple[float, float] | None = None
    velocity: float | None = None
    effort: float | None = None


@dataclass(frozen=True)
class Joint:
    name: str
    dh: DH
    link: Link
    motor: Motor
    friction: Friction
    limits: Limits


# ----------------------------------------------------------------------------
# Loading and validation. Every error names the file, the key path and what
# was expected, so a user's mistake is one clear line.


def _inertia_tensor(reader: Reader, value: Any, path: str) -> np.ndarray:
    ixx, iyy, izz, ixy, ixz, iyz = reader.vector(value, path, 6)
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    principal = np.linalg.eigvalsh(tensor)
    scale = max(1.0, float(np.abs(principal).max()))
    tol = 1e-12 * scale
    if principal.min() < -tol:
        reader.fail(path, "a positive semi-definite inertia [Ixx, Iyy, Izz, Ixy, Ixz, Iyz]",
                    list(value))
    total = principal.sum()
    if any(p > total - p + tol for p in principal):
        reader.fail(path, "principal moments obeying the triangle inequality "
                    "(each at most the sum of the other two)", list(value))
    return tensor


def _joint(reader: Reader, value: Any, index: int) -> Joint:
    path = f"joints[{index}]"
    raw = reader.mapping(value, path, {"name", "dh", "link"}, {"motor", "friction", "limits"})
    name = raw["name"]
    if not isinstance(name, str) or not name:
        reader.fail(f"{path}.name", "a non-empty string", name)
    path = f"{path} ({name})"

    dh = reader.mapping(raw["dh"], f"{path}.dh", {"a", "alpha", "d"}, {"offset"})
    dh_spec = DH(*(reader.number(dh.get(k, 0.0), f"{path}.dh.{k}")
                   for k in ("a", "alpha", "d", "offset")))

    link = reader.mapping(raw["link"], f"{path}.link", {"mass", "com", "inertia"}, set())
    link_spec = Link(
        mass=reader.number(link["mass"], f"{path}.link.mass", minimum=0.0),
        com=reader.vector(link["com"], f"{path}.link.com", 3),
        inertia=_inertia_tensor(reader, link["inertia"], f"{path}.link.inertia"),
    )

    motor = reader.mapping(raw.get("motor", {}), f"{path}.motor", set(),
                           {"mass", "rotor_inertia", "gear_ratio"})
    motor_spec = Motor(
        mass=reader.number(motor.get("mass", 0.0), f"{path}.motor.mass", minimum=0.0),
        rotor_inertia=reader.number(motor.get("rotor_inertia", 0.0),
                                    f"{path}.motor.rotor_inertia", minimum=0.0),
        gear_ratio=reader.number(motor.get("gear_ratio", 1.0), f"{path}.motor.gear_ratio",
                                 positive=True),
    )

    friction = reader.mapping(raw.get("friction", {}), f"{path}.friction", set(),
                              {"viscous", "coulomb"})
    friction_spec = Friction(*(reader.number(friction.get(k, 0.0), f"{path}.friction.{k}",
                                             minimum=0.0) for k in ("viscous", "coulomb")))

    limits = reader.mapping(raw.get("limits", {}), f"{path}.limits", set(),
                            {"position", "velocity", "effort"})
    position = limits.get("position")
    if position is not None:
        lower, upper = reader.vector(position, f"{path}.limits.position", 2)
        if not lower < upper:
            reader.fail(f"{path}.limits.position", "[lower, upper] with lower < upper", position)
        position = (float(lower), float(upper))
    limits_spec = Limits(
        position=position,
        velocity=reader.optional_positive(limits.get("velocity"), f"{path}.limits.velocity"),
        effort=reader.optional_positive(limits.get("effort"), f"{path}.limits.effort"),
    )
    return Joint(name, dh_spec, link_spec, motor_spec, friction_spec, limits_spec)


def parse_description(data: Any, source: str = "<robot description>") -> tuple[str, np.ndarray,
                                                                                tuple[Joint, ...]]:
    """Validate a parsed YAML document; return (name, gravity (3,) m/s^2 base frame, joints)."""
    reader = Reader(source, DescriptionError)
    raw = reader.mapping(data, TOP_LEVEL, {"name", "joints"}, {"gravity"})
    name = raw["name"]
    if not isinstance(name, str) or not name:
        reader.fail("name", "a non-empty string", name)
    gravity = reader.vector(raw.get("gravity", [0.0, 0.0, -9.81]), "gravity", 3)
    joints = raw["joints"]
    if not isinstance(joints, list) or not joints:
        reader.fail("joints", "a non-empty list of joints", joints)
    specs = tuple(_joint(reader, j, k) for k, j in enumerate(joints))
    names = [j.name for j in specs]
    duplicated = sorted({n for n in names if names.count(n) > 1})
    if duplicated:
        reader.fail("joints", "unique joint names", f"duplicated name {duplicated[0]!r}",
                    show_got=True)
    return name, gravity, specs


def read_yaml(path: str | Path) -> Any:
    """Read a YAML file, turning I/O and syntax errors into DescriptionError."""
    return read_yaml_text(path)[1]


def read_yaml_text(path: str | Path) -> tuple[str, Any]:
    """(the text, the data) of a YAML file; DescriptionError naming the file on an I/O or
    syntax error. The one YAML reader of the suite."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise DescriptionError(f"{path}: cannot read file ({exc.strerror})") from None
    try:
        return text, yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise DescriptionError(f"{path}: not valid YAML ({exc})".replace("\n", " ")) from None
