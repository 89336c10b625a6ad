"""A sweep through --scheduler on a real Dask cluster: `dask scheduler` and two `dask worker`
processes on 127.0.0.1, one of them killed mid-sweep. Every run must appear exactly once, and
the rows must equal a serial run's bit for bit. Every process is ended by PID."""
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sweeptools import rows_of, wait_for_first_rows, write_spec

import arm_sweep as sweeps
from arm_sweep import runs as sweep_runs

BIN = Path(sys.executable).parent
# 2 s runs with substeps: ~0.05 s each at 170,000 steps/s, so the sweep of 8 tasks outlasts the kill
SPEC = {"base": {"scenario": "step", "law": "ctc", "duration": 2.0, "substeps": 8},
        "grid": {"law": ["ctc", "pdg"], "kv": [30.0, 40.0, 50.0, 60.0, 70.0, 80.0],
                 "rate_hz": [500.0, 1000.0]},
        "sample": {"method": "lhs", "n": 2, "seed": 5, "ranges": {"mass_scale": [0.9, 1.1]}}}
RUNS = 2 * 6 * 2 * 2


def assert_loopback_only(pids) -> None:
    """Every socket these processes listen on is bound to 127.0.0.1."""
    import psutil
    listening = [(pid, c.laddr) for pid in pids
                 for c in psutil.Process(pid).net_connections(kind="inet")
                 if c.status == psutil.CONN_LISTEN]
    assert listening
    assert all(address.ip == "127.0.0.1" for _, address in listening), listening


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _end(process: subprocess.Popen) -> None:
    """SIGINT, then SIGTERM, then SIGKILL, each with a timeout; by PID only."""
    for sig, wait in ((signal.SIGINT, 5.0), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        if process.poll() is not None:
            return
        process.send_signal(sig)
        try:
            process.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            continue


@pytest.fixture
def cluster(tmp_path, request):
    """(scheduler address, [worker processes]); all ended by PID afterwards. A test marked
    ``hidden(folder)`` gets one worker that runs in a mount namespace of its own where
    ``folder`` is an empty tmpfs, from another working directory: a machine that has the
    package but not the user's files."""
    hidden = request.node.get_closest_marker("hidden")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    info = tmp_path / "scheduler.json"
    logs = tmp_path / "dask-logs"
    logs.mkdir()
    started = []

    def start(name, args, wrap=()):
        log = open(logs / f"{name}.log", "w")
        process = subprocess.Popen([*wrap, str(BIN / "dask"), *args], stdout=log,
                                   stderr=subprocess.STDOUT, start_new_session=True,
                                   cwd=tmp_path)
        started.append(process)
        return process

    try:
        # --no-dashboard alone still serves HTTP on 0.0.0.0: --dashboard-address keeps it local
        start("scheduler", ["scheduler", "--host", "127.0.0.1", "--port", str(port),
                            "--no-dashboard", "--dashboard-address", "127.0.0.1:0",
                            "--scheduler-file", str(info)])
        deadline = time.monotonic() + 60.0
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert info.exists(), (logs / "scheduler.log").read_text()
        assert json.loads(info.read_text())["address"] == address
        wrap = ()
        if hidden is not None:
            folder, elsewhere = hidden.args[0](tmp_path), tmp_path / "elsewhere"
            elsewhere.mkdir()
            folder.mkdir(parents=True, exist_ok=True)
            # unshare execs the shell, which execs the worker: one PID to end
            wrap = ("unshare", "--mount", "--propagation", "private", "sh", "-c",
                    f'mount -t tmpfs none "{folder}" && cd "{elsewhere}" && exec "$0" "$@"')
        workers = [start(f"worker{i}", ["worker", address, "--host", "127.0.0.1",
                                        "--nthreads", "1", "--no-nanny", "--no-dashboard",
                                        "--dashboard-address", "127.0.0.1:0",
                                        "--name", f"w{i}"], wrap if i == 0 else ())
                   for i in range(1 if hidden is not None else 2)]
        from dask.distributed import Client
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(len(workers), timeout=60)
            for worker in client.scheduler_info()["workers"]:
                assert worker.startswith("tcp://127.0.0.1:")
        assert_loopback_only([p.pid for p in started])
        yield address, workers
    finally:
        for process in reversed(started):
            _end(process)


def test_sweep_through_a_scheduler_survives_a_killed_worker_and_equals_serial(tmp_path,
                                                                              cluster):
    address, workers = cluster
    path = write_spec(tmp_path / "spec.yaml", SPEC)
    out = tmp_path / "through-scheduler"
    sweep = subprocess.Popen([str(BIN / "arm-motion"), "sweep", str(path), "--out", str(out),
                              "--scheduler", address, "--quiet"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120.0
        wait_for_first_rows(sweep, out, deadline)
        # kill a worker that is running a task of the sweep: Dask must run that task again
        from dask.distributed import Client
        with Client(address, timeout="30s") as client:
            busy = []
            while not busy and time.monotonic() < deadline:
                names = {a: w["name"] for a, w in client.scheduler_info()["workers"].items()}
                busy = [names[a] for a, keys in client.processing().items()
                        if any(str(k).startswith("arm-motion-sweep-") for k in keys)]
                time.sleep(0.01)
            assert busy and sweep.poll() is None, "the sweep ended before a kill"
            victim = workers[int(busy[0][1:])]
            os.kill(victim.pid, signal.SIGKILL)
            victim.wait(timeout=10)
        stdout, stderr = sweep.communicate(timeout=300)
    finally:
        _end(sweep)
    assert sweep.returncode == 0, stderr
    assert f"{RUNS} runs done (0 already there)" in stdout
    through = rows_of(out)  # asserts every run_index at most once
    assert sorted(through) == list(range(RUNS))
    sweeps.sweep(path, tmp_path / "serial", workers=0, progress=False)
    assert through == rows_of(tmp_path / "serial")


def test_the_embedded_local_cluster_listens_on_loopback_only():
    from dask.distributed import Client
    with sweeps.local_cluster(2) as cluster, Client(cluster) as client:
        pids = [os.getpid(), *client.run(os.getpid).values()]
        assert len(pids) == 3
        assert_loopback_only(pids)
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")


def _user_files(tmp_path) -> Path:
    """The user's own robot (the shipped arm with heavier links) and scenario, in a folder
    of the user's."""
    import yaml
    from arm_model import config_file
    user = tmp_path / "user"
    user.mkdir(exist_ok=True)
    robot = yaml.safe_load(config_file("robot.yaml").read_text())
    robot["name"] = "my_arm"
    for joint in robot["joints"]:
        joint["link"]["mass"] *= 1.1
    (user / "my_arm.yaml").write_text(yaml.safe_dump(robot))
    (user / "my_step.yaml").write_text(yaml.safe_dump(
        {"name": "my_step", "type": "step", "duration": 0.5, "initial_positions_deg": [0] * 6,
         "target_deg": [20, -30, 40, 10, 30, -20]}))
    return user


@pytest.mark.hidden(lambda tmp_path: tmp_path / "user")
def test_a_worker_that_cannot_see_the_users_files_gives_the_local_rows(tmp_path, cluster):
    """Runs carry robots and trajectories by content: the worker opens no file of the
    user's. --resume reruns exactly the runs whose files changed."""
    from dask.distributed import Client
    address, workers = cluster
    user = _user_files(tmp_path)
    spec = {"base": {"scenario": str(user / "my_step.yaml"), "robot": str(user / "my_arm.yaml"),
                     "duration": 0.3},
            "grid": {"law": ["ctc", "pdg"], "kv": [40.0, 60.0]}}
    path = write_spec(tmp_path / "spec.yaml", spec)
    with Client(address, timeout="30s") as client:
        # the worker really cannot see the folder, nor does it run from the client's one
        seen = client.run(os.path.exists, str(user / "my_arm.yaml"))
        assert list(seen.values()) == [False]
        assert list(client.run(os.getcwd).values()) == [str(tmp_path / "elsewhere")]
        summary = sweeps.sweep(path, tmp_path / "remote", client=client, progress=False)
        assert (summary.done, summary.failed) == (4, 0)
        assert client.status == "running"  # the caller's client is left open
        remote = rows_of(tmp_path / "remote")
        sweeps.sweep(path, tmp_path / "local", workers=0, progress=False)
        assert remote == rows_of(tmp_path / "local")
        # the user edits the robot: every run's key changes, so --resume runs them all again
        text = (user / "my_arm.yaml").read_text()
        (user / "my_arm.yaml").write_text(text.replace("name: my_arm", "name: my_arm_v2"))
        for cached in (sweep_runs._description, sweep_runs._robot, sweep_runs._plan):
            cached.cache_clear()  # this client read the file before: as a new session would
        again = sweeps.sweep(path, tmp_path / "remote", client=client, resume=True,
                             progress=False)
        assert (again.done, again.skipped) == (4, 0)
        rows = rows_of(tmp_path / "remote")
        assert sorted(rows) == [0, 1, 2, 3]  # the stale rows are gone, each run once
        assert all(rows[i] != remote[i] for i in rows)  # new keys
        unchanged = sweeps.sweep(path, tmp_path / "remote", client=client, resume=True,
                                 progress=False)
        assert (unchanged.done, unchanged.skipped) == (0, 4)
