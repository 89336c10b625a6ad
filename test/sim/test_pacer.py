"""The loop's pacing policy without DDS: the pacers of arm_sim.loop driven by a fake clock.

Rates of 4 Hz (T = 0.25 s) and times in multiples of 1/16 s keep every sum exact in binary
floating point, so each tick, count and line below is derived by hand."""
import pytest

from arm_sim.loop import LockstepPacer, RealtimePacer, RunStats, Ticker

T = 0.25  # s, the period at 4 Hz


def realtime(command_timeout=1.0, stop=False, **stats):
    rs = RunStats("realtime", 4.0, **stats)
    return RealtimePacer(rs, command_timeout, "hold", stop), rs


def lockstep(startup_timeout=30.0, command_timeout=0.5, stop=False):
    rs = RunStats("lockstep", 4.0)
    return LockstepPacer(rs, startup_timeout, command_timeout, "zero", stop), rs


def texts(period, level=None):
    return [text for lvl, text in period.events if level in (None, lvl)]


class Matched:
    """controller_matched for the lockstep pacer: a fixed answer, and how often it was asked."""

    def __init__(self, answer):
        self.answer, self.calls = answer, 0

    def __call__(self):
        self.calls += 1
        return self.answer


def test_ticker_is_due_each_period_and_restarts_after_an_overrun_without_catching_up():
    ticker = Ticker(4.0)
    ticker.start(1.0)
    assert ticker.due == 1.25
    begun = []
    for now in (1.25, 1.75, 2.125, 2.375):
        begun.append((now, ticker.begin(now), ticker.due))
    assert begun == [(1.25, False, 1.5),
                     (1.75, False, 1.75),     # exactly one period late: not an overrun
                     (2.125, True, 2.375),    # 0.375 s late: an overrun, due again from now
                     (2.375, False, 2.625)]


def test_realtime_counts_answered_late_and_stale_periods_and_says_each_episode_once():
    pacer, stats = realtime(command_timeout=1.0)
    pacer.published(0.0)          # state 0, answered before the clock starts
    pacer.command(0.0625)
    pacer.start(0.125)
    assert pacer.due == 0.375 and not pacer.ready
    wakes = [0.375 + T * k for k in range(10)]
    commands = {1: 0.5, 3: 0.9375, 9: 2.5}  # state k's answer (or none) at these times
    seen = []
    for k, now in enumerate(wakes):
        assert pacer.due == now
        period = pacer.period(now, t=k * T)
        seen.append((period.command, texts(period)))
        pacer.published(now)      # state k + 1
        if k + 1 in commands:
            pacer.command(commands[k + 1])
    stale = ("newest command older than command_timeout = 1 s at t = 1.750000 s; "
             "on_command_timeout = hold")
    behind = ("realtime loop behind its 4 Hz: in the last 2.0 s, 0 periods overran (> 1 "
              "period late) and 4 commands came after their period")
    assert seen == [(True, []),   # state 0: answered
                    (True, []),   # state 1: answered at 0.5 s
                    (True, []),   # state 2: late, the newest command (0.5 s) still fresh
                    (True, []),   # state 3: answered at 0.9375 s
                    (True, []), (True, []), (True, []),  # late, newest 0.4375-0.9375 s old
                    # 1.1875 s old: stale, said once; and the window from the clock's
                    # start closes (2.0 s) with 4 late commands, over 1 % of its 8 periods
                    (False, [behind, stale]),
                    (False, []),
                    (True, ["fresh commands again at t = 2.250000 s"])]
    assert (stats.late, stats.stale, stats.no_command, stats.overruns) == (4, 2, 0, 0)
    # the answers after the clock's start: 0.125, 0.0625 and 0.125 s after their publish
    assert stats.latencies.count == 3 and stats.latencies.max_us == pytest.approx(125_000.0)
    assert stats.commands == 4
    summary = stats.summary(10, 2.5)
    assert "10 steps in 2.500 s wall (4 Hz achieved of 4 Hz); 0 overruns, 4 late commands, " \
           "2 stale periods, 0 periods before any command, 0 rejected" in summary
    assert "no command came" not in summary
    report = stats.as_dict(10)
    assert {k: report[k] for k in ("late", "stale", "no_command", "overruns", "timeouts",
                                   "answers", "commands")} == {
        "late": 4, "stale": 2, "no_command": 0, "overruns": 0, "timeouts": 0, "answers": 3,
        "commands": 4}


