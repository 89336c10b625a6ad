"""arm_ros.transport: which profiles file each ARM_MOTION_DDS_INTERFACES value selects, what
the shipped and generated profiles bind DDS to, and the line each node logs (ROS-free)."""
import os
import stat
import xml.etree.ElementTree as ET

import pytest

from arm_model import config_file
from arm_ros.transport import (CHOSEN_VARIABLE, INTERFACES_VARIABLE, choose_profile,
                               parse_interfaces)

NS = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
SHIPPED = str(config_file("fastdds.xml"))


def transports(path):
    """(useBuiltinTransports, {transport type: whitelist}) of a profile's default participant,
    or None when it has none; and the default writer's heartbeat in s."""
    root = ET.parse(path).getroot()
    writer = root.find("p:data_writer[@is_default_profile='true']", NS)
    period = writer.find("p:times/p:heartbeatPeriod", NS)
    heartbeat = int(period.find("p:sec", NS).text) + int(period.find("p:nanosec", NS).text) * 1e-9
    participants = root.findall("p:participant[@is_default_profile='true']", NS)
    if not participants:
        return None, heartbeat
    (participant,) = participants
    builtin = participant.find("p:rtps/p:useBuiltinTransports", NS).text
    descriptors = {d.find("p:transport_id", NS).text: d
                   for d in root.findall("p:transport_descriptors/p:transport_descriptor", NS)}
    used = {}
    for ref in participant.findall("p:rtps/p:userTransports/p:transport_id", NS):
        descriptor = descriptors[ref.text]
        used[descriptor.find("p:type", NS).text] = [
            a.text for a in descriptor.findall("p:interfaceWhiteList/p:address", NS)]
    return (builtin, used), heartbeat


def test_the_shipped_profile_binds_every_participant_to_loopback_and_shared_memory():
    participant, heartbeat = transports(SHIPPED)
    assert participant == ("false", {"UDPv4": ["127.0.0.1"], "SHM": []})
    assert heartbeat == 0.05


def test_loopback_is_the_default_and_its_line_says_so():
    for value in (None, "", "loopback", " loopback "):
        environ = {} if value is None else {INTERFACES_VARIABLE: value}
        policy = choose_profile(environ)
        assert environ["FASTRTPS_DEFAULT_PROFILES_FILE"] == SHIPPED
        assert (policy.kind, policy.addresses) == ("loopback", ("127.0.0.1",))
    assert policy.describe() == (
        f"DDS transport: loopback only (UDPv4 on 127.0.0.1 and shared memory, {SHIPPED}): no "
        f"other host can reach this node; ARM_MOTION_DDS_INTERFACES selects other interfaces")


def test_listed_addresses_join_loopback_in_the_whitelist_of_a_private_profile():
    environ = {INTERFACES_VARIABLE: "10.213.77.1, 192.168.7.20,10.213.77.1"}
    policy = choose_profile(environ)
    assert policy.kind == "interfaces"
    assert policy.addresses == ("127.0.0.1", "10.213.77.1", "192.168.7.20")
    path = environ["FASTRTPS_DEFAULT_PROFILES_FILE"]
    assert path == policy.profiles_file != SHIPPED
    participant, heartbeat = transports(path)
    assert participant == ("false", {"UDPv4": ["127.0.0.1", "10.213.77.1", "192.168.7.20"],
                                     "SHM": []})
    assert heartbeat == 0.05
    # what the nodes will expose is in a file only this user can change
    folder = stat.S_IMODE(os.stat(os.path.dirname(path)).st_mode)
    assert folder & 0o022 == 0
    assert policy.describe().startswith("DDS transport: UDPv4 on 127.0.0.1, 10.213.77.1, "
                                        "192.168.7.20 and shared memory")
    # the same value gives the same file
    again = {INTERFACES_VARIABLE: "10.213.77.1,192.168.7.20"}
    assert choose_profile(again).profiles_file == path


def test_all_means_the_builtin_transports_with_the_heartbeat_kept():
    environ = {INTERFACES_VARIABLE: "all"}
    policy = choose_profile(environ)
    participant, heartbeat = transports(environ["FASTRTPS_DEFAULT_PROFILES_FILE"])
    assert participant is None and heartbeat == 0.05
    assert policy.kind == "all" and "every interface" in policy.describe()


def test_the_users_profiles_file_always_wins_and_an_inherited_choice_does_not():
    for variable in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        environ = {variable: "/mine.xml", INTERFACES_VARIABLE: "all"}
        policy = choose_profile(environ)
        assert environ == {variable: "/mine.xml", INTERFACES_VARIABLE: "all"}
        assert policy.describe() == (f"DDS transport: your profiles file {variable}=/mine.xml "
                                     f"decides (ARM_MOTION_DDS_INTERFACES is not used)")
    # a child inherits its parent's choice: it is chosen again from the child's own setting
    parent = {}
    choose_profile(parent)
    child = dict(parent, **{INTERFACES_VARIABLE: "10.213.77.1"})
    assert choose_profile(child).kind == "interfaces"
    assert child["FASTRTPS_DEFAULT_PROFILES_FILE"] == child[CHOSEN_VARIABLE] != SHIPPED
    # ... but a file the user set after that is the user's
    user = dict(parent, FASTRTPS_DEFAULT_PROFILES_FILE="/mine.xml")
    assert choose_profile(user).kind == "user"
    other = {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp", INTERFACES_VARIABLE: "all"}
    assert choose_profile(other).kind == "other rmw" and "FASTRTPS_DEFAULT_PROFILES_FILE" \
        not in other


@pytest.mark.parametrize("value, bad", [("eth0", "eth0"), ("10.0.0.1,", ""),
                                        ("0.0.0.0", "0.0.0.0"), ("239.255.0.1", "239.255.0.1"),
                                        ("::1", "::1"), ("10.0.0.256", "10.0.0.256")])
def test_anything_else_is_an_error_naming_the_variable(value, bad):
    with pytest.raises(ValueError, match=f"ARM_MOTION_DDS_INTERFACES='{value}'.*'{bad}'"):
        parse_interfaces(value)


def test_arm_motion_run_hands_dds_interfaces_to_its_nodes_and_refuses_a_bad_one(
        tmp_path, monkeypatch, capsys):
    from arm_motion.cli import main
    monkeypatch.setenv(INTERFACES_VARIABLE, "loopback")  # and restored afterwards
    assert main(["run", "--scenario", "step", "--dds-interfaces", "eth0"]) == 2
    assert capsys.readouterr().err == (
        "arm-motion: error: ARM_MOTION_DDS_INTERFACES='eth0': expected 'loopback', 'all' or a "
        "comma list of this machine's IPv4 addresses, got 'eth0'\n")
    assert os.environ[INTERFACES_VARIABLE] == "loopback"
    # the children of a run get the orchestrator's environment (processes.ros_environment)
    assert main(["run", "--scenario", "step", "--transport", "inproc", "--no-plots", "--quiet",
                 "--out", str(tmp_path / "run"), "--dds-interfaces", "192.168.7.20"]) == 0
    from arm_motion.processes import ros_environment
    assert ros_environment(7)[INTERFACES_VARIABLE] == "192.168.7.20"
