"""``arm_recorder``'s parameters: the schema the node declares, validates and documents.
None can change at run time but rclpy's use_sim_time. ROS-free, like the other nodes' schemas."""
from arm_ros import contract
from arm_ros.params import Param, use_sim_time

SCHEMA = (
    Param("topics", "str[]", [t.name for t in contract.RECORDED],
          "topics to record: the suite's by name (all it publishes by default), another as "
          "'/name:pkg/msg/Type' (reliable, volatile); /tf is written from /joint_states",
          nonblank=True, noun="a topic name ('/name' or '/name:pkg/msg/Type')",
          plural="topic names ('/name' or '/name:pkg/msg/Type')"),
    Param("output", "str", "",
          "bag directory to create (it must not exist); '' = bag-YYYYmmdd-HHMMSS in the working "
          "directory"),
    Param("flush_period", "float", 0.5,
          "the bag file is flushed this often: a SIGKILL loses at most the last period's "
          "messages (python -m arm_bag recover rebuilds the bag)", unit="s", low=0.0,
          low_open=True),
    Param("robot_description_file", "str", "",
          "the plant's robot YAML, whose URDF joints /tf carries; '' = config/robot.yaml"),
    use_sim_time("the clock of the bag's log times: false = the wall clock when the recorder "
                 "took each message, true = the latest /clock (0 before the first)"),
)
