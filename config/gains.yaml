# ROS 2 parameter file of the suite (ros2 run ... --ros-args --params-file config/gains.yaml).
# SI units and radians. Paths are absolute or relative to this config/ folder; "" = default.
arm_planner:
  ros__parameters:
    scenario_file: scenarios/pick_place.yaml   # or a bare name (step); "" = replans only
    spline: clamped                # clamped (at rest at both ends) | natural (paper: qdd = 0)
    points_per_segment: 10         # via-point steps per Cartesian segment
    robot_description_file: ""
    start_delay: 0.0               # s, sim time of the initial trajectory's time zero
    replan_lead: 0.1               # s, a replan starts this long after the /joint_states it uses
    state_timeout: 1.0             # s, a replan waits this long for /joint_states, then rejects

arm_controller:
  ros__parameters:
    control_law: ctc
    kp: [900.0, 900.0, 900.0, 900.0, 900.0, 900.0]
    kv: [60.0, 60.0, 60.0, 60.0, 60.0, 60.0]
    robot_description_file: ""

arm_simulator:
  ros__parameters:
    rate_hz: 1000.0
    mode: lockstep
    initial_positions: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    duration: 0.0
    on_command_timeout: hold
    robot_description_file: ""
