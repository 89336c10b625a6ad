# ROS 2 parameter file of the suite (ros2 run ... --ros-args --params-file config/gains.yaml).
# SI units and radians. Paths are absolute or relative to this config/ folder; "" = default.
arm_planner:
  ros__parameters:
    scenario_file: scenarios/pick_place.yaml
    spline: clamped
    points_per_segment: 10
    robot_description_file: ""
    start_delay: 0.0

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
