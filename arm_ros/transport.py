"""Which network interfaces the suite's DDS uses: the one place that chooses the Fast DDS
profiles file, and the line each node logs about it. ROS-free (no rclpy import).

``ARM_MOTION_DDS_INTERFACES`` selects the policy (a launch argument and
``arm-motion run --dds-interfaces`` set it too):

- unset, empty or ``loopback`` (the default): config/fastdds.xml, whose participant uses only
  UDPv4 bound to 127.0.0.1 and shared memory; no other host can reach a node;
- a comma list of IPv4 addresses of this machine, e.g. ``192.168.1.20``: the same profile with
  127.0.0.1 and those addresses in the UDPv4 whitelist (written to a file of its own), for
  nodes on other machines reached through those interfaces;
- ``all``: Fast DDS's builtin transports on every interface (config/fastdds.xml without its
  participant profile; the 50 ms writer heartbeat is kept).

A profiles file the user set (``FASTRTPS_DEFAULT_PROFILES_FILE`` or
``FASTDDS_DEFAULT_PROFILES_FILE``) always wins, and another RMW than Fast DDS is left alone.
"""
from __future__ import annotations

import hashlib
import ipaddress
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from arm_model import config_file

INTERFACES_VARIABLE = "ARM_MOTION_DDS_INTERFACES"
PROFILES_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
# The profiles file this suite chose, so that a child process, which inherits
# FASTRTPS_DEFAULT_PROFILES_FILE from its parent, does not take it for the user's own.
CHOSEN_VARIABLE = "ARM_MOTION_DDS_PROFILE"
LOOPBACK = "127.0.0.1"
_NS = "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"


@dataclass(frozen=True)
class Policy:
    """The transport policy in force for this process.

    kind: "loopback" | "interfaces" | "all" | "user" (the user's profiles file) | "other rmw".
    addresses: the UDPv4 whitelist (IPv4 addresses), empty for "all", "user", "other rmw".
    profiles_file: the Fast DDS profiles file in use, None for another RMW.
    """

    kind: str
    addresses: tuple[str, ...] = ()
    profiles_file: str | None = None

    def describe(self) -> str:
        """One line for the node's log: which interfaces DDS uses and what selects them."""
        if self.kind == "loopback":
            return (f"DDS transport: loopback only (UDPv4 on {LOOPBACK} and shared memory, "
                    f"{self.profiles_file}): no other host can reach this node; "
                    f"{INTERFACES_VARIABLE} selects other interfaces")
        if self.kind == "interfaces":
            return (f"DDS transport: UDPv4 on {', '.join(self.addresses)} and shared memory "
                    f"({INTERFACES_VARIABLE}, {self.profiles_file}): hosts on those networks "
                    f"can reach this node")
        if self.kind == "all":
            return (f"DDS transport: Fast DDS builtin transports on every interface "
                    f"({INTERFACES_VARIABLE}=all, {self.profiles_file}): any host on any "
                    f"network of this machine can reach this node")
        if self.kind == "user":
            return (f"DDS transport: your profiles file {self.profiles_file} decides "
                    f"({INTERFACES_VARIABLE} is not used)")
        return (f"DDS transport: {self.profiles_file or 'another RMW'} decides; arm_motion's Fast "
                f"DDS profile and {INTERFACES_VARIABLE} are not used")


def parse_interfaces(value: str | None) -> tuple[str, tuple[str, ...]]:
    """``ARM_MOTION_DDS_INTERFACES`` -> (kind, whitelist). ValueError naming the variable and
    the expected value for anything else."""
    text = (value or "").strip()
    if text in ("", "loopback"):
        return "loopback", (LOOPBACK,)
    if text == "all":
        return "all", ()
    addresses = [LOOPBACK]
    for item in (part.strip() for part in text.split(",")):
        try:
            address = ipaddress.IPv4Address(item)
        except ValueError:
            raise ValueError(f"{INTERFACES_VARIABLE}={value!r}: expected 'loopback', 'all' or a "
                             f"comma list of this machine's IPv4 addresses, got {item!r}") from None
        if address.is_unspecified or address.is_multicast:
            raise ValueError(f"{INTERFACES_VARIABLE}={value!r}: expected addresses of this "
                             f"machine's interfaces, got {item!r}")
        if str(address) not in addresses:
            addresses.append(str(address))
    return "interfaces", tuple(addresses)


