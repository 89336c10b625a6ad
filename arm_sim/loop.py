"""The simulator's loop policy, ROS-free: what one control period does with the command that
answered the current state, or with none when it did not come in time, and with a step the
plant refuses (``SteppingPolicy``), and when each period begins and which command it gets (the pacers: ``LockstepPacer``,
``RealtimePacer``), with what is counted (``RunStats``) and said about it.

The simulator node (commands over DDS) and the in-process runner (``arm_loop.run``,
commands from a function call) both step through ``SteppingPolicy.step``, so a lockstep run
over DDS equals the in-process one by construction: the transports only move arrays. The
node hands every publish, every valid command and the wall clock to its mode's pacer and
only spins, steps, publishes and logs what the pacer says; the pacers take times as
arguments, so a test drives them with a fake clock.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from arm_sim.plant import Plant, PlantDivergence

from arm_control.laws import MODES  # noqa: F401 - the loop modes, defined once
TIMEOUT_POLICIES = ("hold", "zero")
DIVERGENCE_POLICIES = ("freeze", "exit")


@dataclass
class StepOutcome:
    """One period: tau (n,) N m applied over it (zero over a frozen period; the refused
    torque when the run ends there, ``on_divergence: exit``); divergence: the PlantDivergence
    that refused the period's step, else None; frozen: the plant was stopped where it was
    instead (``on_divergence: freeze``; with ``exit`` the run ends there); saturated: the
    command was clipped at an effort limit; events: (level, text) lines to log, as a pacer's
    ``Period`` has them."""

    tau: np.ndarray
    divergence: PlantDivergence | None = None
    saturated: bool = False
    frozen: bool = False
    events: tuple = ()


SAY_FREEZE_EVERY = 1.0  # s of sim time: a refusal is said at most this often


class SteppingPolicy:
    """Answer matching's other half: which torque each period gets, the plant's step, and what
    a step that would diverge does.

    plant: the ``Plant`` to step. on_timeout: ``hold`` (keep the last command) or ``zero``
    when a period has no answer. command_delay: 0 (the answer to state k acts over period k,
    lockstep) or 1 (over period k + 1, with zero torque over period 0, as the realtime mode on
    an idle machine). on_divergence: what a period whose step the plant refuses (its end state
    not finite, or a joint beyond its divergence bound: ``PlantDivergence``) does: ``freeze``
    stops the arm where it is (``Plant.freeze``: the joints at rest, nothing applied, sim time
    goes on), as a drive's overspeed trip with its brakes would, and the next period steps
    from rest with the command then in force; ``exit`` ends the run there. Counts the periods
    without an answer (``timeouts``) and the frozen ones (``frozen``); ``divergence`` is the
    first refusal. Says the refusals (at most once a second of sim time, with their count),
    when the plant moves again after more than one frozen period, and each end stop a joint
    hits, once.
    """

    def __init__(self, plant: Plant, on_timeout: str = "hold", command_delay: int = 0,
                 on_divergence: str = "freeze"):
        if on_timeout not in TIMEOUT_POLICIES:
            raise ValueError(f"on_command_timeout: expected one of {list(TIMEOUT_POLICIES)}, "
                             f"got {on_timeout!r}")
        if command_delay not in (0, 1):
            raise ValueError(f"command_delay: expected 0 or 1, got {command_delay!r}")
        if on_divergence not in DIVERGENCE_POLICIES:
            raise ValueError(f"on_divergence: expected one of {list(DIVERGENCE_POLICIES)}, "
                             f"got {on_divergence!r}")
        self.plant = plant
        self.on_timeout = on_timeout
        self.command_delay = command_delay
        self.on_divergence = on_divergence
        n = plant.robot.n
        self.command = np.zeros(n)   # the command in force, N m
        self._pending = np.zeros(n)  # with a delay: the command that acts next period
        self.timeouts = 0
        self.frozen = 0              # refused periods
        self.divergence: PlantDivergence | None = None
        self._run = 0                # consecutive frozen periods until now
        self._said_at = -math.inf    # sim time a refusal was last said, s
        self._said_stops: set = set()  # (joint, side) said

    def step(self, answer: np.ndarray | None) -> StepOutcome:
        """One period from the plant's current state. answer: (n,) N m, the finite command
        that answered this state, or None when none came in time."""
        if answer is None:
            self.timeouts += 1
            if self.on_timeout == "zero":
                self.command[:] = 0.0
        else:
            self.command[:] = answer
        if self.command_delay:
            applied, self._pending = self._pending, self.command.copy()
        else:
            applied = self.command
        saturated = self.plant.saturates(applied)
        return self._guarded(lambda: self.plant.step(applied), saturated)

    def step_continuous(self, law) -> StepOutcome:
        """One period with the law re-evaluated at every RK4 stage (``Plant.step_continuous``),
        the in-process loop's ``continuous`` hold; a refused step as in ``step``."""
        return self._guarded(lambda: self.plant.step_continuous(law), False)

    def _guarded(self, step, saturated: bool) -> StepOutcome:
        plant = self.plant
        t = plant.t
        try:
            tau = step()
        except PlantDivergence as error:
            if self.divergence is None:
                self.divergence = error
            if self.on_divergence == "exit":
                return StepOutcome(plant.last_tau, error, saturated,
                                   events=(("error", f"{error}; on_divergence = exit: the plant "
                                                     f"is stopped"),))
            plant.freeze()
            self.frozen += 1
            self._run += 1
            events = ()
            if t - self._said_at >= SAY_FREEZE_EVERY:
                self._said_at = t
                events = (("error", f"{error}; on_divergence = freeze: the step is refused and "
                                    f"the arm stopped where it is, at rest; the next period "
                                    f"steps from there ({self.frozen} refused periods so far, "
                                    f"said at most once a second)"),)
            return StepOutcome(plant.last_tau, error, saturated, True, events)
        events = ()
        if self._run > 1:
            events = (("info", f"plant moves again at t = {t:.6f} s after {self._run} frozen "
                               f"periods"),)
        self._run = 0
        if plant.stops.any():
            events += self._stop_events(plant.t)
        return StepOutcome(tau, None, saturated, False, events)

    def _stop_events(self, t: float) -> tuple:
        """Each end stop a joint is at after the step that ended at t s, said once per run."""
        plant = self.plant
        out = []
        for i in np.flatnonzero(plant.stops):
            side = "upper" if plant.stops[i] > 0 else "lower"
            if (i, side) in self._said_stops:
                continue
            self._said_stops.add((i, side))
            limit = plant.position_upper[i] if side == "upper" else plant.position_lower[i]
            out.append(("warning", f"{plant.robot.joint_names[i]} hit its {side} end stop at "
                                   f"{limit:g} rad at t = {t:.6f} s: it is stopped there "
                                   f"(inelastic; said once per joint and stop)"))
        return tuple(out)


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

    mode: lockstep | realtime; rate_hz: the loop's rate. The pacers count into it, one count
    per period: ``late`` (realtime: a command came, but after its period), ``stale`` (realtime:
    the newest command was older than command_timeout), ``no_command`` (no command had come
    yet: no controller, or one that never answers), ``timeouts`` (lockstep: a matched
    controller did not answer in time); and ``overruns`` (realtime: the loop woke more than a
    period late). ``commands`` counts the valid commands received, ``rejected`` the invalid
    ones, ``saturated`` the periods with a clipped command. Realtime latencies (state publish
    -> its answer) are kept in a LatencyRecord. A falling-behind warning is due when, over a
    window of ``window_s`` wall s, overruns or late commands passed ``share`` of its periods.
    """

    def __init__(self, mode: str, rate_hz: float, window_s: float = 2.0, share: float = 0.01):
        self.mode = mode
        self.rate_hz = rate_hz
        self.period_s = 1.0 / rate_hz
        self.window_s = window_s
        self.share = share
        self.late = self.overruns = self.stale = self.no_command = self.timeouts = 0
        self.commands = self.rejected = self.saturated = 0
        self.latencies = LatencyRecord() if mode == "realtime" else None
        self._window = (0.0, 0, 0)  # (start, overruns, late) of the current window

    def start_clock(self, now: float) -> None:
        """The realtime clock starts at ``now`` (s): latencies and the window start here."""
        if self.latencies is not None:
            self.latencies.clear()
        self._window = (now, self.overruns, self.late)

    def behind(self, now: float) -> str | None:
        """The warning due at ``now`` (s) when the window that just closed fell behind."""
        start, overruns, late = self._window
        if now - start < self.window_s:
            return None
        self._window = (now, self.overruns, self.late)
        periods = (now - start) * self.rate_hz
        lost, slow = self.overruns - overruns, self.late - late
        if max(lost, slow) <= self.share * periods:
            return None
        return (f"realtime loop behind its {self.rate_hz:g} Hz: in the last {now - start:.1f} s, "
                f"{lost} periods overran (> 1 period late) and {slow} commands came after their "
                f"period")

    def summary(self, steps: int, wall_s: float, controller: bool | None = None) -> str:
        """One line for the end of a realtime run: what the stats file holds. controller:
        whether a controller is matched now (said when no command came at all)."""
        rate = steps / wall_s if wall_s > 0 else 0.0
        text = (f"realtime summary: {steps} steps in {wall_s:.3f} s wall ({rate:.0f} Hz achieved "
                f"of {self.rate_hz:g} Hz); {self.overruns} overruns, {self.late} late commands, "
                f"{self.stale} stale periods, {self.no_command} periods before any command, "
                f"{self.rejected} rejected")
        if not self.commands:
            text += "; no command came at all" + {
                None: "", False: " (no controller is matched)",
                True: " (a controller is matched but sent none)"}[controller]
        lat = self.latencies
        if lat is not None and lat.count:
            text += (f"; latency state -> command p50 {lat.percentile(50):.0f} us, p99 "
                     f"{lat.percentile(99):.0f} us, max {lat.percentile(100):.0f} us")
        return text

    def as_dict(self, steps: int, **extra) -> dict:
        """The stats file's content."""
        answers = self.latencies.count if self.latencies is not None else 0
        out = {"mode": self.mode, "steps": steps, **extra, "timeouts": self.timeouts,
               "late": self.late, "overruns": self.overruns, "stale": self.stale,
               "no_command": self.no_command, "rejected": self.rejected,
               "saturated": self.saturated, "commands": self.commands, "answers": answers}
        if answers:
            out.update({f"latency_{k}_us": self.latencies.percentile(p)
                        for k, p in (("p50", 50), ("p99", 99), ("max", 100))})
        return out


