"""config/fastdds.xml and the rule that points Fast DDS at it (nodeutil.use_fastdds_profile)."""
import xml.etree.ElementTree as ET

from arm_model import config_file
from arm_ros.nodeutil import use_fastdds_profile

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
    use_fastdds_profile(environ)
    assert environ == {"FASTRTPS_DEFAULT_PROFILES_FILE": shipped}
    for user in ({"FASTRTPS_DEFAULT_PROFILES_FILE": "/mine.xml"},
                 {"FASTDDS_DEFAULT_PROFILES_FILE": "/mine.xml"},
                 {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}):
        environ = dict(user)
        use_fastdds_profile(environ)
        assert environ == user
    environ = {"RMW_IMPLEMENTATION": "rmw_fastrtps_dynamic_cpp"}
    use_fastdds_profile(environ)
    assert environ["FASTRTPS_DEFAULT_PROFILES_FILE"] == shipped
