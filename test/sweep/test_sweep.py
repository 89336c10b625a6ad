"""arm-motion sweep: the spec, the rows, serially and on a LocalCluster, Ctrl-C and --resume.

Truth: a row's figures are recomputed here from a run built by hand (the controller's model
scaled in its YAML, the payload as the flange wrench, the Python reference loop); the rows of
a LocalCluster and of a resumed sweep must equal the serial rows bit for bit.
"""
import copy
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from sweeptools import rows_of, wait_for_first_rows, write_spec

from arm_model import Robot, config_file
from arm_model.description import read_yaml
from arm_motion import cli
import arm_sweep as sweeps
from arm_loop import LoopSettings, run_closed_loop
from arm_planner.planner import make_plan
from arm_planner.scenario import load_scenario, resolve

ARM_MOTION = str(Path(sys.executable).with_name("arm-motion"))
SMALL = {"base": {"scenario": "step", "law": "pdg", "duration": 0.3},
         "grid": {"kv": [30.0, 60.0], "rate_hz": [500.0, 1000.0]},
         "sample": {"method": "sobol", "n": 2, "seed": 3,
                    "ranges": {"mass_scale": [0.8, 1.2], "payload_kg": [0.0, 1.5]}}}
# 40 runs with continuous hold and 4 substeps: slow enough that an interrupt comes mid-sweep
# (0.25 s of sim time each left the compiled loop only 0.6 s of wall time for all 40)
INTERRUPTIBLE = {"base": {"scenario": "step", "law": "ctc", "duration": 1.0,
                          "hold": "continuous", "substeps": 4},
                 "grid": {"kv": [40.0, 50.0, 60.0, 70.0, 80.0], "kp": [400.0, 900.0],
                          "rate_hz": [500.0, 1000.0, 2000.0, 4000.0]}}


def _main(capsys, *args):
    code = cli.main(list(args))
    return code, capsys.readouterr()


@pytest.mark.parametrize("change, key", [
    (lambda s: s["grid"].update(stiffness=[1.0]), "grid.stiffness"),
    (lambda s: s["grid"].update(kv=[[60.0, 60.0, 60.0]]), "grid.kv[0]"),
    (lambda s: s["grid"].update(rate_hz=[-250.0]), "grid.rate_hz[0]"),
    (lambda s: s["grid"].update(kv=[]), "grid.kv"),
    (lambda s: s["base"].update(law="lqr"), "base.law"),
    (lambda s: s["grid"].update(law=["ctc", "mpc"]), "grid.law[1]"),
    (lambda s: s["sample"]["ranges"].update(payload_kg=[2.0, 1.0]), "sample.ranges.payload_kg"),
    (lambda s: s["sample"].update(method="random"), "sample.method"),
    (lambda s: s["base"].update(wn=30.0), "wn"),
    (lambda s: s.update(axes={}), "axes"),
], ids=["unknown axis", "wrong length", "negative rate", "empty list", "unknown law",
        "unknown law in grid", "empty range", "unknown method", "kp and wn", "unknown section"])
