"""External inputs of the plant besides the command: a joint disturbance torque and a flange wrench.

Both are pure functions of time (and, for noise, of a seeded generator), sampled once per
control period at the start of the step and held over it, exactly as the command is
(zero-order hold), so a run is reproducible from its configuration alone.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

DISTURBANCE_KINDS = ("none", "step", "sine", "noise")


class InputError(ValueError):
    """A disturbance or wrench setting is invalid; the message names the field and expectation."""


def _vector(value, name: str, length: int) -> np.ndarray:
    array = np.asarray(value, dtype=float).reshape(-1)
    if array.shape != (length,):
        raise InputError(f"{name}: expected {length} values, got {array.size}")
    if not np.all(np.isfinite(array)):
        raise InputError(f"{name}: expected finite values, got {array.tolist()}")
    return array


def _time(value, name: str) -> float:
    value = float(value)
    if not math.isfinite(value) or value < 0.0:
        raise InputError(f"{name}: expected a finite time >= 0 s, got {value!r}")
    return value


@dataclass(eq=False)
class Disturbance:
    """Joint disturbance torque d(t), (n,) N m, added to the command.

    kind: ``none``; ``step`` (d = magnitude for t >= start); ``sine``
    (d = magnitude sin(2 pi frequency (t - start)) for t >= start); ``noise``
    (d ~ N(0, magnitude^2) per joint, drawn once per call for t >= start from a
    generator seeded with ``seed``: one draw per control step).
    """

    kind: str = "none"
    magnitude: np.ndarray | None = None
    start: float = 0.0
    frequency: float = 0.0
    seed: int = 0
    n: int = 6
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self):
        if self.kind not in DISTURBANCE_KINDS:
            raise InputError(f"disturbance_type: expected one of {list(DISTURBANCE_KINDS)}, "
                             f"got {self.kind!r}")
        if self.magnitude is None or len(np.atleast_1d(self.magnitude)) == 0:
            self.magnitude = np.zeros(self.n)
        self.magnitude = _vector(self.magnitude, "disturbance_magnitude", self.n)
        self.start = _time(self.start, "disturbance_start")
        self.frequency = float(self.frequency)
        if not math.isfinite(self.frequency) or self.frequency < 0.0:
            raise InputError(f"disturbance_frequency: expected a finite frequency >= 0 Hz, "
                             f"got {self.frequency!r}")
        if self.kind == "sine" and self.frequency == 0.0:
            raise InputError("disturbance_frequency: expected a frequency > 0 Hz for a sine "
                             "disturbance, got 0.0")
        if self.kind == "noise" and np.any(self.magnitude < 0.0):
            raise InputError("disturbance_magnitude: expected standard deviations >= 0 N m for "
                             f"noise, got {self.magnitude.tolist()}")
        self._rng = np.random.default_rng(int(self.seed))
        self._zero = np.zeros(self.n)

    def torque(self, t: float) -> np.ndarray:
        """d(t), (n,) N m. For ``noise`` each call advances the generator (call once per step)."""
        if self.kind == "none" or t < self.start:
            return self._zero
        if self.kind == "step":
            return self.magnitude
        if self.kind == "sine":
            return self.magnitude * math.sin(2.0 * math.pi * self.frequency * (t - self.start))
        return self.magnitude * self._rng.standard_normal(self.n)

    def torques(self, times, advance: bool = True) -> np.ndarray:
        """d(t) at each of ``times`` (K,) s, taken in order: (K, n) N m, the values K calls of
        ``torque`` return, and for ``noise`` the same draws (the generator advances alike, or,
        with ``advance=False``, a copy of it does and this one stays where it is)."""
        times = np.asarray(times, dtype=float)
        out = np.zeros((times.size, self.n))
        if self.kind == "none":
            return out
        on = times >= self.start
        if self.kind == "step":
            out[on] = self.magnitude
        elif self.kind == "sine":
            phase = [math.sin(2.0 * math.pi * self.frequency * (t - self.start))
                     for t in times[on]]  # math.sin, as torque(): numpy's sin may differ by 1 ulp
            out[on] = self.magnitude * np.asarray(phase)[:, None]
        else:
            rng = self._rng if advance else copy.deepcopy(self._rng)
            out[on] = self.magnitude * rng.standard_normal((int(on.sum()), self.n))
        return out


@dataclass(eq=False)
class FlangeWrench:
    """Wrench F_e, (6,) [N, N m], base frame, exerted by the flange on the environment (paper
    eq. 30), active for start <= t < stop (stop 0 = never stops).

    A payload of mass m hanging at the flange origin is F_e = [0, 0, m g, 0, 0, 0] with
    g = 9.81 m/s^2: the flange pushes it up, so the joints feel J^T F_e as a load.
    """

    wrench: np.ndarray | None = None
    start: float = 0.0
    stop: float = 0.0

    def __post_init__(self):
        if self.wrench is None or len(np.atleast_1d(self.wrench)) == 0:
            self.wrench = np.zeros(6)
        self.wrench = _vector(self.wrench, "wrench", 6)
        self.start = _time(self.start, "wrench_start")
        self.stop = _time(self.stop, "wrench_stop")
        if self.stop and self.stop <= self.start:
            raise InputError(f"wrench_stop: expected 0 (never) or a time after wrench_start = "
                             f"{self.start} s, got {self.stop}")
        self._zero = np.zeros(6)

    @property
    def active(self) -> bool:
        return bool(np.any(self.wrench != 0.0))

    def at(self, t: float) -> np.ndarray:
        """F_e(t), (6,) N, N m, base frame."""
        if t < self.start or (self.stop and t >= self.stop):
            return self._zero
        return self.wrench
