"""One file rule for every file parameter and option (``arm_model.paths.resolve_config_path``):
'' = the default file, an absolute path as given, a relative one against config/ if the file
is there, else against the working directory. A relative name that exists in both places
names the same file for the nodes, the orchestrator's --gains and --robot, the scenario, the
in-process settings and the sweep."""
import os
from pathlib import Path

import pytest
import yaml

from arm_loop import LoopSettings
from arm_model import config_file
from arm_motion import orchestrator
from arm_sweep import runs as sweep
from arm_planner.scenario import resolve as resolve_scenario

NAMES = ("robot.yaml", "gains.yaml", "robot_friction.yaml", "scenarios/step.yaml")


@pytest.fixture
def shadowed(tmp_path, monkeypatch):
    """A working directory holding a file of every name that config/ holds too."""
    for name in NAMES:
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(config_file(name).read_text())
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _same(a, b) -> bool:
    return Path(a).resolve() == Path(b).resolve()


def test_a_relative_name_in_both_places_is_config_s_for_every_reader(shadowed):
    from arm_ros.node import load_robot
    places = {
        "node robot_description_file": load_robot("robot_friction.yaml").source,
        "--gains": orchestrator.gains_path("gains.yaml"),
        "scenario_file": resolve_scenario("scenarios/step.yaml"),
        "sweep robot": sweep._description("robot_friction.yaml")[0],
        "LoopSettings plant": LoopSettings.from_parameters(
            {"robot_description_file": "robot_friction.yaml", "scenario_file": ""}).plant.robot
        .source,
    }
    expected = {"node robot_description_file": "robot_friction.yaml", "--gains": "gains.yaml",
                "scenario_file": "scenarios/step.yaml", "sweep robot": "robot_friction.yaml",
                "LoopSettings plant": "robot_friction.yaml"}
    for reader, path in places.items():
        assert _same(path, config_file(expected[reader])), reader
        assert not _same(path, shadowed / expected[reader]), reader


def test_a_relative_name_only_in_the_working_directory_is_found_there(shadowed):
    from arm_ros.node import load_robot
    mine = shadowed / "my_arm.yaml"
    data = yaml.safe_load(config_file("robot.yaml").read_text())
    data["name"] = "my_arm"
    mine.write_text(yaml.safe_dump(data))
    assert load_robot("my_arm.yaml").name == "my_arm"
    assert _same(sweep._description("my_arm.yaml")[0], mine)
    settings = LoopSettings.from_parameters({"robot_description_file": "my_arm.yaml",
                                             "scenario_file": ""},
                                            {"robot_description_file": "my_arm.yaml"})
    assert settings.plant.robot.name == settings.controller.robot.name == "my_arm"
    (shadowed / "my_gains.yaml").write_text(config_file("gains.yaml").read_text())
    assert _same(orchestrator.gains_path("my_gains.yaml"), shadowed / "my_gains.yaml")


def test_a_missing_file_names_every_place_looked_in(shadowed):
    with pytest.raises(ValueError) as error:
        orchestrator.gains_path("no_such_gains.yaml")
    text = str(error.value)
    assert text.startswith("--gains: no_such_gains.yaml: cannot read file")
    assert str(config_file("gains.yaml").parent / "no_such_gains.yaml") in text
    assert str(Path(os.getcwd()) / "no_such_gains.yaml") in text
