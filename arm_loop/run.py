"""The closed loop of the simulator and controller cores in one process, without DDS.

``run_closed_loop(settings, trajectory)`` does what the two nodes do in lockstep, step for
step with the same cores and the same integer-nanosecond clock, so a lockstep run over DDS
reproduces it to the last bit; in realtime mode each command acts one period late, as on an
idle machine. Its settings are one ``LoopSettings`` (``arm_loop.settings``), the value the
orchestrator and the sweep build too. Used by the tests, by the orchestrator's
``--transport inproc`` and by sweeps.

Two engines run the same loop: ``compiled`` (the default; ``arm_sim.compiled``, the whole loop
in one numba function) and ``python`` (the loop below, step by step through the Plant and
Controller objects): the readable reference the compiled one is tested against.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arm_control.controller import Controller
from arm_control.reference import JointTrajectory, TrajectoryError
from arm_loop.settings import LoopSettings, SettingsError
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
    rad/s^2. q_final, qd_final: the state after the last step (at t = K / rate_hz, one period
    after the last row: the simulator node publishes the row at t = duration and stops).
    divergence: the first PlantDivergence, the step the plant refused, or None; frozen: the
    refused periods (``on_divergence: freeze``: the arm was stopped where it was, at rest,
    and the run goes on; with ``exit`` the run ends at the divergence, its last row that
    step's).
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
    frozen: int = 0

    @property
    def e(self) -> np.ndarray:
        """Tracking error q_d - q, (K, n) rad."""
        return self.q_d - self.q


def check(settings: LoopSettings, trajectory: JointTrajectory | None = None,
          trajectory_start: float = 0.0) -> list[str]:
    """What the controller node would say at start of this run, before any step: warnings
    (gains beyond the sampled bound under ``on_sampling_bound: warn``, a trajectory accepted
    far from the start), or SettingsError for what it would refuse."""
    return _build(settings, trajectory, trajectory_start)[3]


def _build(settings: LoopSettings, trajectory, trajectory_start: float):
    """(Plant, Controller with its trajectory set, the told FlangeWrench or None, warnings)."""
    p, c = settings.plant, settings.controller
    warnings = settings.sampling_problems()
    if warnings and c.on_sampling_bound == "refuse":
        raise SettingsError(f"controller.on_sampling_bound: refuse: {warnings[0]}")
    n = p.robot.n
    plant = Plant(p.robot, p.initial_positions or np.zeros(n), p.initial_velocities or None,
                  rate_hz=p.rate_hz, integrator=p.integrator, substeps=p.substeps,
                  disturbance=Disturbance(p.disturbance_type, p.disturbance_magnitude,
                                          p.disturbance_start, p.disturbance_frequency,
                                          p.disturbance_seed, n=n),
                  wrench=FlangeWrench(p.wrench, p.wrench_start, p.wrench_stop),
                  velocity_factor=p.divergence_velocity_factor)
    told = FlangeWrench(c.wrench, c.wrench_start, c.wrench_stop)
    told = told if told.active else None
    controller = Controller(c.robot, c.control_law, c.kp, c.kv,
                            gravity=c.gravity_compensation,
                            wrench=None if told is None else told.at,
                            start_tolerance=c.start_tolerance, on_start_error=c.on_start_error)
    if trajectory is not None:
        start = seconds(int(round(trajectory_start * 1e9)))
        try:
            warning = controller.set_trajectory(trajectory, start, plant.q)
        except TrajectoryError as error:
            raise SettingsError(f"controller: the trajectory is refused: {error}") from None
        if warning:
            warnings.append(warning)
    return plant, controller, told, warnings


def run_closed_loop(settings: LoopSettings, trajectory: JointTrajectory | None = None, *,
                    trajectory_start: float = 0.0, engine: str = "compiled") -> LoopResult:
    """Run the closed loop that ``settings`` describe; returns a LoopResult of
    ``settings.steps`` states (t = 0 .. plant.duration, as the simulator node publishes).

    trajectory: followed from absolute sim time ``trajectory_start`` s (rounded to the
    nanosecond as a ROS stamp would be; 0 = the first state's time, as a trajectory stamped
    0 is followed), or None to hold the first measured position. Every state is answered in
    process, so the command-timeout policy never acts; a divergence is returned, not raised:
    with ``on_divergence: freeze`` the arm is stopped where it is at each refused step and the
    run goes on, as the simulator node does; with ``exit`` it ends there. With
    ``plant.mode`` realtime each command acts one period late (zero torque over step 0), as
    the realtime mode does on an idle machine. engine: ``compiled`` (default; with
    ``dop853``, which only the Python loop has, the Python loop runs) or ``python``, the
    reference. Raises SettingsError when the controller's trajectory check or its sampled-
    stability check (``on_sampling_bound: refuse``) refuses, as the controller node would.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine: expected one of {list(ENGINES)}, got {engine!r}")
    plant, controller, told, _ = _build(settings, trajectory, trajectory_start)
    p = settings.plant
    n = p.robot.n
    delay = settings.command_delay
    policy = SteppingPolicy(plant, p.on_command_timeout, command_delay=delay,
                            on_divergence=p.on_divergence)
    continuous = settings.hold == "continuous"
    steps = settings.steps
    if engine == "compiled" and p.integrator == "rk4":
        t, rows, q_final, qd_final, divergence, frozen = compiled.run_loop(
            plant, controller, steps, command_delay=delay, hold=settings.hold,
            told_wrench=told, freeze=p.on_divergence == "freeze")
        return LoopResult(t, *rows, q_final=q_final, qd_final=qd_final, divergence=divergence,
                          frozen=frozen)

    law_of_state = (lambda s, q, qd: controller.update(s, q, qd).tau)
    t = np.empty(steps)
    rows = {key: np.empty((steps, n)) for key in
            ("q", "qd", "tau_applied", "tau_command", "q_d", "qd_d", "qdd_d")}
    done = steps
    for k in range(steps):
        t_k = seconds(step_time_ns(k, p.rate_hz))
        q, qd = plant.q, plant.qd
        out = controller.update(t_k, q, qd)
        t[k] = t_k
        rows["q"][k] = q
        rows["qd"][k] = qd
        rows["tau_command"][k] = out.tau
        rows["q_d"][k] = out.q_d
        rows["qd_d"][k] = out.qd_d
        rows["qdd_d"][k] = out.qdd_d
        # every state is answered: no timeout in process
        outcome = policy.step_continuous(law_of_state) if continuous else policy.step(out.tau)
        rows["tau_applied"][k] = outcome.tau
        if outcome.divergence is not None and not outcome.frozen:
            done = k + 1
            break
    return LoopResult(t[:done], *(rows[key][:done] for key in
                                  ("q", "qd", "tau_applied", "tau_command", "q_d", "qd_d",
                                   "qdd_d")),
                      q_final=plant.q.copy(), qd_final=plant.qd.copy(),
                      divergence=policy.divergence, frozen=policy.frozen)
