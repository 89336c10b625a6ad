"""``arm-motion compare``: the paper's results (sec. 6) beside ours, one table per test, degrees.

Runs the step test and the pick-and-place with CTC and PD+G (pick-and-place with both spline
types: the paper's natural spline and our default clamped one) and writes
``<out>/report.md`` with the tables and each run's plots in ``<out>/<run>/``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from arm_model import config_file
from arm_motion import orchestrator

# The paper's figures, deg, joints 1..6 (magnitudes; sec. 6 and the abstract).
PAPER = {
    ("step", "ctc"): ("settling error", [2.5e-14, 4.4e-14, 5.0e-14, 4.7e-14, 3.9e-14, 4.6e-14]),
    ("step", "pdg"): ("RMS error", [1.77e-5, 1.22e-6, 4.28e-6, 8.97e-6, 1.32e-5, 1.05e-5]),
    ("pick_place", "ctc"): ("RMS error", [4.04e-2, 5.4e-3, 1.3e-3, 3.1e-14, 1.9e-2, 3.06e-1]),
    ("pick_place", "pdg"): ("RMS error", [2.94e-4, 4.17e-3, 1.60e-3, 2.43e-4, 1.32e-3, 1.07e-4]),
}
RUNS = [("step", "ctc", "clamped"), ("step", "pdg", "clamped"),
        ("pick_place", "ctc", "clamped"), ("pick_place", "ctc", "natural"),
        ("pick_place", "pdg", "clamped"), ("pick_place", "pdg", "natural")]
# The paper's own set-up, a continuous-time law (Simulink), in process: what is left of the
# CTC error once the sampling is gone is the spline's doing.
CONTINUOUS_RUNS = [("pick_place", "ctc", "clamped"), ("pick_place", "ctc", "natural")]


@dataclass
class CompareReport:
    path: Path
    tables: str
    metrics: dict


def _row(values, fmt="{:.2e}"):
    return " | ".join(fmt.format(v) for v in values)


def tables(metrics: dict, continuous: dict | None = None) -> str:
    """Markdown tables of the paper's figures beside ours.

    metrics: (scenario, law, spline) -> metrics of RUNS; continuous: the same of
    CONTINUOUS_RUNS with the continuous-time law, or None."""
    out = []
    names = metrics[RUNS[0]]["joint_names"]
    step_ctc, step_pdg = metrics[("step", "ctc", "clamped")], metrics[("step", "pdg", "clamped")]
    out += ["### Step response, CTC (paper Fig. 8): settling error, deg", "",
            "| joint | paper | ours: final error | ours: max error |", "|---|---|---|---|"]
    for k, name in enumerate(names):
        out.append(f"| {name} | {PAPER[('step', 'ctc')][1][k]:.2e} | "
                   f"{abs(step_ctc['final_error_deg'][k]):.2e} | "
                   f"{step_ctc['max_abs_error_deg'][k]:.2e} |")
    out += ["", "### Step response, PD+G (paper Fig. 11), deg", "",
            "| joint | paper: RMS | ours: final error | ours: RMS over the run |",
            "|---|---|---|---|"]
    for k, name in enumerate(names):
        out.append(f"| {name} | {PAPER[('step', 'pdg')][1][k]:.2e} | "
                   f"{abs(step_pdg['final_error_deg'][k]):.2e} | {step_pdg['rms_error_deg'][k]:.2e} |")
    for law, figure in (("ctc", "Figs. 12-14"), ("pdg", "sec. 6")):
        clamped = metrics[("pick_place", law, "clamped")]
        natural = metrics[("pick_place", law, "natural")]
        out += ["", f"### Pick and place, {law.upper().replace('PDG', 'PD+G')} (paper {figure}): "
                    "RMS tracking error, deg", "",
                "| joint | paper (natural spline) | ours, natural | ours, clamped | "
                "ours, natural: max | ours, clamped: max |", "|---|---|---|---|---|---|"]
        for k, name in enumerate(names):
            out.append(f"| {name} | {PAPER[('pick_place', law)][1][k]:.2e} | "
                       f"{natural['rms_error_deg'][k]:.2e} | {clamped['rms_error_deg'][k]:.2e} | "
                       f"{natural['max_abs_error_deg'][k]:.2e} | "
                       f"{clamped['max_abs_error_deg'][k]:.2e} |")
    if continuous:
        clamped = continuous[("pick_place", "ctc", "clamped")]
        natural = continuous[("pick_place", "ctc", "natural")]
        out += ["", "### Pick and place, CTC, continuous-time law as in the paper's Simulink "
                    "(in process, no sampling): RMS tracking error, deg", "",
                "| joint | paper (natural spline) | ours, natural | ours, clamped | "
                "ours, natural: max | ours, clamped: max |", "|---|---|---|---|---|---|"]
        for k, name in enumerate(names):
            out.append(f"| {name} | {PAPER[('pick_place', 'ctc')][1][k]:.2e} | "
                       f"{natural['rms_error_deg'][k]:.2e} | {clamped['rms_error_deg'][k]:.2e} | "
                       f"{natural['max_abs_error_deg'][k]:.2e} | "
                       f"{clamped['max_abs_error_deg'][k]:.2e} |")
    return "\n".join(out) + "\n"


def _plot(bag: Path, run_dir: Path, title: str, robot_file: str) -> dict:
    """Plots of one recorded run (in a worker process, beside the next run)."""
    from arm_model import Robot
    from arm_report.plots import plots_from_bag
    return plots_from_bag(bag, Robot.from_yaml(robot_file), run_dir, title)


def compare(out: str | Path = "runs/compare", transport: str = "dds", mode: str = "lockstep",
            progress: bool = True, plots: bool = True) -> CompareReport:
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    metrics, dirs, pending = {}, {}, {}
    # Over DDS the plots of run k are drawn in one worker process while run k+1 runs: the
    # lockstep loop waits on messages more than it computes, so both fit on two cores.
    pool = ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn")) \
        if plots and transport == "dds" else None
    for scenario, law, spline in RUNS:
        name = f"{scenario}-{law}-{spline}"
        run_dir = out / name
        if run_dir.exists():
            import shutil
            shutil.rmtree(run_dir)  # a fresh run each time: the bag directory must not exist
        if progress:
            print(f"running {name} ({transport}, {mode})", flush=True)
        result = orchestrator.run(orchestrator.RunOptions(
            scenario=scenario, controller=law, spline=spline, mode=mode, transport=transport,
            out=str(run_dir), progress=progress, plots=plots and pool is None))
        metrics[(scenario, law, spline)] = result.metrics
        dirs[name] = result
        if pool is not None:
            title = f"{scenario} {law.upper()} ({spline})"
            pending[name] = pool.submit(_plot, result.bag, run_dir, title,
                                        str(config_file("robot.yaml")))
    if pool is not None:
        for name, future in pending.items():
            result = dirs[name]
            result.plots = future.result()
            (result.out_dir / "report.md").write_text(
                orchestrator.run_report(result.metrics, result.plots, result.bag))
        pool.shutdown()
    continuous = {}
    for scenario, law, spline in CONTINUOUS_RUNS:
        name = f"{scenario}-{law}-{spline}-continuous"
        if progress:
            print(f"running {name} (inproc, continuous-time law)", flush=True)
        result = orchestrator.run(orchestrator.RunOptions(
            scenario=scenario, controller=law, spline=spline, transport="inproc",
            hold="continuous", out=str(out / name), progress=False, plots=False))
        continuous[(scenario, law, spline)] = result.metrics
    text = tables(metrics, continuous)
    lines = ["# arm_motion against the paper", "",
             f"Each run: {transport} transport, {mode} mode, the default robot and gains "
             "(Kp = 900, Kv = 60). Errors e = q_d - q in degrees.", "", text, "## Runs", ""]
    for name, result in dirs.items():
        lines.append(f"- [{name}]({name}/report.md)" + (
            f": ![joint tracking]({name}/joint_tracking.png)" if result.plots else ""))
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return CompareReport(path, text, metrics)
