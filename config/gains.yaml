# ROS 2 parameter file of the suite, generated from the nodes' schemas
# (python -m arm_motion.schemas gains > config/gains.yaml; test/test_architecture.py
# holds it to them): every parameter with its default. SI units and radians;
# file parameters follow one rule: '' = the default, absolute as given, relative
# against config/ if the file is there, else against the working directory.
#   ros2 run arm_motion <node> --ros-args --params-file config/gains.yaml

arm_planner:
  ros__parameters:
    # scenario YAML (see the file rule) or a bare name (step); '' = serve replans only
    scenario_file: scenarios/pick_place.yaml
    # clamped (at rest at both ends) | natural (the paper's: zero end accelerations)
    spline: clamped
    # via-point steps per Cartesian segment; [1, 10000]
    points_per_segment: 10
    # robot YAML; '' = config/robot.yaml
    robot_description_file: ""
    # the scenario's time zero: its trajectory's header.stamp (0 = start on receipt, as
    #   joint_trajectory_controller); the controller rejects a stamp more than 3600 s after its
    #   sim time; [s]; [0, 3600]
    start_delay: 0.0
    # a replan starts this long after the /joint_states stamp it plans from; [s]; [0, 3600]
    replan_lead: 0.1
    # a replan waits this long for /joint_states, then is rejected; [s]; (0, inf]
    state_timeout: 1.0
    # publish the scenario once these nodes (a recorder) read the trajectory and the planned
    #   path ([] = at once)
    wait_for_readers: []
    # the node's clock is /clock's sim time (false: the system clock), as in any rclpy node; it
    #   stamps trajectories with the states' sim time, and waits (wait_for_readers,
    #   state_timeout) on the wall clock, either way; run time
    use_sim_time: false

arm_controller:
  ros__parameters:
    # the controller's own robot YAML (give a wrong one on purpose); '' = config/robot.yaml
    robot_description_file: ""
    # ctc (eq. 42) | pdg (eq. 44); run time
    control_law: ctc
    # proportional gains: CTC Kp = w^2 (1/s^2), PD+G N m/rad; a change must keep the sampled
    #   loop stable; [1/s^2 | N m/rad]; [0, 1e+06]; run time
    kp: [900.0, 900.0, 900.0, 900.0, 900.0, 900.0]
    # derivative gains: CTC Kv = 2 w (1/s), PD+G N m s/rad; a change must keep the sampled loop
    #   stable; [1/s | N m s/rad]; [0, 10000]; run time
    kv: [60.0, 60.0, 60.0, 60.0, 60.0, 60.0]
    # order of the commands and controller-state arrays: a permutation of the model's joints
    joints: [joint1, joint2, joint3, joint4, joint5, joint6]
    # PD+G's G(q) term (false = plain PD); run time
    gravity_compensation: true
    # publish /arm_controller/controller_state/{reference,error,output}; run time
    publish_state: true
    # no command before the first trajectory
    wait_for_trajectory: false
    # answer states only once these nodes (a recorder) read the commands and the controller-
    #   state topics, besides the simulator ([] = the simulator only)
    wait_for_readers: []
    # wall time without a valid /joint_states after which the controller says it has stopped
    #   commanding (0 = never); [s]; [0, inf]
    state_timeout: 1.0
    # largest accepted gap between a trajectory's first point and the measured position; [rad];
    #   [0, inf]
    start_tolerance: 0.1
    # accept (with a warning) | reject a trajectory that starts farther than start_tolerance
    on_start_error: accept
    # the loop's rate, for the sampled-stability check; [Hz]; (0, 1e+06]
    rate_hz: 1000.0
    # lockstep | realtime (the command acts one period late): for the sampled-stability check
    loop_mode: lockstep
    # at start, warn | refuse (exit 2) when the gains make the sampled loop unstable (PD+G's Kv
    #   T / B_ii bound); a run-time change beyond it is always refused
    on_sampling_bound: warn
    # flange wrench F_e that CTC's N includes: [Fx, Fy, Fz, Mx, My, Mz], base frame, exerted by
    #   the flange on the environment (zeros = not told); [N, N m]
    wrench: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # sim time the told wrench starts; [s]; [0, inf]
    wrench_start: 0.0
    # sim time it stops (0 = never); [s]; [0, inf]
    wrench_stop: 0.0
    # the node's clock is /clock's sim time (false: the system clock), as in any rclpy node; the
    #   controller takes sim time from the states' stamps, and state_timeout is wall time,
    #   either way; run time
    use_sim_time: false

