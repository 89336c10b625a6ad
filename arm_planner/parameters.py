"""``arm_planner``'s parameters: the schema the node declares, validates and documents."""
from arm_control.controller import STAMP_HORIZON
from arm_planner.spline import SPLINE_TYPES
from arm_ros.params import READERS, Param, use_sim_time

SCHEMA = (
    Param("scenario_file", "str", "scenarios/pick_place.yaml",
          "scenario YAML (see the file rule) or a bare name (step); '' = serve replans only", loop=True),
    Param("spline", "str", "clamped",
          "clamped (at rest at both ends) | natural (the paper's: zero end accelerations)",
          choices=SPLINE_TYPES, loop=True),
    Param("points_per_segment", "int", 10, "via-point steps per Cartesian segment", low=1,
          high=10_000, loop=True),
    Param("robot_description_file", "str", "", "robot YAML; '' = config/robot.yaml", loop=True, follows="arm_controller.robot_description_file"),
    Param("start_delay", "float", 0.0,
          "the scenario's time zero: its trajectory's header.stamp (0 = start on receipt, as "
          "joint_trajectory_controller); the controller rejects a stamp more than "
          f"{STAMP_HORIZON:g} s after its sim time", unit="s", low=0.0, high=STAMP_HORIZON,
          loop=True),
    Param("replan_lead", "float", 0.1,
          "a replan starts this long after the /joint_states stamp it plans from", unit="s",
          low=0.0, high=STAMP_HORIZON),
    Param("state_timeout", "float", 1.0,
          "a replan waits this long for /joint_states, then is rejected", unit="s", low=0.0,
          low_open=True),
    Param("wait_for_readers", "str[]", [],
          "publish the scenario once these nodes (a recorder) read the trajectory and the "
          "planned path ([] = at once)", **READERS),
    use_sim_time("it stamps trajectories with the states' sim time, and waits (wait_for_readers, "
                 "state_timeout) on the wall clock, either way"),
)
