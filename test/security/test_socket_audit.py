"""Socket audit of a real run (`arm-motion run` as a subprocess): every socket a process of the
suite receives on (the orchestrator's clock node, the recorder, planner, controller and
simulator) is bound to loopback.

Which sockets a process receives on is read from the kernel, not guessed from ports: Fast DDS
gives each of its UDP receive channels a thread named ``dds.udp.<port>`` that waits in
recvfrom/recvmsg on that socket (``/proc/PID/task/TID/syscall`` names the call and its fd).
Every other socket bound to another address must be a UDP socket no thread reads: under
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST rmw_fastrtps (8.4) adds a UDPv4 transport of its own
to every participant, beside the profile's, and its send sockets are bound to 0.0.0.0 and to
each interface address; no profile reaches that transport, and Fast DDS never reads from it.
"""
import ipaddress
import os
import platform
import socket
import sys
import time
from pathlib import Path

import pytest

from arm_motion.processes import NodeProcess, ros_environment

psutil = pytest.importorskip("psutil")

# recvfrom, recvmsg, recvmmsg
RECEIVE_CALLS = {"x86_64": {45, 47, 299}, "aarch64": {207, 212, 243}}.get(platform.machine())
SUITE = ("recorder", "planner", "controller", "simulator")


def receive_sockets(pid: int) -> dict[int, int] | None:
    """{fd: port} of every Fast DDS UDP receive thread of ``pid``, from the call each one is
    blocked in; None if one of them is not blocked in a receive at this instant."""
    found = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            name = (task / "comm").read_text().strip()
            if not name.startswith("dds.udp."):
                continue
            call = (task / "syscall").read_text().split()
        except OSError:  # the thread or the process ended
            continue
        if not call[0].isdigit() or int(call[0]) not in RECEIVE_CALLS:
            return None
        found[int(call[1], 16)] = int(name.rsplit(".", 1)[1])
    return found


def audit(pid: int) -> list | None:
    """The sockets of ``pid`` on other addresses than loopback (each one checked to be a UDP
    socket no thread receives on), after checking that every receiving socket is on loopback;
    None while the process has no DDS participant yet or a receive thread is busy."""
    readers = receive_sockets(pid)
    if not readers:
        return None
    sockets = {c.fd: c for c in psutil.Process(pid).net_connections(kind="inet")}
    if not set(readers) <= set(sockets):
        return None  # the process is ending: its sockets close before its threads end
    elsewhere = []
    for fd, conn in sockets.items():
        loopback = ipaddress.ip_address(conn.laddr.ip).is_loopback
        if fd in readers:
            assert loopback and conn.laddr.port == readers[fd], \
                f"pid {pid} receives on {conn.laddr.ip}:{conn.laddr.port}"
        elif not loopback:
            assert conn.type == socket.SOCK_DGRAM and not conn.raddr, \
                f"pid {pid}: {conn} on a non-loopback address"
            elsewhere.append(f"{conn.laddr.ip}:{conn.laddr.port}")
    return elsewhere


def name_of(process) -> str | None:
    for part in process.cmdline()[:3]:
        if Path(part).name in SUITE:
            return Path(part).name
    return None


@pytest.mark.skipif(RECEIVE_CALLS is None, reason=f"receive syscall numbers of "
                                                  f"{platform.machine()} not listed")
def test_no_process_of_a_run_receives_on_a_non_loopback_address(tmp_path, ros_domain):
    if not os.access("/proc/self/task", os.R_OK):
        pytest.skip("needs /proc")
    env = ros_environment(ros_domain)
    env.pop("ARM_MOTION_DDS_INTERFACES", None)
    out = tmp_path / "run"
    # realtime: 2 s of the step scenario take 2 s of wall time to audit in; progress on, so
    # the orchestrator runs its clock node
    run = NodeProcess("arm-motion", [str(Path(sys.executable).parent / "arm-motion"), "run",
                                     "--scenario", "step", "--mode", "realtime", "--no-plots",
                                     "--out", str(out)], env, tmp_path)
    audited, children = {}, {}
    try:
        deadline = time.monotonic() + 120.0
        while run.poll() is None and time.monotonic() < deadline:
            try:
                processes = {"orchestrator": psutil.Process(run.pid)}
                for child in processes["orchestrator"].children(recursive=True):
                    if (name := name_of(child)) is not None:
                        processes[name] = children[name] = child
                for name, process in processes.items():
                    if (elsewhere := audit(process.pid)) is not None:
                        audited[name] = elsewhere
            except (psutil.NoSuchProcess, FileNotFoundError, ProcessLookupError):
                pass  # a process ended between listing and reading: sample again
            time.sleep(0.05)
        assert run.wait(60.0) == 0, run.log_tail(30)
    finally:
        run.stop(interrupt_timeout=10.0)
        for child in children.values():  # the orchestrator ends its children; if not, by PID
            if child.is_running():
                child.kill()
    assert set(audited) == {"orchestrator", *SUITE}, (audited, run.log_tail(30))
    # each said once which policy is in force
    logs = {name: (out / "logs" / f"{name}.log").read_text() for name in SUITE}
    logs["orchestrator"] = run.log_path.read_text()
    for name, text in logs.items():
        assert text.count("DDS transport: loopback only (UDPv4 on 127.0.0.1") == 1, (name, text)
    print("send-only sockets on other addresses:", audited)