def test_realtime_without_any_command_counts_no_command_not_late_or_stale():
    # a lone simulator: no publisher at all. The loop used to count each period as a late
    # command and a stale period, and to warn every window that commands came late.
    pacer, stats = realtime(command_timeout=0.5, window_s=1.0)
    pacer.published(0.0)
    pacer.start(0.0)
    for k in range(8):
        now = pacer.due
        assert now == T * (k + 1)
        period = pacer.period(now, t=k * T)
        assert period.command is False and period.events == () and not period.stop
        pacer.published(now)
    assert (stats.no_command, stats.late, stats.stale, stats.overruns) == (8, 0, 0, 0)
    summary = stats.summary(8, 2.0, controller=False)
    assert "0 late commands, 0 stale periods, 8 periods before any command" in summary
    assert summary.endswith("; no command came at all (no controller is matched)")
    assert stats.summary(8, 2.0, controller=True).endswith(
        "; no command came at all (a controller is matched but sent none)")
    # then a controller answers state 8 (published at 2.0 s)
    pacer.command(2.125)
    period = pacer.period(2.25, t=2.0)
    assert period.command is True
    assert texts(period) == ["first command at t = 2.000000 s, after 8 periods without one"]
    assert (stats.no_command, stats.late, stats.stale) == (8, 0, 0)
    assert stats.latencies.count == 1 and stats.latencies.max_us == pytest.approx(125_000.0)


def test_realtime_overruns_and_late_commands_are_said_once_a_window():
    pacer, stats = realtime(command_timeout=1.0, window_s=2.0, share=0.01)
    pacer.published(0.0)
    pacer.command(0.0)
    pacer.start(0.0)
    said = []
    # on time, then woken 0.5 s late (an overrun: due again 0.25 s later), then on time
    # with the command of state 2 coming after its period
    for k, now in enumerate((0.25, 1.0, 1.25, 1.5, 1.75, 2.0, 2.25)):
        period = pacer.period(now, t=k * T)
        said += texts(period, "warning")
        pacer.published(now)
        if k != 1:
            pacer.command(now + 0.0625)
    assert stats.overruns == 1 and stats.late == 1
    # the window 0 .. 2.0 s closes at the period beginning at 2.0 s
    assert said == ["realtime loop behind its 4 Hz: in the last 2.0 s, 1 periods overran "
                    "(> 1 period late) and 1 commands came after their period"]


def test_realtime_stop_on_timeout_ends_the_run_when_commands_go_stale_or_never_come():
    pacer, stats = realtime(command_timeout=0.5, stop=True)
    pacer.published(0.0)
    pacer.command(0.0)
    pacer.start(0.0)
    outcomes = [pacer.period(now, t=now - T) for now in (0.25, 0.5, 0.75)]
    assert [p.stop for p in outcomes] == [False, False, True]  # 0.75 s old > 0.5 s
    assert texts(outcomes[2]) == ["newest command older than command_timeout = 0.5 s at "
                                  "t = 0.500000 s; on_command_timeout = hold",
                                  "stopping: stop_on_command_timeout is set"]
    lone, lone_stats = realtime(command_timeout=0.5, stop=True)
    lone.published(0.0)
    lone.start(0.0)
    outcomes = [lone.period(now, t=now - T) for now in (0.25, 0.5, 0.75)]
    assert [p.stop for p in outcomes] == [False, False, True]  # 0.75 s after the start
    assert texts(outcomes[2], "error") == ["stopping: stop_on_command_timeout is set"]
    assert lone_stats.no_command == 3 and lone_stats.late == 0


