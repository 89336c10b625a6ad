"""The closed loop of the simulator and controller cores in one process, without DDS.

``run_closed_loop`` does what the two nodes do in lockstep, step for step with the same
cores and the same integer-nanosecond clock, so a lockstep run over DDS reproduces it to
the last bit; ``command_delay=1`` applies each command one period late, as the realtime
mode does on an idle machine. Used by the tests, by the orchestrator's ``--transport
inproc`` and by sweeps.

Two engines run the same loop: ``compiled`` (the default; ``arm_sim.compiled``, the whole loop
in one numba function) and ``python`` (the loop below, step by step through the Plant and
Controller objects): the readable reference the compiled one is tested against.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arm_control.controller import Controller
from arm_control.reference import JointTrajectory
from arm_sim import compiled
from arm_sim.disturbance import Disturbance, FlangeWrench
from arm_sim.loop import SteppingPolicy
from arm_sim.plant import Plant, PlantDivergence, seconds, step_time_ns


ENGINES = ("compiled", "python")


@dataclass
class LoopResult:
    """Arrays per step k = 0..K-1 (K steps run): state and reference at t_k, torques over
    [t_k, t_k+1).

    t (K,) s; q (K, n) rad; qd (K, n) rad/s; tau_applied (K, n) N m (sat(command) +
    disturbance, what the plant integrated); tau_command (K, n) N m (the controller's
    output after saturation, computed from state k); q_d, qd_d, qdd_d (K, n) rad, rad/s,
    rad/s^2. q_final, qd_final: the state after the last step (at t = K / rate_hz).
    divergence: the PlantDivergence that ended the run early, or None.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau_applied: np.ndarray
    tau_command: np.ndarray
    q_d: np.ndarray
    qd_d: np.ndarray
    qdd_d: np.ndarray
    q_final: np.ndarray
    qd_final: np.ndarray
    divergence: PlantDivergence | None = None

    @property
    def e(self) -> np.ndarray:
        """Tracking error q_d - q, (K, n) rad."""
        return self.q_d - self.q


def run_closed_loop(plant_robot, controller_robot=None, *, law: str = "ctc", kp=None, kv=None,
                    trajectory: JointTrajectory | None = None, trajectory_start: float = 0.0,
                    rate_hz: float = 1000.0, duration: float = 1.0, initial_positions=None,
                    initial_velocities=None, integrator: str = "rk4", substeps: int = 1,
                    disturbance: Disturbance | None = None, wrench: FlangeWrench | None = None,
                    controller_knows_wrench: bool = False, gravity: bool = True,
                    command_delay: int = 0, hold: str = "zoh", start_tolerance: float = np.inf,
                    on_start_error: str = "accept", engine: str = "compiled") -> LoopResult:
    """Run plant and controller for ``duration`` s at ``rate_hz``; returns a LoopResult.

    plant_robot / controller_robot: ``arm_model.Robot`` of each side (controller default: the
    plant's). trajectory: followed from absolute sim time ``trajectory_start`` s (rounded to
    the nanosecond as a ROS stamp would be), or None to hold the first measured position.
    disturbance / wrench: the plant's inputs (see arm_sim.disturbance); the controller's CTC
    adds J^T F_e of the same wrench only when ``controller_knows_wrench``. command_delay: 0
    (lockstep: the command from state k acts over step k) or 1 (realtime-like: over step k+1,
    with zero torque over step 0). hold: ``zoh`` (the nodes' sampled loop) or ``continuous``
    (the law re-evaluated at every integrator stage, the paper's continuous-time Simulink
    set-up; rk4 only, no delay). start_tolerance / on_start_error: the controller's check of
    the trajectory's first point (default: none). A divergence ends the run early and is
    returned, not raised. engine: ``compiled`` (default; with ``dop853``, which only the
    Python loop has, the Python loop runs) or ``python``, the reference.
    """
    controller_robot = plant_robot if controller_robot is None else controller_robot
    n = plant_robot.n
    q0 = np.zeros(n) if initial_positions is None else initial_positions
    plant = Plant(plant_robot, q0, initial_velocities, rate_hz=rate_hz, integrator=integrator,
                  substeps=substeps, disturbance=disturbance, wrench=wrench)
    known = None
    if controller_knows_wrench and plant.wrench.active:
        known = plant.wrench.at
    controller = Controller(controller_robot, law, kp, kv, gravity=gravity, wrench=known,
                            start_tolerance=start_tolerance, on_start_error=on_start_error)
    if trajectory is not None:
        start = seconds(int(round(trajectory_start * 1e9)))
        controller.set_trajectory(trajectory, start, plant.q)
    policy = SteppingPolicy(plant, command_delay=command_delay)
    if hold not in ("zoh", "continuous"):
        raise ValueError(f"hold: expected 'zoh' or 'continuous', got {hold!r}")
    if hold == "continuous" and (command_delay or integrator != "rk4"):
        raise ValueError("hold: 'continuous' needs integrator 'rk4' and command_delay 0")
    if engine not in ENGINES:
        raise ValueError(f"engine: expected one of {list(ENGINES)}, got {engine!r}")
    steps = int(round(duration * rate_hz))
    if engine == "compiled" and integrator == "rk4":
        t, rows, q_final, qd_final, divergence = compiled.run_loop(
            plant, controller, steps, command_delay=command_delay, hold=hold,
            controller_knows_wrench=controller_knows_wrench)
        return LoopResult(t, *rows, q_final=q_final, qd_final=qd_final, divergence=divergence)

    law_of_state = (lambda s, q, qd: controller.update(s, q, qd).tau)
    t = np.empty(steps)
    rows = {key: np.empty((steps, n)) for key in
            ("q", "qd", "tau_applied", "tau_command", "q_d", "qd_d", "qdd_d")}
    divergence = None
    done = steps
    for k in range(steps):
        t_k = seconds(step_time_ns(k, rate_hz))
        q, qd = plant.q, plant.qd
        out = controller.update(t_k, q, qd)
        t[k] = t_k
        rows["q"][k] = q
        rows["qd"][k] = qd
        rows["tau_command"][k] = out.tau
        rows["q_d"][k] = out.q_d
        rows["qd_d"][k] = out.qd_d
        rows["qdd_d"][k] = out.qdd_d
        if hold == "continuous":
            try:
                rows["tau_applied"][k] = plant.step_continuous(law_of_state)
                continue
            except PlantDivergence as error:
                rows["tau_applied"][k] = plant.last_tau
                divergence = error
        else:
            outcome = policy.step(out.tau)  # every state is answered: no timeout in process
            rows["tau_applied"][k] = outcome.tau
            divergence = outcome.divergence
        if divergence is not None:
            done = k + 1
            break
    return LoopResult(t[:done], *(rows[key][:done] for key in
                                  ("q", "qd", "tau_applied", "tau_command", "q_d", "qd_d",
                                   "qdd_d")),
                      q_final=plant.q.copy(), qd_final=plant.qd.copy(), divergence=divergence)