def profile_xml(kind: str, addresses: tuple[str, ...]) -> str:
    """config/fastdds.xml for a policy: "interfaces" with ``addresses`` as the UDPv4 whitelist,
    "all" without the participant profile and the transports it names."""
    ET.register_namespace("", _NS)
    root = ET.parse(config_file("fastdds.xml")).getroot()
    if kind == "all":
        for tag in ("transport_descriptors", "participant"):
            for element in root.findall(f"{{{_NS}}}{tag}"):
                root.remove(element)
    else:
        whitelist = root.find(f".//{{{_NS}}}interfaceWhiteList")
        for element in list(whitelist):
            whitelist.remove(element)
        for address in addresses:
            ET.SubElement(whitelist, f"{{{_NS}}}address").text = address
    note = ET.Comment(f" written by arm_ros.transport from {config_file('fastdds.xml')} for "
                      f"{INTERFACES_VARIABLE}={','.join(addresses[1:]) or kind} ")
    root.insert(0, note)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def _private_dir() -> Path:
    """A directory only this user can write: the generated profile decides what the nodes
    expose, so it must not be a file another user could put in /tmp first."""
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    base = Path(runtime) if runtime and os.path.isdir(runtime) else Path(tempfile.gettempdir())
    path = base / f"arm_motion-{os.getuid()}"
    path.mkdir(mode=0o700, exist_ok=True)
    info = path.lstat()
    if not path.is_dir() or path.is_symlink() or info.st_uid != os.getuid() or \
            info.st_mode & 0o022:
        raise ValueError(f"{path}: expected a directory of this user's, writable by no one else")
    return path


def write_profile(kind: str, addresses: tuple[str, ...]) -> Path:
    """The profiles file of a generated policy, named after its content (written atomically,
    so processes starting at once can share it)."""
    text = profile_xml(kind, addresses)
    directory = _private_dir()
    path = directory / f"fastdds-{hashlib.sha256(text.encode()).hexdigest()[:12]}.xml"
    if not path.is_file() or path.read_text() != text:
        handle, scratch = tempfile.mkstemp(dir=directory, suffix=".xml")
        with os.fdopen(handle, "w") as out:
            out.write(text)
        os.replace(scratch, path)
    return path


def choose_profile(environ=os.environ) -> Policy:
    """Set ``FASTRTPS_DEFAULT_PROFILES_FILE`` in ``environ`` for the policy in force (unless the
    user gave a profiles file or another RMW) and return it. Call before rclpy.init: Fast
    DDS reads the file when the process creates its first participant."""
    rmw = environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if not rmw.startswith("rmw_fastrtps"):
        return Policy("other rmw", profiles_file=f"RMW_IMPLEMENTATION={rmw}")
    chosen = environ.get(CHOSEN_VARIABLE)
    for variable in PROFILES_VARIABLES:
        value = environ.get(variable)
        if value and not (variable == PROFILES_VARIABLES[0] and value == chosen):
            return Policy("user", profiles_file=f"{variable}={value}")
    kind, addresses = parse_interfaces(environ.get(INTERFACES_VARIABLE))
    path = config_file("fastdds.xml") if kind == "loopback" else write_profile(kind, addresses)
    environ[PROFILES_VARIABLES[0]] = environ[CHOSEN_VARIABLE] = str(path)
    return Policy(kind, addresses, str(path))


def use_fastdds_profile(environ=os.environ, node_name: str | None = None) -> Policy:
    """Point Fast DDS at the profile of the transport policy in force (loopback only unless
    ARM_MOTION_DDS_INTERFACES says otherwise; a profiles file the user set, or another RMW,
    is left alone) and return the policy. Call before rclpy.init. A bad
    ARM_MOTION_DDS_INTERFACES is one line on stderr and exit code 2."""
    try:
        return choose_profile(environ)
    except ValueError as error:
        print(f"[{node_name or 'arm_motion'}] error: {error}", file=sys.stderr, flush=True)
        raise SystemExit(2) from None
