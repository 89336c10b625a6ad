"""``arm-motion sweep report DIR`` (``arm_sweep.report``): figures (PNG) and report.md from a sweep's table.

- ``stability_map.png``, when kv and rate_hz vary: each run at (rate_hz, Kv), diverged or not,
  one panel per command delay, over the analytic bounds of the sampled PD loop
  (``arm_control.laws.sampled_pd_bounds``): Kv T / B_ii < 2 with the command acting over its
  own period (lockstep), < 1 one period late, drawn for each joint's B_ii at the start pose.
- ``tracking_<axis>.png`` for each other numeric axis: the worst joint's RMS tracking error
  against the axis, one colour per law; diverged or failed runs as crosses at the top.
- ``tracking_map.png``, when two numeric axes vary: the worst joint's RMS over both, one
  panel per law.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

import arm_sweep as sweeps

_COLOURS = {"ctc": "tab:blue", "pdg": "tab:orange"}


def _rows(out: Path) -> list[dict]:
    return sweeps.read_results(out).to_pylist()


def _worst_rms(row: dict) -> float:
    values = [v for k, v in row.items() if k.startswith("rms_deg_")]
    return max(values) if values else math.nan


def _failed(row: dict) -> bool:
    return bool(row["diverged"]) or bool(row["error"])


def report(out: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    spec = sweeps.load_spec(out / sweeps.SPEC)
    rows = _rows(out)
    if not rows:
        raise ValueError(f"{out / sweeps.RESULTS}: expected at least one row, got none")
    runs = spec.runs()
    by_index = {row["run_index"]: (row, runs[row["run_index"]]) for row in rows}
    numeric = [name for name in spec.axes
               if sweeps.AXES[name].numeric
               and not any(isinstance(run[name], list) for _, run in by_index.values())]
    figures = []
    mapped = set()
    if {"kv", "rate_hz"} <= set(numeric):
        figures.append(_stability_map(out, spec, by_index))
        mapped = {"kv", "rate_hz"}
    rest = [name for name in numeric if name not in mapped and name != "command_delay"]
    for name in rest:
        figures.append(_tracking(out, name, by_index))
    if len(rest) == 2:
        figures.append(_tracking_map(out, rest, by_index))
    figures.append(_markdown(out, spec, rows, figures))
    return figures


def _stability_map(out: Path, spec, by_index) -> Path:
    import matplotlib.pyplot as plt
    plant = sweeps.build(sweeps.resolve(dict(spec.base))).settings.plant
    robot = plant.robot
    q0 = np.asarray(plant.initial_positions, dtype=float)
    delays = sorted({run["command_delay"] for _, run in by_index.values()})
    figure, axes = plt.subplots(1, len(delays), figsize=(6.2 * len(delays), 6.4), squeeze=False)
    rates = np.array(sorted({run["rate_hz"] for _, run in by_index.values()}))
    kvs = [run["kv"] for _, run in by_index.values()]
    span = np.geomspace(rates.min() / 1.3, rates.max() * 1.3, 50)
    b = np.diag(robot.inertia(q0))  # B_ii as arm_control.laws.sampled_pd_bounds takes it
    for axis, delay in zip(axes[0], delays):
        bound = 2.0 if delay == 0 else 1.0
        cmap = plt.get_cmap("viridis")
        for i, name in enumerate(robot.joint_names):
            axis.plot(span, bound * b[i] * span, color=cmap(i / max(robot.n - 1, 1)), lw=1.2,
                      label=f"{name}: Kv = {bound:g} B_ii / T (B_ii = {b[i]:.3f} kg m^2)")
        stable = [(run["rate_hz"], run["kv"]) for row, run in by_index.values()
                  if run["command_delay"] == delay and not _failed(row)]
        broken = [(run["rate_hz"], run["kv"]) for row, run in by_index.values()
                  if run["command_delay"] == delay and _failed(row)]
        if stable:
            axis.scatter(*zip(*stable), marker="o", s=36, facecolors="none",
                         edgecolors="tab:green", label="ran to the end")
        if broken:
            axis.scatter(*zip(*broken), marker="x", s=40, color="tab:red", label="diverged")
        axis.set_xscale("log")
        axis.set_yscale("log")
        axis.set_ylim(min(kvs) / 1.5, max(kvs) * 1.5)
        axis.set_xlabel("control rate 1/T, Hz")
        axis.set_ylabel("Kv, N m s/rad")
        what = "command over its own period (lockstep)" if delay == 0 else \
            "command one period late (realtime-like)"
        axis.set_title(f"PD+G, delay {delay}: {what}\nbound Kv T / B_ii < {bound:g}", fontsize=10)
        axis.grid(True, which="both", alpha=0.3)
        axis.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2)
    figure.tight_layout()
    path = out / "stability_map.png"
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def _laws(by_index) -> list[str]:
    return sorted({run["law"] for _, run in by_index.values()})


def _tracking(out: Path, name: str, by_index) -> Path:
    import matplotlib.pyplot as plt
    figure, axis = plt.subplots(figsize=(6.4, 4.4))
    finite = [_worst_rms(row) for row, _ in by_index.values() if not _failed(row)]
    top = max(finite) * 3.0 if finite else 1.0
    for law in _laws(by_index):
        good = [(run[name], _worst_rms(row)) for row, run in by_index.values()
                if run["law"] == law and not _failed(row)]
        bad = [run[name] for row, run in by_index.values() if run["law"] == law and _failed(row)]
        if good:
            axis.scatter(*zip(*sorted(good)), s=18, color=_COLOURS.get(law), label=law.upper())
        if bad:
            axis.scatter(bad, [top] * len(bad), marker="x", color=_COLOURS.get(law),
                         label=f"{law.upper()}: diverged or failed")
    axis.set_yscale("log")
    axis.set_xlabel(_label(name))
    axis.set_ylabel("worst joint's RMS tracking error, deg")
    axis.set_title(f"tracking error against {name}", fontsize=10)
    axis.grid(True, which="both", alpha=0.3)
    axis.legend(fontsize=8)
    figure.tight_layout()
    path = out / f"tracking_{name}.png"
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def _tracking_map(out: Path, names: list[str], by_index) -> Path:
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm
    laws = _laws(by_index)
    figure, axes = plt.subplots(1, len(laws), figsize=(5.6 * len(laws), 4.6), squeeze=False)
    values = [_worst_rms(row) for row, _ in by_index.values() if not _failed(row)]
    norm = LogNorm(min(values), max(values)) if values and min(values) > 0 else None
    for axis, law in zip(axes[0], laws):
        points = [(run[names[0]], run[names[1]], _worst_rms(row)) for row, run in
                  by_index.values() if run["law"] == law and not _failed(row)]
        if points:
            x, y, c = zip(*points)
            drawn = axis.scatter(x, y, c=c, norm=norm, cmap="magma", s=40)
            figure.colorbar(drawn, ax=axis, label="worst joint's RMS error, deg")
        axis.set_xlabel(_label(names[0]))
        axis.set_ylabel(_label(names[1]))
        axis.set_title(law.upper(), fontsize=10)
    figure.tight_layout()
    path = out / "tracking_map.png"
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def _label(name: str) -> str:
    return {"mass_scale": "controller model's link mass and inertia / true",
            "payload_kg": "payload at the flange, kg",
            "rate_hz": "control rate, Hz", "kv": "Kv", "kp": "Kp",
            "wn": "wn, rad/s", "zeta": "zeta"}.get(name, name)


def _markdown(out: Path, spec, rows: list[dict], figures: list[Path]) -> Path:
    diverged = sum(bool(row["diverged"]) for row in rows)
    failed = sum(bool(row["error"]) and not row["diverged"] for row in rows)
    lines = [f"# Sweep {out.name}", "",
             f"{len(rows)} runs of {len(spec.runs())} in the spec; {diverged} diverged, "
             f"{failed} failed; axes: {', '.join(spec.axes) or '(none)'}.", ""]
    good = sorted((row for row in rows if not _failed(row)), key=_worst_rms)
    if good:
        lines += ["| run_index | worst RMS deg | " + " | ".join(spec.axes) + " |",
                  "|---" * (2 + len(spec.axes)) + "|"]
        runs = spec.runs()
        for row in good[:5] + (good[-5:] if len(good) > 10 else []):
            run = runs[row["run_index"]]
            lines.append(f"| {row['run_index']} | {_worst_rms(row):.3g} | " +
                         " | ".join(_text(run[name]) for name in spec.axes) + " |")
        lines.append("")
    lines += [f"![{path.stem}]({path.name})" for path in figures]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _text(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)
