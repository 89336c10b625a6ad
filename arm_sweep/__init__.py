"""Sweeps: many in-process runs of the closed loop from one spec, on Dask, as one table.

``arm-motion sweep SPEC.yaml --out DIR`` (or ``arm_sweep.sweep(spec, out, client=None)``) expands the spec into runs, runs each with the
compiled loop (``arm_loop.run_closed_loop``) on a Dask cluster (an embedded
``LocalCluster`` on 127.0.0.1, one worker process per core, or ``--scheduler tcp://HOST:PORT``),
and writes one row per run to ``DIR/results.parquet`` as tasks complete (an atomic rewrite at
most every second, so the file is always whole), plus ``DIR/spec.yaml`` as given.

The spec (SI units and radians; keys ending in ``_deg`` are degrees)::

    base:                       # every run's settings; any axis below may be set here too
      scenario: step            # name in config/scenarios/ or a file
      robot: robot.yaml         # the plant's description (default config/robot.yaml)
      controller_robot: ...     # the controller's nominal model (default: the plant's file)
      mode: lockstep            # lockstep (command_delay 0) | realtime (command_delay 1)
      points_per_segment: 10    # Cartesian via points per segment
      duration: 2.0             # s of sim time (default: the scenario's duration)
    grid:                       # full product of the lists, in this order
      kv: [20.0, 60.0, 150.0]   # a scalar applies to every joint; a list of n is per joint
      rate_hz: [250.0, 1000.0]
    sample:                     # n quasi-random points in ranges, crossed with each grid point
      {method: sobol, n: 64, seed: 1, ranges: {mass_scale: [0.7, 1.3], payload_kg: [0.0, 2.0]}}

Axes (in ``base``, as a ``grid`` list, or, for a scalar, a ``sample`` range):
``law`` (ctc | pdg); ``kp``, ``kv`` (>= 0, scalar or per joint), or ``wn`` (rad/s) and
``zeta`` giving Kp = wn^2, Kv = 2 zeta wn; ``gravity_compensation`` (PD+G's G); ``rate_hz``;
``command_delay`` (0 lockstep, 1 realtime-like); ``spline`` (clamped | natural); ``hold``
(zoh | continuous); ``substeps``; ``mass_scale`` (the controller model's error: each link's
mass and inertia tensor times this, scalar or per link); ``payload_kg`` (a mass at the flange,
F_e = [0, 0, m g, 0, 0, 0]) and ``payload_known`` (the controller's CTC is told the flange
wrench, payload and ``wrench`` together); ``wrench`` (6 values, N and N m, base frame, flange on
environment); ``disturbance`` (none | step | sine | noise) with ``disturbance_magnitude``
(N m, std dev for noise; scalar or per joint), ``disturbance_frequency`` (Hz),
``disturbance_start`` (s), ``disturbance_seed``; ``viscous``, ``coulomb`` (the plant's friction,
N m s/rad and N m, scalar or per joint; the controller's model keeps its own);
``effort_limits`` (true: the robot descriptions' effort limits, false: none on the plant nor
on the controller's model, the loop as the paper's model has it).

Each row: one column per grid or sample axis, ``run_index`` (position in the expansion),
``run_key`` (a hash of the run's full settings), ``steps``, ``wall_s`` (the closed loop's own
wall time), ``diverged``, ``diverged_at_s``, per joint ``rms_deg_<joint>``, ``max_deg_<joint>``,
``final_deg_<joint>``, ``max_torque_<joint>``, the flange errors ``flange_position_rms_m``,
``flange_position_max_m``, ``flange_orientation_rms_deg``, ``flange_orientation_max_deg``, and
``error`` (empty, the divergence, or the exception that ended the run). A run ends at its
first divergence (the plant's ``on_divergence: exit``), where a node would freeze.
"""
from arm_sweep.cluster import SPEC, SweepSummary, group_runs, local_cluster, report, sweep
from arm_sweep.runs import Run, build, gains_of, run_key, run_one
from arm_sweep.spec import AXES, BASE_ONLY, Spec, SpecError, load_spec, parse_spec, resolve
from arm_sweep.table import RESULTS, read_results

__all__ = ["AXES", "BASE_ONLY", "RESULTS", "SPEC", "Run", "Spec", "SpecError", "SweepSummary",
           "build", "gains_of", "group_runs", "load_spec", "local_cluster", "parse_spec",
           "read_results", "report", "resolve", "run_key", "run_one", "sweep"]
