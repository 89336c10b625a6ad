"""The simulator's stepping policy, ROS-free: what one control period does with the command that
answered the current state, or with none when it did not come in time.

The simulator node (commands over DDS) and the in-process runner (``arm_loop.run``,
commands from a function call) both step through ``SteppingPolicy.step``, so a lockstep run
over DDS equals the in-process one by construction: the transports only move arrays.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from arm_sim.plant import Plant, PlantDivergence

from arm_control.laws import MODES  # noqa: F401 - the loop modes, defined once
TIMEOUT_POLICIES = ("hold", "zero")
DIVERGENCE_POLICIES = ("exit", "freeze")


@dataclass
class StepOutcome:
    """One period: tau (n,) N m applied over it (the plant's last torque when it diverged);
    divergence: the PlantDivergence that stopped it, else None (the state is then unchanged);
    timeout_started / resumed: the first period of a run of missing answers, and the first
    answered one after it (each worth one log line); saturated: the command was clipped at an
    effort limit."""

    tau: np.ndarray
    divergence: PlantDivergence | None = None
    timeout_started: bool = False
    resumed: bool = False
    saturated: bool = False


class SteppingPolicy:
    """Answer matching's other half: which torque each period gets, and the plant's step.

    plant: the ``Plant`` to step. on_timeout: ``hold`` (keep the last command) or ``zero``
    when a period has no answer. command_delay: 0 (the answer to state k acts over period k,
    lockstep) or 1 (over period k + 1, with zero torque over period 0, as the realtime mode on
    an idle machine). Counts the periods without an answer (``timeouts``).
    """

    def __init__(self, plant: Plant, on_timeout: str = "hold", command_delay: int = 0):
        if on_timeout not in TIMEOUT_POLICIES:
            raise ValueError(f"on_command_timeout: expected one of {list(TIMEOUT_POLICIES)}, "
                             f"got {on_timeout!r}")
        if command_delay not in (0, 1):
            raise ValueError(f"command_delay: expected 0 or 1, got {command_delay!r}")
        self.plant = plant
        self.on_timeout = on_timeout
        self.command_delay = command_delay
        n = plant.robot.n
        self.command = np.zeros(n)   # the command in force, N m
        self._pending = np.zeros(n)  # with a delay: the command that acts next period
        self.timeouts = 0
        self.timed_out = False

    def step(self, answer: np.ndarray | None) -> StepOutcome:
        """One period from the plant's current state. answer: (n,) N m, the finite command
        that answered this state, or None when none came in time."""
        resumed = started = False
        if answer is None:
            self.timeouts += 1
            started = not self.timed_out
            self.timed_out = True
            if self.on_timeout == "zero":
                self.command[:] = 0.0
        else:
            resumed = self.timed_out
            self.timed_out = False
            self.command[:] = answer
        if self.command_delay:
            applied, self._pending = self._pending, self.command.copy()
        else:
            applied = self.command
        saturated = self.plant.saturates(applied)
        try:
            tau = self.plant.step(applied)
        except PlantDivergence as error:
            return StepOutcome(self.plant.last_tau, error, started, resumed, saturated)
        return StepOutcome(tau, None, started, resumed, saturated)


class LatencyRecord:
    """Latencies (s in, us out) counted in 1 us bins up to ``limit_us``, with the exact maximum.

    Fixed memory: a realtime run of any length at 1 kHz must not grow the process (a list of
    floats grows by ~32 MB an hour). Percentiles are exact to the bin: the upper edge of the
    bin that holds the rank, never above the maximum.
    """

    def __init__(self, limit_us: int = 100_000):
        self.limit = int(limit_us)
        self.clear()

    def clear(self) -> None:
        self.counts = np.zeros(self.limit + 1, dtype=np.int64)  # pages touched only when used
        self.count = 0
        self.max_us = 0.0

    def add(self, seconds: float) -> None:
        us = seconds * 1e6
        if us > self.max_us:
            self.max_us = us
        i = int(us)
        self.counts[i if i < self.limit else self.limit] += 1
        self.count += 1

    def percentile(self, p: float) -> float:
        """The p-th percentile (0 < p <= 100) in us; nan when nothing was recorded."""
        if not self.count:
            return float("nan")
        if p >= 100.0:
            return self.max_us
        rank = max(1, math.ceil(p / 100.0 * self.count))
        i = int(np.searchsorted(np.cumsum(self.counts), rank))
        return min(float(i + 1), self.max_us)


class RunStats:
    """What the simulator counts over a run, and what it says about it (ROS-free).

    mode: lockstep | realtime; rate_hz: the loop's rate. Realtime periods are counted by
    ``period``: an overrun is a period the loop woke more than one period late (then not
    caught up), a late command one that had not answered its state by the next period; a
    warning is due when, over a window of ``window_s`` wall s, either passed ``share`` of the
    window's periods. Latencies (state publish -> answer) are kept in a LatencyRecord.
    """

    def __init__(self, mode: str, rate_hz: float, window_s: float = 2.0, share: float = 0.01):
        self.mode = mode
        self.rate_hz = rate_hz
        self.period_s = 1.0 / rate_hz
        self.window_s = window_s
        self.share = share
        self.late = self.overruns = self.rejected = self.saturated = 0
        self.latencies = LatencyRecord() if mode == "realtime" else None
        self._window = (0.0, 0, 0)  # (start, overruns, late) of the current window

    def start_clock(self, now: float) -> float:
        """The first tick (perf_counter s): latencies and the window start here."""
        if self.latencies is not None:
            self.latencies.clear()
        self._window = (now, self.overruns, self.late)
        return now

    def period(self, now: float, tick: float, answered: bool) -> tuple[float, str | None]:
        """Count one realtime period that was due at ``tick`` and began at ``now``; returns
        the next reference tick (``now`` after an overrun: no catching up) and a warning when
        the window that just closed fell behind."""
        if now - tick > self.period_s:
            self.overruns += 1
            tick = now
        if not answered:
            self.late += 1
        warning = None
        start, overruns, late = self._window
        if now - start >= self.window_s:
            periods = (now - start) * self.rate_hz
            lost, slow = self.overruns - overruns, self.late - late
            if max(lost, slow) > self.share * periods:
                warning = (f"realtime loop behind its {self.rate_hz:g} Hz: in the last "
                           f"{now - start:.1f} s, {lost} periods overran (> 1 period late) and "
                           f"{slow} commands came after their period")
            self._window = (now, self.overruns, self.late)
        return tick, warning

    def summary(self, steps: int, wall_s: float, stale: int) -> str:
        """One line for the end of a realtime run: what the stats file holds."""
        rate = steps / wall_s if wall_s > 0 else 0.0
        text = (f"realtime summary: {steps} steps in {wall_s:.3f} s wall ({rate:.0f} Hz achieved "
                f"of {self.rate_hz:g} Hz); {self.overruns} overruns, {self.late} late commands, "
                f"{stale} stale periods, {self.rejected} rejected")
        lat = self.latencies
        if lat is not None and lat.count:
            text += (f"; latency state -> command p50 {lat.percentile(50):.0f} us, p99 "
                     f"{lat.percentile(99):.0f} us, max {lat.percentile(100):.0f} us")
        return text

    def as_dict(self, steps: int, timeouts: int, **extra) -> dict:
        """The stats file's content: ``timeouts`` are lockstep's unanswered steps, or
        realtime's stale periods."""
        lockstep = self.mode == "lockstep"
        answers = self.latencies.count if self.latencies is not None else 0
        out = {"mode": self.mode, "steps": steps, **extra,
               "timeouts": timeouts if lockstep else 0, "late": self.late,
               "overruns": self.overruns, "stale": 0 if lockstep else timeouts,
               "rejected": self.rejected, "saturated": self.saturated, "answers": answers}
        if answers:
            out.update({f"latency_{k}_us": self.latencies.percentile(p)
                        for k, p in (("p50", 50), ("p99", 99), ("max", 100))})
        return out