arm_simulator:
  ros__parameters:
    # the plant's robot YAML; '' = config/robot.yaml
    robot_description_file: ""
    # start the arm where this scenario starts (give the planner's scenario_file); '' = at zero
    scenario_file: scenarios/pick_place.yaml
    # initial joint positions; [] = where scenario_file starts; [rad]
    initial_positions: []
    # initial joint velocities ([] = zeros); [rad/s]
    initial_velocities: []
    # control rate: the period is T = 1 / rate_hz; [Hz]; (0, 1e+06]
    rate_hz: 1000.0
    # lockstep (each step waits for the command that answers its state) | realtime (wall clock
    #   at rate_hz, newest command)
    mode: lockstep
    # sim time to run, then exit 0 (0 = forever); [s]; [0, inf]
    duration: 0.0
    # torque when no command comes in time: hold (the last one) | zero
    on_command_timeout: hold
    # lockstep: wall time to wait for an answer; realtime: oldest usable command; [s]; (0, inf]
    command_timeout: 0.5
    # wall time to wait for a controller (and wait_for_readers) before stepping anyway; [s]; (0,
    #   inf]
    startup_timeout: 30.0
    # exit 1 after a command timeout instead of going on with on_command_timeout
    stop_on_command_timeout: false
    # start stepping once these nodes (a recorder) read /joint_states, besides the controller
    wait_for_readers: []
    # rk4 | dop853 (reference, slow)
    integrator: rk4
    # RK4 sub-steps per control period; [1, 10000]
    substeps: 1
    # diverged when |qd| exceeds this times the joint's velocity limit; (1, inf]
    divergence_velocity_factor: 10.0
    # a step that would make the state non-finite or a joint pass the divergence bound is
    #   refused; then freeze (stay up: the arm is stopped where it is, at rest, and the next
    #   period steps from there; exit 1 at the duration) | exit (exit 1 at once)
    on_divergence: freeze
    # publish /tf live (one transform per URDF joint, as robot_state_publisher) while someone
    #   reads it; needs tf2_msgs (a ROS 2 install), else said once and off
    publish_tf: true
    # write the run's statistics here as JSON at exit ('' = no)
    stats_file: ""
    # joint torque added to the command: none | step | sine | noise
    disturbance_type: none
    # amplitude per joint (standard deviation for noise); [N m]
    disturbance_magnitude: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # sim time the disturbance starts; [s]; [0, inf]
    disturbance_start: 0.0
    # frequency of the sine; [Hz]; [0, inf]
    disturbance_frequency: 0.0
    # seed of the noise generator; [0, inf]
    disturbance_seed: 0
    # flange wrench F_e: [Fx, Fy, Fz, Mx, My, Mz], base frame, exerted by the flange on the
    #   environment; [N, N m]
    wrench: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # sim time the wrench starts; [s]; [0, inf]
    wrench_start: 0.0
    # sim time it stops (0 = never); [s]; [0, inf]
    wrench_stop: 0.0
    # the node's clock is /clock's sim time (false: the system clock), as in any rclpy node; the
    #   simulator is /clock's source and paces its loop and timeouts on the wall clock either
    #   way: leave it false (as Gazebo's server); run time
    use_sim_time: false

arm_recorder:
  ros__parameters:
    # topics to record: the suite's by name (all it publishes by default), another as
    #   '/name:pkg/msg/Type' (reliable, volatile); /tf is written from /joint_states
    topics: [/joint_states, /clock, /effort_controller/commands,
      /arm_controller/joint_trajectory, /arm_controller/controller_state/reference,
      /arm_controller/controller_state/error, /arm_controller/controller_state/output,
      /arm_planner/planned_path, /robot_description, /tf]
    # bag directory to create (it must not exist); '' = bag-YYYYmmdd-HHMMSS in the working
    #   directory
    output: ""
    # the bag file is flushed this often: a SIGKILL loses at most the last period's messages
    #   (python -m arm_bag recover rebuilds the bag); [s]; (0, inf]
    flush_period: 0.5
    # the plant's robot YAML, whose URDF joints /tf carries; '' = config/robot.yaml
    robot_description_file: ""
    # the node's clock is /clock's sim time (false: the system clock), as in any rclpy node; the
    #   clock of the bag's log times: false = the wall clock when the recorder took each
    #   message, true = the latest /clock (0 before the first); run time
    use_sim_time: false
