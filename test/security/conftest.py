"""A second host for the security tests: a network namespace joined to this machine by a veth
pair, with addresses on that pair only (10.213.77.1/30 here, .2 there), made and removed by the
fixture. Root only; skipped with the reason otherwise."""
import json
import os
import shutil
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

HOST_ADDRESS = "10.213.77.1"
PEER_ADDRESS = "10.213.77.2"
INTRUDER = Path(__file__).resolve().parent / "intruder.py"


def _ip(*args, check=True):
    return subprocess.run(["ip", *args], check=check, capture_output=True, text=True, timeout=10)


@dataclass
class SecondHost:
    namespace: str
    host_address: str = HOST_ADDRESS
    address: str = PEER_ADDRESS
    started: list = field(default_factory=list)

    def run_intruder(self, domain: int, log_dir: Path, seconds: float, *args: str):
        """Start intruder.py in the namespace as a plain rclpy node of another host: discovery
        over the subnet with this machine's veth address as its static peer, Fast DDS's own
        defaults (no profile of ours) and a /dev/shm of its own, as a real second host has."""
        from arm_motion.processes import NodeProcess
        env = {k: v for k, v in os.environ.items()
               if not k.startswith(("FASTRTPS_", "FASTDDS_", "ARM_MOTION_", "ROS_"))}
        env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET",
                   ROS_STATIC_PEERS=self.host_address, PYTHONUNBUFFERED="1")
        script = " ".join([sys.executable, str(INTRUDER), str(seconds), *args])
        proc = NodeProcess("intruder", ["ip", "netns", "exec", self.namespace, "sh", "-c",
                                        f"mount -t tmpfs tmpfs /dev/shm && exec {script}"],
                           env, log_dir)
        self.started.append(proc)
        return proc


def intruder_report(proc) -> dict:
    """The JSON line the intruder prints at its end."""
    lines = [line for line in proc.log_path.read_text().splitlines() if line.startswith("{")]
    assert lines, f"the intruder printed no report:\n{proc.log_tail(30)}"
    return json.loads(lines[-1])


def _link_works(namespace: str) -> bool:
    """A datagram from the namespace reaches this machine's veth address: the link is up, so
    what DDS does across it is DDS's doing."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as listener:
        listener.bind((HOST_ADDRESS, 0))
        listener.settimeout(5.0)
        port = listener.getsockname()[1]
        send = (f"import socket; socket.socket(socket.AF_INET, socket.SOCK_DGRAM)"
                f".sendto(b'second host', ('{HOST_ADDRESS}', {port}))")
        subprocess.run(["ip", "netns", "exec", namespace, sys.executable, "-c", send],
                       check=True, timeout=30)
        try:
            return listener.recvfrom(64)[0] == b"second host"
        except socket.timeout:
            return False


@pytest.fixture
def second_host():
    if os.geteuid() != 0:
        pytest.skip("needs root: makes a network namespace and a veth pair")
    if shutil.which("ip") is None:
        pytest.skip("needs iproute2's ip to make a network namespace")
    tag = os.getpid() % 100000
    namespace, host_end, peer_end = f"arm_motion_sec{tag}", f"am{tag}h", f"am{tag}n"
    host = SecondHost(namespace)
    try:
        _ip("netns", "add", namespace)
        _ip("link", "add", host_end, "type", "veth", "peer", "name", peer_end)
        _ip("link", "set", peer_end, "netns", namespace)
        _ip("addr", "add", f"{HOST_ADDRESS}/30", "dev", host_end)
        _ip("link", "set", host_end, "up")
        _ip("-n", namespace, "addr", "add", f"{PEER_ADDRESS}/30", "dev", peer_end)
        _ip("-n", namespace, "link", "set", peer_end, "up")
        _ip("-n", namespace, "link", "set", "lo", "up")
        assert _link_works(namespace), "no datagram crossed the veth pair"
        yield host
    finally:
        for proc in host.started:
            proc.stop(interrupt_timeout=3.0, terminate_timeout=2.0)
        _ip("link", "del", host_end, check=False)       # takes its peer with it
        _ip("netns", "del", namespace, check=False)
        deadline = time.monotonic() + 5.0
        while namespace in _ip("netns", "list").stdout and time.monotonic() < deadline:
            time.sleep(0.1)
        assert namespace not in _ip("netns", "list").stdout, f"{namespace} was left behind"
