"""The orchestrator end to end: processes over DDS, the bag, metrics from it, failures, CLI."""
import json
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from arm_model import config_file
from arm_motion import orchestrator
from arm_bag import read_bag
from arm_report.metrics import metrics_from_bag
from arm_ros import contract

STEP_DEG = [30, -45, 60, 20, 45, -30]


@pytest.fixture
def short_step(tmp_path):
    path = tmp_path / "short_step.yaml"
    path.write_text(yaml.safe_dump({"name": "short_step", "type": "step", "duration": 0.3,
                                    "initial_positions_deg": [0] * 6, "target_deg": STEP_DEG}))
    return str(path)


def _run(tmp_path, scenario, name, **kwargs):
    return orchestrator.run(orchestrator.RunOptions(scenario=scenario, out=str(tmp_path / name),
                                                    progress=False, plots=False, **kwargs))


@pytest.mark.timeout(180)
def test_dds_run_records_every_topic_and_matches_inproc(tmp_path, short_step, domain_env):
    before = time.time()
    dds = _run(tmp_path, short_step, "dds", controller="ctc")
    after = time.time()
    bag = read_bag(dds.bag)
    # the run's clocks (issue 18.4): the planner's and the controller's follow /clock, whose
    # source is the simulator; the recorder logs in wall time (a run on sim time, whole)
    given = yaml.safe_load((dds.out_dir / "parameters.yaml").read_text())
    assert {node: section["ros__parameters"]["use_sim_time"] for node, section in
            given.items()} == {contract.PLANNER: True, contract.CONTROLLER: True,
                               contract.SIMULATOR: False, contract.RECORDER: False}
    steps = 301  # states 0..300 of 0.3 s at 1 kHz
    # every state once (a lockstep re-send of an unanswered state repeats it exactly)
    states = bag[contract.JOINT_STATES.name]
    stamps, first = np.unique(states.stamp_ns, return_index=True)
    np.testing.assert_array_equal(stamps, np.arange(steps) * 1_000_000)
    for k in range(len(states)):
        original = first[np.searchsorted(stamps, states.stamp_ns[k])]
        np.testing.assert_array_equal(states.position[k], states.position[original])
    assert before < states.receive_time.min() and states.receive_time.max() < after
    for topic in (contract.REFERENCE.name,
                  contract.ERROR.name, contract.OUTPUT.name,
                  contract.COMMANDS.name):
        assert bag.counts[topic] == steps, topic  # the controller answers each stamp once
    assert bag.counts[contract.TRAJECTORY.name] == 1
    assert bag.counts[contract.ROBOT_DESCRIPTION.name] == 1
    assert json.loads((dds.out_dir / "metrics.json").read_text())["rms_error_deg"] == \
        dds.metrics["rms_error_deg"]
    from_bag = metrics_from_bag(dds.bag, orchestrator.Robot.default())
    np.testing.assert_array_equal(from_bag["rms_error_deg"], dds.metrics["rms_error_deg"])
    assert dds.metrics["samples"] == steps
    # the same cores in one process give the same run
    inproc = _run(tmp_path, short_step, "inproc", controller="ctc", transport="inproc")
    for key in ("rms_error_deg", "max_abs_error_deg", "final_error_deg", "max_abs_torque_nm"):
        np.testing.assert_allclose(dds.metrics[key], inproc.metrics[key], rtol=1e-9, atol=1e-12)
    assert inproc.metrics["samples"] == steps
    assert sorted(p.name for p in (tmp_path / "dds" / "logs").glob("*.log")) == [
        "controller.log", "planner.log", "recorder.log", "simulator.log"]


@pytest.mark.timeout(120)
def test_a_node_that_fails_makes_the_run_fail_with_its_log(tmp_path, short_step, domain_env):
    gains = yaml.safe_load((config_file("gains.yaml")).read_text())
    # a value only the node can check (the orchestrator checks every value against its
    # schema before any start; that the joints are the model's is for the node)
    gains["arm_controller"]["ros__parameters"]["joints"] = [f"joint{i}" for i in range(1, 6)] + [
        "elbow"]
    bad = tmp_path / "gains.yaml"
    bad.write_text(yaml.safe_dump(gains))
    with pytest.raises(orchestrator.RunError, match=r"controller exited with code 2.*\n(.*\n)*.*joints"):
        _run(tmp_path, short_step, "bad", gains=str(bad))


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "arm_motion", *args], capture_output=True,
                          text=True, timeout=230)


@pytest.mark.parametrize("args, message", [
    (("run", "--scenario", "no_such_scenario"), "no_such_scenario: scenario file not found"),
    (("run", "--robot", "/nonexistent/robot.yaml", "--transport", "inproc"), "cannot read file"),
    (("ik", "2.0", "0", "0"), "unreachable"),
    (("fk", "1", "2"), "expected 6 joint values"),
])
def test_cli_errors_are_one_clear_line(args, message):
    result = _cli(*args)
    assert result.returncode == 2
    assert message in result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_cli_fk_and_ik_agree(robot):
    q_deg = np.array(STEP_DEG, dtype=float)
    fk = _cli("fk", *map(str, q_deg))
    assert fk.returncode == 0
    position = [float(x) for x in fk.stdout.splitlines()[0].split()[2:]]
    np.testing.assert_allclose(position, robot.fkine(np.radians(q_deg))[:3, 3], atol=1e-6)
    zyz = fk.stdout.splitlines()[1].split()[2:]
    ik = _cli("ik", *map(str, position), "--zyz-deg", *zyz, "--seed-deg",
              *map(str, q_deg + 1.0))
    assert ik.returncode == 0, ik.stderr
    np.testing.assert_allclose([float(x) for x in ik.stdout.split()[2:]], q_deg, atol=1e-3)


def test_cli_help_everywhere():
    for args in ((), ("run",), ("compare",), ("fk",), ("ik",), ("urdf",)):
        result = _cli(*args, "--help")
        assert result.returncode == 0 and "usage: arm-motion" in result.stdout


@pytest.mark.timeout(240)
def test_cli_compare_in_process_prints_the_papers_tables(tmp_path):
    result = _cli("compare", "--transport", "inproc", "--out", str(tmp_path / "cmp"), "--quiet",
                  "--no-plots")
    assert result.returncode == 0, result.stderr
    for heading in ("Step response, CTC", "Step response, PD+G", "Pick and place, CTC",
                    "Pick and place, PD+G", "continuous-time law"):
        assert heading in result.stdout
    assert "| joint1 | 2.50e-14 |" in result.stdout  # the paper's CTC settling error
    assert (tmp_path / "cmp" / "report.md").is_file()
