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
    wait_for_readers: []           # publish the plan once these nodes read it ([] = at once)

arm_controller:
  ros__parameters:
    control_law: ctc               # ctc (eq. 42) | pdg (eq. 44)
    # CTC: Kp = w^2 (1/s^2), Kv = 2 w (1/s), w = 30 rad/s critically damped (paper sec. 5);
    # PD+G: the same numbers act as N m/rad and N m s/rad on each joint's own inertia
    kp: [900.0, 900.0, 900.0, 900.0, 900.0, 900.0]
    kv: [60.0, 60.0, 60.0, 60.0, 60.0, 60.0]
    robot_description_file: ""     # the controller's own model: give a wrong one on purpose
    joints: [joint1, joint2, joint3, joint4, joint5, joint6]   # order of the commands
    gravity_compensation: true     # PD+G's G(q) term (false = plain PD)
    publish_state: true            # /arm_controller/controller_state/{reference,error,output}
    wait_for_trajectory: false     # true: no command before the first trajectory
    wait_for_readers: []           # answer once these nodes (a recorder) read the commands
    state_timeout: 1.0             # s without a valid /joint_states: stop commanding, say so
    start_tolerance: 0.1           # rad, first trajectory point vs measured position
    on_start_error: accept         # accept (logged warning) | reject
    rate_hz: 1000.0                # the loop's rate and mode, for PD+G's sampled stability
    loop_mode: lockstep            #   check Kv T / B_ii < 2 (lockstep) or < 1 (realtime)
    on_sampling_bound: warn        # warn | refuse (exit 2)
    wrench: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # N, N m, base frame, flange on environment,
    wrench_start: 0.0              #   that CTC's N includes (zeros = not told); s
    wrench_stop: 0.0               # s, 0 = never

arm_simulator:
  ros__parameters:
    rate_hz: 1000.0                # control period T = 1 / rate_hz
    mode: lockstep                 # lockstep | realtime
    initial_positions: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # rad (initial_velocities: rad/s)
    duration: 0.0                  # s of sim time, 0 = forever; exits 0 when reached
    on_command_timeout: hold       # hold (last torque) | zero
    command_timeout: 0.5           # s: lockstep wait per step; realtime oldest usable command
    startup_timeout: 30.0          # s: lockstep wait for the answer to step 0
    stop_on_command_timeout: false # true: exit 2 on a timeout instead of going on
    wait_for_readers: []           # start once these nodes (a recorder) read /joint_states
    robot_description_file: ""     # the plant's model
    integrator: rk4                # rk4 | dop853 (reference, slow)
    substeps: 1                    # RK4 sub-steps per period
    divergence_velocity_factor: 10.0   # diverged when |qd| > this x the velocity limit
    on_divergence: exit            # exit (code 1) | freeze (stay up, stop stepping)
    stats_file: ""                 # JSON run statistics at exit ("" = none)
    disturbance_type: none         # none | step | sine | noise (torque added to the command)
    disturbance_magnitude: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # N m (std dev for noise)
    disturbance_start: 0.0         # s
    disturbance_frequency: 0.0     # Hz (sine)
    disturbance_seed: 0            # noise generator seed
    wrench: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # flange wrench F_e: N, N m, base frame,
    wrench_start: 0.0              #   exerted by the flange on the environment; s
    wrench_stop: 0.0               # s, 0 = never
