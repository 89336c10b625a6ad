"""Starting and ending the suite's node processes: isolated DDS, logs to files, ended by PID.

Used by the orchestrator and by the tests that start real nodes.
"""
from __future__ import annotations

import fcntl
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# Executables of the suite and the module each one runs (for ``python -m`` when
# the console script is not on this interpreter's bin/).
EXECUTABLES = {
    "simulator": "arm_sim.node",
    "controller": "arm_control.node",
    "planner": "arm_planner.node",
    "recorder": "arm_bag.node",
}


_RESERVED: dict[int, object] = {}  # domain id -> open lock file, held for the process lifetime


def fresh_domain_id() -> int:
    """A ROS_DOMAIN_ID in 1..100 that no other run on this machine holds.

    Each id is reserved by an exclusive lock on /tmp/arm_motion_domain_<id>.lock, held until
    this process exits, so concurrent test runs and orchestrators never share a domain.
    """
    ids = list(range(1, 101))
    random.SystemRandom().shuffle(ids)
    for domain in ids:
        if domain in _RESERVED:
            continue
        handle = open(Path(tempfile.gettempdir()) / f"arm_motion_domain_{domain}.lock", "a")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _RESERVED[domain] = handle
        return domain
    raise RuntimeError("no free ROS_DOMAIN_ID in 1..100: 100 runs hold one each")


def release_domain_id(domain: int) -> None:
    """Give back a domain id reserved by ``fresh_domain_id`` (its processes have ended)."""
    handle = _RESERVED.pop(domain, None)
    if handle is not None:
        handle.close()


def ros_environment(domain_id: int | None = None, base: dict | None = None) -> dict:
    """Environment for a node: discovery on localhost only, the given domain, unbuffered output."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def command(executable: str, parameters: dict | None = None, params_file: str | Path | None = None,
            args: list[str] | None = None) -> list[str]:
    """Command line of one of the suite's executables with ROS arguments."""
    script = Path(sys.executable).parent / executable
    if script.is_file():
        cmd = [str(script)]
    elif shutil.which(executable) and executable not in EXECUTABLES:
        cmd = [executable]
    else:
        cmd = [sys.executable, "-m", EXECUTABLES[executable]]
    cmd += list(args or [])
    ros_args = []
    if params_file is not None:
        ros_args += ["--params-file", str(params_file)]
    for key, value in (parameters or {}).items():
        ros_args += ["-p", f"{key}:={_parameter_text(value)}"]
    if ros_args:
        cmd += ["--ros-args", *ros_args]
    return cmd


def _parameter_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        # strings quoted: ':' or ',' inside an item would break the YAML list otherwise
        return "[" + ",".join(json.dumps(v) if isinstance(v, str) else _parameter_text(v)
                              for v in value) + "]"
    if isinstance(value, float):
        return repr(value)
    if value == "":
        return "''"  # an empty string: `-p name:=` alone does not parse
    return str(value)


def loop_cpu() -> int | None:
    """The CPU that share_one_cpu gives the loop (the last one this process may use); None
    on a single-CPU machine."""
    cpus = os.sched_getaffinity(0)
    return max(cpus) if len(cpus) > 1 else None


def share_one_cpu(loop: list[NodeProcess], others: list[NodeProcess]) -> None:
    """Put the closed loop's two processes (simulator, controller) on one CPU, the others on the
    rest. The loop is a ping-pong: on one CPU each process hands the CPU to the other as it
    blocks, without waking an idle CPU (bench/loop.py here: lockstep 1,792 -> 2,887 steps/s).
    No-op on a single-CPU machine."""
    cpu = loop_cpu()
    if cpu is None:
        return
    for procs, where in ((loop, {cpu}), (others, os.sched_getaffinity(0) - {cpu})):
        for proc in procs:
            try:
                os.sched_setaffinity(proc.pid, where)
            except OSError:  # the process ended already: the caller sees its exit code
                pass


class NodeProcess:
    """One child process with its output in a log file; ``stop`` ends it by PID."""

    def __init__(self, name: str, cmd: list[str], env: dict, log_dir: str | Path):
        self.name = name
        self.cmd = cmd
        self.log_path = Path(log_dir) / f"{name}.log"
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, "wb")
        self.process = subprocess.Popen(cmd, env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                        stdin=subprocess.DEVNULL, start_new_session=True)

    @property
    def pid(self) -> int:
        return self.process.pid

    def poll(self) -> int | None:
        return self.process.poll()

    def wait(self, timeout: float) -> int | None:
        try:
            return self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def signal(self, sig: int) -> None:
        if self.process.poll() is None:
            os.kill(self.process.pid, sig)

    def stop(self, interrupt_timeout: float = 5.0, terminate_timeout: float = 3.0) -> int:
        """SIGINT, then SIGTERM, then SIGKILL, each after its timeout; returns the exit code."""
        for sig, timeout in ((signal.SIGINT, interrupt_timeout),
                             (signal.SIGTERM, terminate_timeout),
                             (signal.SIGKILL, 5.0)):
            if self.process.poll() is not None:
                break
            self.signal(sig)
            self.wait(timeout)
        self._log.close()
        return self.process.returncode

    def log_tail(self, lines: int = 20) -> str:
        if not self._log.closed:
            self._log.flush()
        try:
            text = self.log_path.read_text(errors="replace")
        except OSError:
            return ""
        return "\n".join(text.splitlines()[-lines:])

    def wait_for_log(self, pattern: str, timeout: float) -> bool:
        """Wait until ``pattern`` appears in the log (or the process ends)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if pattern in self.log_path.read_text(errors="replace"):
                return True
            if self.process.poll() is not None:
                return pattern in self.log_path.read_text(errors="replace")
            time.sleep(0.05)
        return False