class Ticker:
    """Periods of the wall clock at rate_hz (times in s of one monotonic clock).

    Period k + 1 is due one period after period k was due. A period that begins more than a
    period after it was due is an overrun, and the next one is then due a period after it
    began: a loop that fell behind does not rush through a burst of catch-up periods.
    """

    def __init__(self, rate_hz: float):
        self.period_s = 1.0 / rate_hz
        self.due = math.inf  # when the next period is due; never before ``start``

    def start(self, now: float) -> None:
        """The clock starts at ``now``: the first period is due one period later."""
        self.due = now + self.period_s

    def begin(self, now: float) -> bool:
        """The due period begins at ``now`` (>= due); True when that is an overrun."""
        overran = now - self.due > self.period_s
        self.due = (now if overran else self.due) + self.period_s
        return overran


@dataclass(frozen=True)
class Period:
    """A pacer's word on one period: ``command`` True = step with the newest command, False =
    without one (``on_command_timeout`` applies); ``stop``: end the run now with exit 1
    (``stop_on_command_timeout``), without stepping; ``events``: (level, text) lines to log,
    level ``info``, ``warning`` or ``error``."""

    command: bool
    stop: bool = False
    events: tuple = ()


_WITH_COMMAND, _WITHOUT_COMMAND = Period(True), Period(False)
_STOPPING = ("error", "stopping: stop_on_command_timeout is set")


