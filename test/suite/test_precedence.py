"""One precedence rule for a run's settings: a flag given on the command line, then the
parameter file, then the schema's default; an override of the file is said once, and so is a
file whose follower (Param.follows) disagrees with what it follows."""
import pytest
import yaml

from arm_motion import orchestrator
from arm_ros import contract

SIM, CTL, PLANNER = contract.SIMULATOR, contract.CONTROLLER, contract.PLANNER


def _gains(tmp_path, sections: dict) -> str:
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump({node: {"ros__parameters": values}
                                    for node, values in sections.items()}))
    return str(path)


def _prepare(**options):
    return orchestrator.prepare(orchestrator.RunOptions(transport="inproc", **options))


def test_the_file_decides_where_no_flag_is_given(tmp_path):
    gains = _gains(tmp_path, {CTL: {"control_law": "pdg"}, PLANNER: {"spline": "natural"},
                              SIM: {"rate_hz": 500.0, "duration": 0.4}})
    prepared = _prepare(gains=gains, scenario="step")
    assert prepared.settings.controller.control_law == "pdg"
    assert prepared.value("spline") == "natural"
    assert prepared.settings.plant.rate_hz == 500.0 and prepared.settings.plant.duration == 0.4
    assert prepared.notes == [] or all("overrides" not in note for note in prepared.notes)


def test_a_flag_overrides_the_file_and_says_so_once(tmp_path):
    gains = _gains(tmp_path, {CTL: {"control_law": "pdg"}, SIM: {"mode": "lockstep"}})
    prepared = _prepare(gains=gains, scenario="step", controller="ctc", mode="lockstep")
    assert prepared.settings.controller.control_law == "ctc"
    overrides = [note for note in prepared.notes if "overrides" in note]
    assert overrides == [f"--controller ctc overrides {CTL}.control_law = 'pdg' of {gains}"]


def test_without_file_or_flag_the_schema_default_holds():
    prepared = _prepare(scenario="step")
    assert prepared.settings.controller.control_law == "ctc"
    assert prepared.settings.plant.mode == "lockstep"
    assert [note for note in prepared.notes if "overrides" in note] == []


def test_a_follower_takes_its_leaders_value_and_a_disagreeing_file_is_told(tmp_path):
    gains = _gains(tmp_path, {SIM: {"rate_hz": 500.0}, CTL: {"rate_hz": 250.0}})
    prepared = _prepare(gains=gains, scenario="step")
    assert prepared.parameters[CTL]["rate_hz"] == 500.0
    assert f"{CTL}.rate_hz = 250.0 of {gains} follows {SIM}.rate_hz = 500.0 in a run" in \
        prepared.notes
    # the simulator starts where the planner's scenario starts, whatever the file says
    gains = _gains(tmp_path, {SIM: {"scenario_file": "scenarios/pick_place.yaml"}})
    prepared = _prepare(gains=gains, scenario="step")
    assert prepared.parameters[SIM]["scenario_file"] == prepared.parameters[PLANNER][
        "scenario_file"]
    assert list(prepared.settings.plant.initial_positions) == [0.0] * 6  # step.yaml's start


def test_a_flag_is_checked_by_its_parameters_schema():
    with pytest.raises(ValueError, match=r"--controller: control_law: expected one of "
                                         r"\['ctc', 'pdg'\], got 'lqr'"):
        orchestrator.RunOptions(controller="lqr")
    with pytest.raises(ValueError, match=r"--points-per-segment: points_per_segment: expected "
                                         r"an integer >= 1"):
        orchestrator.RunOptions(points_per_segment=0)


def test_in_process_refuses_what_it_cannot_honour_by_its_name(tmp_path):
    gains = _gains(tmp_path, {SIM: {"mode": "realtime"}})
    with pytest.raises(ValueError, match=f"{SIM}.mode: realtime needs --transport dds"):
        _prepare(gains=gains, scenario="step")
