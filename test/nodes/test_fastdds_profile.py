"""config/fastdds.xml and the rule that points Fast DDS at it (transport.use_fastdds_profile,
over arm_ros.transport.choose_profile; the policies themselves: test/security)."""
import subprocess
import sys
import xml.etree.ElementTree as ET

from arm_model import config_file
from arm_ros.transport import use_fastdds_profile

NS = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def test_profile_sets_a_50_ms_heartbeat_on_the_default_writer():
    root = ET.parse(config_file("fastdds.xml")).getroot()
    writers = root.findall("p:data_writer", NS)
    assert [w.get("is_default_profile") for w in writers] == ["true"]
    period = writers[0].find("p:times/p:heartbeatPeriod", NS)
    seconds = int(period.find("p:sec", NS).text) + int(period.find("p:nanosec", NS).text) * 1e-9
    assert seconds == 0.05


def test_profile_is_used_unless_the_user_chose_one_or_another_rmw():
    shipped = str(config_file("fastdds.xml"))
    environ = {}
    policy = use_fastdds_profile(environ)
    assert environ["FASTRTPS_DEFAULT_PROFILES_FILE"] == shipped and policy.kind == "loopback"
    for user in ({"FASTRTPS_DEFAULT_PROFILES_FILE": "/mine.xml"},
                 {"FASTDDS_DEFAULT_PROFILES_FILE": "/mine.xml"},
                 {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}):
        environ = dict(user)
        use_fastdds_profile(environ)
        assert environ == user
    environ = {"RMW_IMPLEMENTATION": "rmw_fastrtps_dynamic_cpp"}
    use_fastdds_profile(environ)
    assert environ["FASTRTPS_DEFAULT_PROFILES_FILE"] == shipped


def test_a_bad_interfaces_value_stops_a_node_with_one_line_before_ros_starts(tmp_path):
    env = {"ARM_MOTION_DDS_INTERFACES": "eth0", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "PATH": "/usr/bin:/bin"}
    done = subprocess.run([sys.executable, "-m", "arm_sim.node"], env=env, capture_output=True,
                          text=True, timeout=60, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip() == (
        "[arm_simulator] error: ARM_MOTION_DDS_INTERFACES='eth0': expected 'loopback', 'all' "
        "or a comma list of this machine's IPv4 addresses, got 'eth0'")
