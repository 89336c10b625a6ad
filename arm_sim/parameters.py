"""``arm_simulator``'s parameters: the schema the node declares, validates and documents.
None can change at run time but rclpy's use_sim_time."""
from arm_sim.disturbance import DISTURBANCE_KINDS
from arm_sim.integrate import INTEGRATORS
from arm_sim.loop import DIVERGENCE_POLICIES, MODES, TIMEOUT_POLICIES
from arm_ros.params import READERS, Param, use_sim_time

SCHEMA = (
    Param("robot_description_file", "str", "", "the plant's robot YAML; '' = config/robot.yaml", loop=True),
    Param("scenario_file", "str", "scenarios/pick_place.yaml",
          "start the arm where this scenario starts (give the planner's scenario_file); '' = "
          "at zero", loop=True, follows="arm_planner.scenario_file"),
    Param("initial_positions", "float[]", [],
          "initial joint positions; [] = where scenario_file starts", unit="rad",
          per_joint=True, loop=True),
    Param("initial_velocities", "float[]", [], "initial joint velocities ([] = zeros)",
          unit="rad/s", per_joint=True, loop=True),
    Param("rate_hz", "float", 1000.0, "control rate: the period is T = 1 / rate_hz", unit="Hz",
          low=0.0, low_open=True, high=1e6, loop=True),
    Param("mode", "str", "lockstep",
          "lockstep (each step waits for the command that answers its state) | realtime (wall "
          "clock at rate_hz, newest command)", choices=MODES, loop=True),
    Param("duration", "float", 0.0, "sim time to run, then exit 0 (0 = forever)", unit="s",
          low=0.0, loop=True),
    Param("on_command_timeout", "str", "hold",
          "torque when no command comes in time: hold (the last one) | zero",
          choices=TIMEOUT_POLICIES, loop=True),
    Param("command_timeout", "float", 0.5,
          "lockstep: wall time to wait for an answer; realtime: oldest usable command",
          unit="s", low=0.0, low_open=True),
    Param("startup_timeout", "float", 30.0,
          "wall time to wait for a controller (and wait_for_readers) before stepping anyway",
          unit="s", low=0.0, low_open=True),
    Param("stop_on_command_timeout", "bool", False,
          "exit 1 after a command timeout instead of going on with on_command_timeout"),
    Param("wait_for_readers", "str[]", [],
          "start stepping once these nodes (a recorder) read /joint_states, besides the "
          "controller", **READERS),
    Param("integrator", "str", "rk4", "rk4 | dop853 (reference, slow)", choices=INTEGRATORS, loop=True),
    Param("substeps", "int", 1, "RK4 sub-steps per control period", low=1, high=10_000, loop=True),
    Param("divergence_velocity_factor", "float", 10.0,
          "diverged when |qd| exceeds this times the joint's velocity limit", low=1.0,
          low_open=True, loop=True),
    Param("on_divergence", "str", "freeze",
          "a step that would make the state non-finite or a joint pass the divergence bound is "
          "refused; then freeze (stay up: the arm is stopped where it is, at rest, and the "
          "next period steps from there; exit 1 at the duration) | exit (exit 1 at once)",
          choices=DIVERGENCE_POLICIES, loop=True),
    Param("publish_tf", "bool", True,
          "publish /tf live (one transform per URDF joint, as robot_state_publisher) while "
          "someone reads it; needs tf2_msgs (a ROS 2 install), else said once and off"),
    Param("stats_file", "str", "", "write the run's statistics here as JSON at exit ('' = no)"),
    Param("disturbance_type", "str", "none",
          "joint torque added to the command: none | step | sine | noise",
          choices=DISTURBANCE_KINDS, loop=True),
    Param("disturbance_magnitude", "float[]", [0.0] * 6,
          "amplitude per joint (standard deviation for noise)", unit="N m", per_joint=True, loop=True),
    Param("disturbance_start", "float", 0.0, "sim time the disturbance starts", unit="s",
          low=0.0, loop=True),
    Param("disturbance_frequency", "float", 0.0, "frequency of the sine", unit="Hz", low=0.0, loop=True),
    Param("disturbance_seed", "int", 0, "seed of the noise generator", low=0, loop=True),
    Param("wrench", "float[]", [0.0] * 6,
          "flange wrench F_e: [Fx, Fy, Fz, Mx, My, Mz], base frame, exerted by the flange on "
          "the environment", unit="N, N m", length=6, loop=True),
    Param("wrench_start", "float", 0.0, "sim time the wrench starts", unit="s", low=0.0, loop=True),
    Param("wrench_stop", "float", 0.0, "sim time it stops (0 = never)", unit="s", low=0.0, loop=True),
    use_sim_time("the simulator is /clock's source and paces its loop and timeouts on the "
                 "wall clock either way: leave it false (as Gazebo's server)"),
)