def test_lockstep_waits_startup_timeout_for_the_first_answer_then_command_timeout():
    pacer, stats = lockstep(startup_timeout=30.0, command_timeout=0.5)
    matched = Matched(True)
    pacer.start(0.0)
    assert pacer.prepare(0.0, 0.0, matched) == ()
    assert pacer.due == 30.0 and not pacer.ready
    pacer.command(0.125)
    assert pacer.ready
    assert pacer.period(0.125, 0.0).command is True
    timeline = []
    for k, (now, answer) in enumerate([(0.125, None), (0.625, None), (1.125, 1.25),
                                       (1.25, 1.3125)], start=1):
        pacer.published(now)
        pacer.prepare(now, k * T, matched)
        due = pacer.due
        if answer is not None:
            pacer.command(answer)
        period = pacer.period(answer if answer is not None else due, k * T)
        timeline.append((due, period.command, texts(period)))
    assert timeline == [
        (0.625, False, ["no command within 0.5 s at t = 0.250000 s; on_command_timeout = zero"]),
        (1.125, False, []),                     # the same run of timeouts: said once
        (1.625, True, ["commands resumed at t = 0.750000 s"]),
        (1.75, True, [])]
    assert stats.timeouts == 2 and stats.no_command == 0 and stats.commands == 3
    assert matched.calls == 1  # matched once: never asked again, a controller that goes is
    # waited for (command_timeout a state), so a restarted one continues the run


def test_a_lone_lockstep_simulator_steps_on_the_wall_clock_until_a_controller_is_matched():
    # the start waited startup_timeout = 0.5 s for a controller; nobody can answer, so the
    # periods fall due at 4 Hz instead of command_timeout (here 20 s) per state
    pacer, stats = lockstep(startup_timeout=0.5, command_timeout=20.0)
    nobody = Matched(False)
    pacer.start(0.0)
    due, said = [], []
    for k in range(6):
        now = 0.5 if k == 0 else due[-1]
        pacer.prepare(now, k * T, nobody)
        assert not pacer.ready
        due.append(pacer.due)
        period = pacer.period(pacer.due, k * T)
        assert period.command is False and not period.stop
        said += texts(period)
        pacer.published(pacer.due)
    assert due == [0.75, 1.0, 1.25, 1.5, 1.75, 2.0]
    assert said == ["no command within 0.75 s at t = 0.000000 s and no controller is matched: "
                    "lockstep has no answer to wait for, so the plant steps at 4 Hz on the wall "
                    "clock with on_command_timeout = zero until a controller is matched"]
    assert stats.no_command == 6 and stats.timeouts == 0 and nobody.calls == 6
    # a controller comes: lockstep again, its first answer may take startup_timeout
    events = pacer.prepare(2.0, 1.5, Matched(True))
    assert [text for _, text in events] == [
        "a controller is matched at t = 1.500000 s: lockstep from this state on, waiting up "
        "to startup_timeout = 0.5 s for its first answer"]
    assert pacer.due == 2.5
    pacer.command(2.0625)
    assert pacer.ready and pacer.period(2.0625, 1.5).command is True
    pacer.published(2.0625)
    pacer.prepare(2.0625, 1.75, nobody)
    assert pacer.due == 22.0625  # command_timeout from now on
    assert nobody.calls == 6


def test_a_lone_lockstep_simulator_with_stop_on_timeout_stops_at_its_first_period():
    pacer, stats = lockstep(startup_timeout=0.5, command_timeout=0.02, stop=True)
    pacer.start(0.0)
    pacer.prepare(0.5, 0.0, Matched(False))
    period = pacer.period(pacer.due, 0.0)
    assert period.stop and not period.command
    assert texts(period, "error") == ["stopping: stop_on_command_timeout is set"]
    assert texts(period, "warning")[0].startswith("no command within 0.75 s at t = 0.000000 s")


def test_lockstep_stop_on_timeout_stops_at_the_first_unanswered_state():
    pacer, _ = lockstep(startup_timeout=1.0, command_timeout=0.5, stop=True)
    pacer.start(0.0)
    pacer.prepare(0.0, 0.0, Matched(True))
    period = pacer.period(pacer.due, 0.0)
    assert period.stop
    assert texts(period) == ["no command within 1 s at t = 0.000000 s; on_command_timeout = "
                             "zero", "stopping: stop_on_command_timeout is set"]