class LockstepPacer:
    """lockstep's waits, ROS-free: how long each state waits for its answer, what a period
    without one gets, and what is said (once per episode).

    While a controller is matched, each state waits for the command that answers it: up to
    startup_timeout s for the first state after the controller is matched (its start may
    load a trajectory or compile), command_timeout s after. A state not answered in time is
    a timeout: stepped without a command (on_command_timeout), said once per run of
    timeouts, and the end of the run (exit 1) with stop_on_timeout.

    While no controller has ever been matched (a lone simulator) nobody can answer, so no
    state waits for one: each period is stepped without a command as it falls due on the
    wall clock at rate_hz (sim time keeps to wall time), said once, counted as a period
    without a command, until a controller is matched. Waiting command_timeout for each step
    instead would run 500 times slower than real time (0.5 s a step at 1 kHz). A controller
    that goes away later is waited for, command_timeout per step, so that a restarted one
    takes the run over at the very state it stopped at.

    Times are s of one monotonic wall clock; the caller publishes, calls ``prepare``, waits
    until ``due`` or ``ready``, then calls ``period`` (see the simulator node).
    """

    def __init__(self, stats: RunStats, startup_timeout: float, command_timeout: float,
                 on_timeout: str = "hold", stop_on_timeout: bool = False):
        self.stats = stats
        self.startup_timeout = startup_timeout
        self.command_timeout = command_timeout
        self.on_timeout = on_timeout
        self.stop_on_timeout = stop_on_timeout
        self.ticker = Ticker(stats.rate_hz)
        self.lone: bool | None = None  # no controller ever matched (None: not looked yet)
        self.answered = False          # a command came since the last state was published
        self.first_answer = True       # the next answer is the first of this controller
        self.timed_out = False         # in a run of timeouts
        self.said_lone = False
        self.wait_s = startup_timeout  # the current state's wait for its answer
        self.due = math.inf
        self.since = 0.0

    def start(self, now: float) -> None:
        """The initial state is first published at ``now``: a lone simulator's wait counts
        from here."""
        self.since = now

    def published(self, at: float) -> None:
        self.answered = False

    def command(self, at: float) -> None:
        """A valid command came at ``at``: the answer to the last state published."""
        self.answered = True
        self.stats.commands += 1

    @property
    def ready(self) -> bool:
        """The state's wait is over before ``due``: its answer came."""
        return self.answered and not self.lone

    def prepare(self, now: float, t: float, controller_matched: Callable[[], bool]) -> tuple:
        """Set ``due`` for the state at sim time t (s), just published at ``now``;
        ``controller_matched()`` is asked only while no controller has been. Returns events."""
        events = ()
        if self.lone is not False:
            matched = controller_matched()
            if matched and self.lone:
                events = (("info", f"a controller is matched at t = {t:.6f} s: lockstep from "
                                   f"this state on, waiting up to startup_timeout = "
                                   f"{self.startup_timeout:g} s for its first answer"),)
            elif not matched and self.lone is None:
                self.ticker.start(now)
            self.lone = not matched
        if self.lone:
            self.due = self.ticker.due
        else:
            self.wait_s = self.startup_timeout if self.first_answer else self.command_timeout
            self.due = now + self.wait_s
        return events

    def period(self, now: float, t: float) -> Period:
        """The period of the state at sim time t (s) begins at ``now``: with its answer or
        without (a timeout, or no controller to wait for)."""
        stats = self.stats
        if self.lone:
            self.ticker.begin(now)
            if self.answered:  # a command came unasked: the controller is being matched
                return _WITH_COMMAND
            stats.no_command += 1
            if self.said_lone:
                return _WITHOUT_COMMAND
            self.said_lone = True
            said = ("warning", f"no command within {now - self.since:.3g} s at t = {t:.6f} s "
                               f"and no controller is matched: lockstep has no answer to wait "
                               f"for, so the plant steps at {stats.rate_hz:g} Hz on the wall "
                               f"clock with on_command_timeout = {self.on_timeout} until a "
                               f"controller is matched")
            if self.stop_on_timeout:
                return Period(False, True, (said, _STOPPING))
            return Period(False, False, (said,))
        if self.answered:
            self.first_answer = False
            if not self.timed_out:
                return _WITH_COMMAND
            self.timed_out = False
            return Period(True, False, (("info", f"commands resumed at t = {t:.6f} s"),))
        stats.timeouts += 1
        events = ()
        if not self.timed_out:
            self.timed_out = True
            events = (("warning", f"no command within {self.wait_s:g} s at t = {t:.6f} s; "
                                  f"on_command_timeout = {self.on_timeout}"),)
        if self.stop_on_timeout:
            return Period(False, True, events + (_STOPPING,))
        return Period(False, False, events) if events else _WITHOUT_COMMAND