def test_a_bad_spec_is_one_line_naming_the_key_and_exit_2(tmp_path, capsys, change, key):
    spec = copy.deepcopy(SMALL)
    spec["base"]["kp"] = 900.0
    change(spec)
    path = write_spec(tmp_path / "bad.yaml", spec)
    code, out = _main(capsys, "sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "0")
    assert code == 2
    lines = out.err.strip().splitlines()
    assert len(lines) == 1, out.err
    assert f"{path}: {key}: expected" in lines[0]
    assert not (tmp_path / "out" / "results.parquet").exists()


def test_bad_spec_exit_code_from_the_installed_command(tmp_path):
    spec = copy.deepcopy(SMALL)
    spec["grid"]["rate_hz"] = [-1.0]
    path = write_spec(tmp_path / "bad.yaml", spec)
    done = subprocess.run([ARM_MOTION, "sweep", str(path), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.strip() == (f"arm-motion: error: {path}: grid.rate_hz[0]: expected a "
                                   f"number > 0, got -1.0")


def test_expansion_is_the_grid_product_crossed_with_the_sample(tmp_path):
    spec = sweeps.load_spec(write_spec(tmp_path / "s.yaml", SMALL))
    runs = spec.runs()
    assert len(runs) == 2 * 2 * 2
    assert spec.axes == ["kv", "rate_hz", "mass_scale", "payload_kg"]
    assert [(r["kv"], r["rate_hz"]) for r in runs[::2]] == [(30.0, 500.0), (30.0, 1000.0),
                                                            (60.0, 500.0), (60.0, 1000.0)]
    drawn = {(r["mass_scale"], r["payload_kg"]) for r in runs}
    assert len(drawn) == 2  # the same two points for every grid point
    for mass, payload in drawn:
        assert 0.8 <= mass <= 1.2 and 0.0 <= payload <= 1.5
    assert len({sweeps.run_key(r) for r in runs}) == len(runs)
    again = sweeps.load_spec(write_spec(tmp_path / "t.yaml", SMALL)).runs()
    assert [sweeps.run_key(r) for r in again] == [sweeps.run_key(r) for r in runs]


def test_natural_frequency_and_damping_give_the_ctc_gains():
    run = sweeps.resolve({"wn": 20.0, "zeta": 0.7})
    kp, kv = sweeps.gains_of(run, 6)
    np.testing.assert_array_equal(kp, np.full(6, 400.0))
    np.testing.assert_allclose(kv, np.full(6, 28.0), rtol=1e-15)


def test_a_row_is_the_run_it_names(tmp_path):
    """The controller's model scaled in its YAML, the payload a wrench it is not told of,
    the figures recomputed from the Python reference loop."""
    spec = {"base": {"scenario": "pick_place", "law": "ctc", "duration": 0.8,
                     "rate_hz": 500.0},
            "grid": {"mass_scale": [1.25], "payload_kg": [1.5]}}
    out = tmp_path / "out"
    summary = sweeps.sweep(write_spec(tmp_path / "s.yaml", spec), out, workers=0,
                           progress=False)
    assert (summary.done, summary.diverged, summary.failed) == (1, 0, 0)
    row = sweeps.read_results(out).to_pylist()[0]
    plant = Robot.default()
    data = read_yaml(config_file("robot.yaml"))
    for joint in data["joints"]:
        joint["link"]["mass"] *= 1.25
        joint["link"]["inertia"] = [1.25 * x for x in joint["link"]["inertia"]]
    controller = Robot.from_dict(data)
    scenario = load_scenario(resolve("pick_place"), controller)
    plan = make_plan(scenario, controller, "clamped", 10)
    settings = LoopSettings.from_parameters(
        {"rate_hz": 500.0, "duration": 0.8, "initial_positions": list(scenario.initial_positions),
         "wrench": [0, 0, 1.5 * 9.81, 0, 0, 0]}, {"control_law": "ctc"}, plant_robot=plant,
        controller_robot=controller)
    truth = run_closed_loop(settings, plan.trajectory, engine="python")
    error = np.degrees(truth.q_d - truth.q)
    assert row["steps"] == len(truth.t) == 401
    assert row["mass_scale"] == 1.25 and row["payload_kg"] == 1.5
    for i, name in enumerate(plant.joint_names):
        assert row[f"rms_deg_{name}"] == pytest.approx(np.sqrt(np.mean(error[:, i] ** 2)),
                                                       rel=1e-9)
        assert row[f"max_deg_{name}"] == pytest.approx(np.max(np.abs(error[:, i])), rel=1e-9)
        assert row[f"final_deg_{name}"] == pytest.approx(error[-1, i], rel=1e-6, abs=1e-12)
        assert row[f"max_torque_{name}"] == pytest.approx(
            np.max(np.abs(truth.tau_applied[:, i])), rel=1e-9)
    # the unknown payload does cost tracking: more than the same model error without it
    assert row["rms_deg_joint2"] > 1e-3
    position = [np.linalg.norm(plant.fkine(a)[:3, 3] - plant.fkine(b)[:3, 3])
                for a, b in zip(truth.q, truth.q_d)]
    assert row["flange_position_max_m"] == pytest.approx(max(position), rel=1e-9)
    assert row["error"] == "" and not row["diverged"]
    assert (out / "spec.yaml").read_text() == (tmp_path / "s.yaml").read_text()


def test_diverging_and_raising_runs_are_rows_with_their_reason(tmp_path):
    spec = {"base": {"scenario": "pick_place", "law": "pdg", "duration": 0.5, "rate_hz": 100.0,
                     "disturbance_magnitude": 0.5},
            "grid": {"kv": [10.0, 400.0], "disturbance": ["none", "sine"]}}
    out = tmp_path / "out"
    summary = sweeps.sweep(write_spec(tmp_path / "s.yaml", spec), out, workers=0,
                           progress=False)
    rows = {row["run_index"]: row for row in sweeps.read_results(out).to_pylist()}
    assert sorted(rows) == [0, 1, 2, 3]
    assert (summary.diverged, summary.failed) == (1, 2)
    # kv 400 at 100 Hz: Kv T / B_ii = 40 on the wrist, far past 2
    diverged = rows[2]
    assert diverged["diverged"] and diverged["error"].startswith("plant diverged at t = ")
    assert 0.0 < diverged["diverged_at_s"] < 0.5 and 0 < diverged["steps"] < 51
    # a sine of frequency 0 is refused by the disturbance itself, inside the run
    for index in (1, 3):
        assert rows[index]["error"] == ("InputError: disturbance_frequency: expected a "
                                        "frequency > 0 Hz for a sine disturbance, got 0.0")
        assert rows[index]["steps"] == 0 and not rows[index]["diverged"]
    assert rows[0]["error"] == "" and rows[0]["steps"] == 51


@pytest.mark.slow  # a Dask cluster or an interrupted sweep process
def test_local_cluster_rows_equal_serial_rows_bit_for_bit(tmp_path):
    path = write_spec(tmp_path / "s.yaml", SMALL)
    sweeps.sweep(path, tmp_path / "serial", workers=0, progress=False)
    sweeps.sweep(path, tmp_path / "cluster", workers=2, progress=False)
    serial, cluster = rows_of(tmp_path / "serial"), rows_of(tmp_path / "cluster")
    assert sorted(serial) == list(range(8))
    assert cluster == serial


def _runs(costs):
    """(index, run) items whose plant steps are ``costs`` (a 1 kHz run of cost / 1000 s, or a
    continuous-hold run, which steps its law four times a period)."""
    items = []
    for index, steps in enumerate(costs):
        hold = "continuous" if index % 3 == 2 else "zoh"
        duration = steps / 1000.0 / (4 if hold == "continuous" else 1)
        items.append((index, {"duration": duration, "rate_hz": 1000.0, "substeps": 1,
                              "hold": hold}))
    return items


@pytest.mark.parametrize("costs, workers", [([5700] * 64, 2), ([5700] * 64, 3),
                                            ([2000, 24000, 6000, 500] * 40, 2),
                                            ([6000] * 5000, 2), ([6000] * 3, 2)])
def test_tasks_hold_every_run_once_in_order_and_balance_the_workers(costs, workers):
    items = _runs(costs)
    tasks = sweeps.group_runs(items, workers)
    assert [index for task in tasks for index, _ in task] == list(range(len(costs)))
    assert all(tasks)
    loads = [sum(costs[index] for index, _ in task) for task in tasks]
    if len(costs) >= workers:
        assert len(tasks) % workers == 0  # no worker left waiting for a last odd task
    assert max(loads) - min(loads) <= 2 * max(costs)  # equal cost to within a run each side
    if sum(costs) >= 30_000 * workers:
        assert sum(loads) / len(loads) >= 30_000  # Dask's cost per task stays small
    assert max(loads) <= 300_000 + 2 * max(costs)
    assert len(tasks) >= min(16 * workers, sum(costs) // 300_000)


def test_no_runs_make_no_task():
    assert sweeps.group_runs([], 2) == []


def test_an_existing_table_needs_resume(tmp_path, capsys):
    path = write_spec(tmp_path / "s.yaml", SMALL)
    out = tmp_path / "out"
    sweeps.sweep(path, out, workers=0, progress=False)
    code, text = _main(capsys, "sweep", str(path), "--out", str(out), "--workers", "0")
    assert code == 2 and "results.parquet: exists already: pass --resume" in text.err
    code, text = _main(capsys, "sweep", str(path), "--out", str(out), "--workers", "0",
                       "--resume", "--quiet")
    assert code == 0 and "0 runs done (8 already there)" in text.out


@pytest.mark.slow  # a Dask cluster or an interrupted sweep process
def test_ctrl_c_leaves_a_readable_partial_table_and_resume_completes_it(tmp_path):
    path = write_spec(tmp_path / "s.yaml", INTERRUPTIBLE)
    out = tmp_path / "out"
    process = subprocess.Popen([ARM_MOTION, "sweep", str(path), "--out", str(out),
                                "--workers", "0", "--quiet"], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    try:
        wait_for_first_rows(process, out, time.monotonic() + 120.0)
        os.kill(process.pid, signal.SIGINT)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(timeout=10)
    assert process.returncode == 130, err
    assert err.strip().endswith("arm-motion: interrupted")
    partial = rows_of(out)
    assert 0 < len(partial) < 40
    resumed = subprocess.run([ARM_MOTION, "sweep", str(path), "--out", str(out), "--workers",
                              "0", "--resume", "--quiet"], capture_output=True, text=True,
                             timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert f"({len(partial)} already there)" in resumed.stdout
    complete = rows_of(out)
    sweeps.sweep(path, tmp_path / "whole", workers=0, progress=False)
    assert complete == rows_of(tmp_path / "whole")
    assert all(complete[i] == row for i, row in partial.items())


def test_an_unknown_scenario_is_one_line_before_any_run(tmp_path, capsys):
    spec = copy.deepcopy(SMALL)
    spec["base"]["scenario"] = "no_such_scenario"
    path = write_spec(tmp_path / "s.yaml", spec)
    code, out = _main(capsys, "sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "0")
    assert code == 2
    assert len(out.err.strip().splitlines()) == 1 and "no_such_scenario" in out.err
    assert not (tmp_path / "out" / "results.parquet").exists()


def test_pdg_sweep_diverges_where_the_sampled_bound_says_and_the_report_draws_it(tmp_path):
    """Kv T / B_ii < 2 (delay 0) and < 1 (delay 1): runs well past the wrist's bound diverge,
    runs well inside it do not (Kp small enough not to matter here). The bound is the sampled
    loop's own: without effort limits, as config/sweeps/pdg_sampling.yaml runs it."""
    from PIL import Image
    spec = {"base": {"scenario": "pick_place", "law": "pdg", "kp": 100.0, "duration": 1.0,
                     "effort_limits": False},
            "grid": {"command_delay": [0, 1], "rate_hz": [250.0, 1000.0],
                     "kv": [10.0, 40.0, 150.0, 400.0]}}
    out = tmp_path / "out"
    sweeps.sweep(write_spec(tmp_path / "s.yaml", spec), out, workers=0, progress=False)
    robot = Robot.default()
    scenario = load_scenario(resolve("pick_place"), robot)
    wrist = np.min(np.diag(robot.inertia(scenario.initial_positions)))
    runs = sweeps.load_spec(out / "spec.yaml").runs()
    checked = 0
    for row in sweeps.read_results(out).to_pylist():
        run = runs[row["run_index"]]
        ratio = run["kv"] / (run["rate_hz"] * wrist) / (2.0 if run["command_delay"] == 0 else 1.0)
        if ratio > 1.3:
            assert row["diverged"], (run, ratio)
            checked += 1
        elif ratio < 0.7:
            assert not row["diverged"] and row["error"] == "", (run, ratio)
            checked += 1
    assert checked >= 12
    figures = sweeps.report(out)
    assert [p.name for p in figures] == ["stability_map.png", "report.md"]
    with Image.open(figures[0]) as image:
        assert image.size[0] > 800 and image.size[1] > 400
    assert "16 runs of 16 in the spec" in (out / "report.md").read_text()


def test_effort_limits_false_takes_the_limits_off_the_plant_and_the_controller(tmp_path):
    # PD+G at 1 kHz with Kv 400 (Kv T / B_66 = 4): without limits the wrist runs away past the
    # divergence bound; at the default robot's 1000 N m the torque stays at the limit, and
    # each period's velocity change with it (1000 N m x 1 ms / 0.1 kg m^2 = 10 rad/s): the
    # wrist chatters below the bound instead
    spec = {"base": {"scenario": "pick_place", "law": "pdg", "kv": 400.0, "duration": 0.3},
            "grid": {"effort_limits": [True, False]}}
    out = tmp_path / "out"
    sweeps.sweep(write_spec(tmp_path / "s.yaml", spec), out, workers=0, progress=False)
    rows = {row["effort_limits"]: row for row in sweeps.read_results(out).to_pylist()}
    assert not rows[True]["diverged"] and rows[True]["max_torque_joint6"] == 1000.0
    assert rows[False]["diverged"] and "joint" in rows[False]["error"]
    assert rows[False]["max_torque_joint6"] > 1000.0


def test_report_of_a_sampled_study_draws_each_axis_and_the_map(tmp_path, capsys):
    out = tmp_path / "out"
    sweeps.sweep(write_spec(tmp_path / "s.yaml", SMALL), out, workers=0, progress=False)
    code, text = _main(capsys, "sweep", "report", str(out))
    assert code == 0
    names = [Path(line).name for line in text.out.split()]
    assert names == ["stability_map.png", "tracking_mass_scale.png", "tracking_payload_kg.png",
                     "tracking_map.png", "report.md"]
    for name in names[:-1]:
        assert (out / name).stat().st_size > 10_000


@pytest.mark.slow  # a Dask cluster or an interrupted sweep process
def test_ctrl_c_on_the_local_cluster_ends_every_worker_and_keeps_the_table(tmp_path):
    import psutil
    path = write_spec(tmp_path / "s.yaml", INTERRUPTIBLE)
    out = tmp_path / "out"
    process = subprocess.Popen([ARM_MOTION, "sweep", str(path), "--out", str(out), "--workers",
                                "2", "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, start_new_session=True)
    children = []
    try:
        wait_for_first_rows(process, out, time.monotonic() + 120.0)
        children = psutil.Process(process.pid).children(recursive=True)
        assert len(children) >= 2  # the two worker processes
        os.killpg(process.pid, signal.SIGINT)  # as Ctrl-C in a terminal: the whole group
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=10)
    assert process.returncode == 130, err
    assert err.strip().endswith("arm-motion: interrupted")
    _, alive = psutil.wait_procs(children, timeout=10)
    for child in alive:
        child.kill()
    assert not alive
    assert 0 < len(rows_of(out)) < 40


def test_a_spec_object_sweeps_as_its_file_does(tmp_path):
    """sweep() takes a Spec as well as a path (the library call beside the CLI)."""
    sweeps.sweep(write_spec(tmp_path / "s.yaml", SMALL), tmp_path / "from-file", workers=0,
                 progress=False)
    spec = sweeps.parse_spec(copy.deepcopy(SMALL), "in memory")
    sweeps.sweep(spec, tmp_path / "from-object", workers=0, progress=False)
    assert rows_of(tmp_path / "from-object") == rows_of(tmp_path / "from-file")
    assert sweeps.load_spec(tmp_path / "from-object" / "spec.yaml").runs() == spec.runs()


def test_a_run_travels_to_a_worker_as_it_left():
    """A run pickles with the standard pickle (its settings' classes by reference, as Dask's
    own serialisation then does cheaply) and comes back equal, its robots' arrays read-only:
    the array type the compiled kernels were compiled for (a writable copy is a new type,
    and numba would compile the whole loop again on every worker)."""
    import pickle
    run = sweeps.build(sweeps.resolve({"scenario": "step", "law": "pdg", "duration": 0.1}))
    again = pickle.loads(pickle.dumps(run))
    assert again.key == run.key and again.settings.digest() == run.settings.digest()
    for robot in (again.settings.plant.robot, again.settings.controller.robot):
        assert not robot.packed_model.flags.writeable
    assert sweeps.run_one(again)["rms_deg_joint1"] == sweeps.run_one(run)["rms_deg_joint1"]
