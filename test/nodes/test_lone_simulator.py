"""A simulator with no controller at all says what happened and counts it as such: in lockstep
it steps on the wall clock instead of waiting command_timeout per state, in realtime its
periods are counted as periods without any command, not as late or stale commands."""
import json

from nodeprobe import START_TIMEOUT, assert_clean_exit, log_text


def test_a_lone_simulator_counts_and_says_that_no_command_came(launch, probe, tmp_path):
    lock_stats, real_stats = tmp_path / "lockstep.json", tmp_path / "realtime.json"
    # command_timeout 5 s: waited for each of its 50 states, the run would take 250 s
    lock = launch("simulator", name="lone_lockstep", parameters={
        "rate_hz": 100.0, "duration": 0.5, "startup_timeout": 1.0, "command_timeout": 5.0,
        "stats_file": str(lock_stats)})
    real = launch("simulator", name="lone_realtime", parameters={
        "mode": "realtime", "rate_hz": 200.0, "duration": 1.0, "startup_timeout": 1.0,
        "stats_file": str(real_stats)})
    probe.spin_until(lambda: lock.poll() is not None and real.poll() is not None,
                     START_TIMEOUT + 20.0)
    assert_clean_exit(lock)
    assert_clean_exit(real)

    log = log_text(lock)
    assert log.count("no controller is matched: lockstep has no answer to wait for") == 1, log
    assert "steps at 100 Hz on the wall clock with on_command_timeout = hold" in log
    assert "no command within 0 s" not in log  # the wait it names is the one it made
    report = json.loads(lock_stats.read_text())
    assert report["steps"] == 50 and report["no_command"] == 50
    assert report["timeouts"] == 0 and report["commands"] == 0
    # 50 periods of 10 ms, none begun before it was due; far less than one command_timeout
    assert 0.5 - 1e-3 <= report["loop_wall_s"] < 5.0, report

    log = log_text(real)
    report = json.loads(real_stats.read_text())
    assert report["steps"] == 200 and report["no_command"] == 200, report
    assert report["late"] == 0 and report["stale"] == 0 and report["commands"] == 0
    summary = next(line for line in log.splitlines() if "realtime summary:" in line)
    assert "0 late commands, 0 stale periods, 200 periods before any command" in summary
    assert summary.endswith("no command came at all (no controller is matched)"), summary
    assert "commands came after their period" not in log, log