class RealtimePacer:
    """realtime's policy, ROS-free: the wall-clock periods at rate_hz, which command each one
    steps with, what is counted and what is said.

    Each period steps with the newest valid command if it is at most command_timeout s old,
    else without one (on_command_timeout). A period is counted into ``stats`` as one of:
    answered (its state's answer came within the period; latency recorded), late (it came
    after the period, but commands are coming: the newest is fresh), stale (the newest
    command is older than command_timeout) or without a command (none has come since the
    start: no controller, or one that never answers); and as an overrun when it began more
    than a period late. Said: the falling-behind warning (``RunStats.behind``), once per
    episode the commands going stale and coming back, the first command after periods
    without one. stop_on_timeout ends the run (exit 1) when the commands go stale, or when
    none came within command_timeout of the clock's start.

    Times are s of one monotonic wall clock. The caller reports every state it publishes
    (``published``) and every valid command (``command``), starts the clock once (``start``),
    waits until ``due`` and calls ``period`` as each period begins (see the simulator node).
    """

    ready = False  # a realtime period never begins before it is due

    def __init__(self, stats: RunStats, command_timeout: float, on_timeout: str = "hold",
                 stop_on_timeout: bool = False):
        self.stats = stats
        self.command_timeout = command_timeout
        self.on_timeout = on_timeout
        self.stop_on_timeout = stop_on_timeout
        self.ticker = Ticker(stats.rate_hz)
        self.answered = False           # the last state published has had its answer
        self.published_at = 0.0
        self.received_at: float | None = None  # the newest valid command
        self.started_at: float | None = None   # the clock's start
        self.stale = False              # in an episode of stale commands
        self.waiting = False            # periods without any command went by

    @property
    def due(self) -> float:
        return self.ticker.due

    def published(self, at: float) -> None:
        self.answered = False
        self.published_at = at

    def command(self, at: float) -> None:
        """A valid command came at ``at``; the first after a publish is that state's answer."""
        self.stats.commands += 1
        self.received_at = at
        if not self.answered:
            self.answered = True
            self.stats.latencies.add(at - self.published_at)

    def start(self, now: float) -> None:
        """The clock starts at ``now`` (after the answer to state 0, or without it)."""
        self.started_at = now
        self.ticker.start(now)
        self.stats.start_clock(now)

    def prepare(self, now: float, t: float, controller_matched: Callable[[], bool]) -> tuple:
        """Nothing to prepare: a realtime period is due on the clock, answered or not."""
        return ()

    def period(self, now: float, t: float) -> Period:
        """The period of the state at sim time t (s) begins at ``now``."""
        stats = self.stats
        if self.ticker.begin(now):
            stats.overruns += 1
        events = []
        stop = False
        fresh = self.received_at is not None and now - self.received_at <= self.command_timeout
        if fresh:
            if not self.answered:
                stats.late += 1
            if self.stale:
                self.stale = False
                events.append(("info", f"fresh commands again at t = {t:.6f} s"))
            elif self.waiting:
                self.waiting = False
                events.append(("info", f"first command at t = {t:.6f} s, after "
                                       f"{stats.no_command} periods without one"))
        elif self.received_at is not None:
            stats.stale += 1
            if not self.stale:
                self.stale = True
                events.append(("warning", f"newest command older than command_timeout = "
                                          f"{self.command_timeout:g} s at t = {t:.6f} s; "
                                          f"on_command_timeout = {self.on_timeout}"))
                stop = self.stop_on_timeout
        else:
            stats.no_command += 1
            self.waiting = True
            if self.stop_on_timeout and now - self.started_at > self.command_timeout:
                events.append(("warning", f"no command within command_timeout = "
                                          f"{self.command_timeout:g} s of the clock's start "
                                          f"(t = {t:.6f} s); on_command_timeout = "
                                          f"{self.on_timeout}"))
                stop = True
        if stop:
            events.append(_STOPPING)
        behind = stats.behind(now)
        if behind:
            events.insert(0, ("warning", behind))
        if not events:
            return _WITH_COMMAND if fresh else _WITHOUT_COMMAND
        return Period(fresh, stop, tuple(events))
