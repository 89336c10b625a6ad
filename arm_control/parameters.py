"""``arm_controller``'s parameters: the schema the node declares, validates and documents."""
from arm_control.controller import START_POLICIES
from arm_control.laws import KP_MAX, KP_PAPER, KV_MAX, KV_PAPER, LAWS, MODES
from arm_ros.params import READERS, Param, use_sim_time

JOINTS = [f"joint{i}" for i in range(1, 7)]
BOUND_POLICIES = ("warn", "refuse")

SCHEMA = (
    Param("robot_description_file", "str", "",
          "the controller's own robot YAML (give a wrong one on purpose); '' = config/robot.yaml", loop=True),
    Param("control_law", "str", "ctc", "ctc (eq. 42) | pdg (eq. 44)", choices=LAWS,
          runtime=True, loop=True),
    Param("kp", "float[]", [KP_PAPER] * 6,
          "proportional gains: CTC Kp = w^2 (1/s^2), PD+G N m/rad; a change must keep the "
          "sampled loop stable", unit="1/s^2 | N m/rad", low=0.0, high=KP_MAX, per_joint=True,
          runtime=True, noun="a gain", plural="gains", loop=True),
    Param("kv", "float[]", [KV_PAPER] * 6,
          "derivative gains: CTC Kv = 2 w (1/s), PD+G N m s/rad; a change must keep the "
          "sampled loop stable", unit="1/s | N m s/rad", low=0.0, high=KV_MAX, per_joint=True,
          runtime=True, noun="a gain", plural="gains", loop=True),
    Param("joints", "str[]", JOINTS,
          "order of the commands and controller-state arrays: a permutation of the model's "
          "joints"),
    Param("gravity_compensation", "bool", True, "PD+G's G(q) term (false = plain PD)",
          runtime=True, loop=True),
    Param("publish_state", "bool", True,
          "publish /arm_controller/controller_state/{reference,error,output}", runtime=True),
    Param("wait_for_trajectory", "bool", False, "no command before the first trajectory"),
    Param("wait_for_readers", "str[]", [],
          "answer states only once these nodes (a recorder) read the commands and the "
          "controller-state topics, besides the simulator ([] = the simulator only)", **READERS),
    Param("state_timeout", "float", 1.0,
          "wall time without a valid /joint_states after which the controller says it has "
          "stopped commanding (0 = never)", unit="s", low=0.0),
    Param("start_tolerance", "float", 0.1,
          "largest accepted gap between a trajectory's first point and the measured position",
          unit="rad", low=0.0, allow_inf=True, loop=True),
    Param("on_start_error", "str", "accept",
          "accept (with a warning) | reject a trajectory that starts farther than "
          "start_tolerance", choices=START_POLICIES, loop=True),
    Param("rate_hz", "float", 1000.0, "the loop's rate, for the sampled-stability check",
          unit="Hz", low=0.0, low_open=True, high=1e6, loop=True, follows="arm_simulator.rate_hz"),
    Param("loop_mode", "str", "lockstep",
          "lockstep | realtime (the command acts one period late): for the sampled-stability "
          "check", choices=MODES, loop=True, follows="arm_simulator.mode"),
    Param("on_sampling_bound", "str", "warn",
          "at start, warn | refuse (exit 2) when the gains make the sampled loop unstable (PD+G's "
          "Kv T / B_ii bound); a run-time change beyond it is always refused",
          choices=BOUND_POLICIES, loop=True),
    Param("wrench", "float[]", [0.0] * 6,
          "flange wrench F_e that CTC's N includes: [Fx, Fy, Fz, Mx, My, Mz], base frame, "
          "exerted by the flange on the environment (zeros = not told)", unit="N, N m",
          length=6, loop=True),
    Param("wrench_start", "float", 0.0, "sim time the told wrench starts", unit="s", low=0.0, loop=True),
    Param("wrench_stop", "float", 0.0, "sim time it stops (0 = never)", unit="s", low=0.0, loop=True),
    use_sim_time("the controller takes sim time from the states' stamps, and state_timeout is "
                 "wall time, either way"),
)
