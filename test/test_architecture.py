"""The architecture holds: which package may import what, one topic contract that the README's
table matches, one parameter schema per node that config/gains.yaml and the README's
parameter tables match, and no topic name or QoS written outside the contract. ROS-free."""
import ast
import re
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
CORES = ("arm_model", "arm_planner", "arm_control", "arm_sim")
# the loop in one process; the bag (its reading, writing, recovery, /tf and the recorder node);
# the report of a run (metrics, plots, the look shared with the viewer); the sweep
PACKAGES = (*CORES, "arm_ros", "arm_loop", "arm_bag", "arm_report", "arm_sweep", "arm_motion")
ROS_MODULES = ("rclpy", "rcl_interfaces", "sensor_msgs", "std_msgs", "trajectory_msgs",
               "rosgraph_msgs", "nav_msgs", "geometry_msgs", "builtin_interfaces", "tf2_msgs")
# the only files that may import rclpy or message packages: the node adapters, the recorder
# and the ROS plumbing package, but for its ROS-free modules (used by the bag reader, the
# orchestrator and the schemas without rclpy)
ROS_FILES = {"arm_sim/node.py", "arm_control/node.py", "arm_planner/node.py",
             "arm_bag/node.py"}
ROS_FREE_PLUMBING = {"arm_ros/__init__.py", "arm_ros/contract.py", "arm_ros/params.py",
                     "arm_ros/transport.py"}


def _imports(path: Path) -> set[str]:
    """Top-level package.module names a file imports (at any depth of the file)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _files(package: str):
    return sorted((ROOT / package).rglob("*.py"))


def _top(name: str) -> str:
    return name.split(".")[0]


@pytest.mark.parametrize("package", PACKAGES)
def test_import_rules(package):
    allowed = {  # the suite's packages each may import, besides itself
        "arm_model": set(),
        "arm_ros": {"arm_model"},
        "arm_control": {"arm_model", "arm_ros"},
        "arm_planner": {"arm_model", "arm_ros", "arm_control"},  # it makes the controller's
        # trajectory type
        # the node reads a scenario's start; the loop modes are the control laws' (their
        # sampled-stability checks are made for them)
        "arm_sim": {"arm_model", "arm_ros", "arm_planner", "arm_control"},
        # the in-process runner and the one settings value of a run: both cores' schemas
        "arm_loop": {*CORES, "arm_ros"},
        "arm_bag": {"arm_model", "arm_ros"},
        "arm_report": {"arm_model", "arm_bag"},
        "arm_sweep": {*CORES, "arm_ros", "arm_loop", "arm_report"},
        "arm_motion": {*CORES, "arm_ros", "arm_loop", "arm_bag", "arm_report", "arm_sweep"},
    }[package]
    for path in _files(package):
        rel = path.relative_to(ROOT).as_posix()
        suite = {_top(x) for x in _imports(path)} & set(PACKAGES)
        assert suite - {package} <= allowed, f"{rel} imports {sorted(suite - {package})}"
        # the cores reach the ROS plumbing only from their node and parameter schema
        if package in CORES and "arm_ros" in suite:
            assert path.name in ("node.py", "parameters.py"), f"{rel} imports arm_ros"
        ros = {_top(x) for x in _imports(path)} & set(ROS_MODULES)
        if rel not in ROS_FILES and (package != "arm_ros" or rel in ROS_FREE_PLUMBING):
            assert not ros, f"{rel} imports {sorted(ros)}: only the node adapters, the " \
                            f"recorder and arm_ros (but {sorted(ROS_FREE_PLUMBING)}) may"


def test_nothing_depends_on_the_orchestration_package():
    for path in [p for package in PACKAGES if package != "arm_motion"
                 for p in _files(package)] + [
            ROOT / "launch" / "arm.launch.py"]:
        assert "arm_motion" not in {_top(x) for x in _imports(path)}, path


def test_the_parameter_schemas_and_the_contract_import_no_ros():
    for rel in [f"{p}/parameters.py" for p in ("arm_control", "arm_planner", "arm_sim")] + [
            "arm_bag/parameters.py"] + sorted(ROS_FREE_PLUMBING):
        imports = {_top(x) for x in _imports(ROOT / rel)} & set(ROS_MODULES)
        suite = {_top(x) for x in _imports(ROOT / rel)} & {"arm_ros"}
        assert not imports, rel
        # and what they import of arm_ros is ROS-free too
        for module in {x for x in _imports(ROOT / rel) if x.startswith("arm_ros.")} if suite else ():
            assert f"{module.replace('.', '/')}.py" in ROS_FREE_PLUMBING, (rel, module)


def _readme_table(heading: str) -> list[list[str]]:
    text = (ROOT / "README.md").read_text()
    section = text[text.index(heading):]
    rows = []
    for line in section.splitlines()[1:]:
        if line.startswith("|"):
            rows.append([cell.strip() for cell in line.strip("|").split("|")])
        elif rows:
            break
    return rows[2:]  # without the header and the rule


def test_the_readme_topic_table_is_the_contract():
    from arm_ros import contract
    rows = _readme_table("## Nodes and topics")
    table = {row[0].strip("`"): row for row in rows}
    assert list(table) == [t.name for t in contract.TOPICS]
    for topic in contract.TOPICS:
        name, kind, publisher, readers, qos = table[topic.name][:5]
        assert kind == topic.short_type, topic.name
        assert publisher == topic.publisher, topic.name
        assert readers == ", ".join(topic.readers), topic.name
        assert qos == topic.qos.name, topic.name


def test_config_gains_yaml_holds_exactly_the_schemas_with_their_defaults():
    from arm_motion.schemas import SCHEMAS, gains_yaml
    from arm_ros.params import defaults
    shipped = yaml.safe_load((ROOT / "config" / "gains.yaml").read_text())
    assert list(shipped) == list(SCHEMAS)
    for node, schema in SCHEMAS.items():
        values = shipped[node]["ros__parameters"]
        assert values == defaults(schema), node
        # and the types are the declared ones (a 1000 where 1000.0 is meant fails at start)
        for param in schema:
            assert param.check(values[param.name]) == values[param.name]
            if param.kind == "float":
                assert isinstance(values[param.name], float), param.name
    # the file is the generated one, comments included
    assert (ROOT / "config" / "gains.yaml").read_text() == gains_yaml()


def test_the_readme_parameter_tables_are_the_schemas():
    from arm_motion.schemas import readme_tables
    assert readme_tables() in (ROOT / "README.md").read_text()


# Topic names and QoS profiles appear only in the contract (a change of name or depth is one line)


def _code_strings_and_calls(path: Path):
    """The string constants of a file that are not docstrings, and the names it calls."""
    tree = ast.parse(path.read_text(), str(path))
    docstrings = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr) and isinstance(
                body[0].value, ast.Constant):
            docstrings.add(id(body[0].value))
    strings = [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
               and isinstance(n.value, str) and id(n) not in docstrings]
    calls = {getattr(n.func, "id", getattr(n.func, "attr", None)) for n in ast.walk(tree)
             if isinstance(n, ast.Call)}
    return strings, calls


def test_topic_names_and_qos_are_written_only_in_the_contract():
    from arm_ros import contract
    names = {t.name for t in contract.TOPICS}
    # the tests too, but this one and the intruder of test/security (a plain rclpy node on
    # another host, which knows nothing of the suite's code)
    tests = [p for p in sorted((ROOT / "test").rglob("*.py"))
             if p.name not in ("test_architecture.py", "intruder.py")]
    sources = [p for package in PACKAGES for p in _files(package)] + sorted(
        (ROOT / "bench").glob("*.py")) + tests
    for path in sources:
        rel = path.relative_to(ROOT).as_posix()
        if rel == "arm_ros/contract.py":
            continue
        strings, calls = _code_strings_and_calls(path)
        literal = [x for x in strings if x in names]
        assert not literal, f"{rel} writes topic names {literal}: use arm_ros.contract"
        if rel != "arm_ros/qos.py" and not rel.startswith("test/"):
            assert "QoSProfile" not in calls, f"{rel} builds a QoSProfile: use arm_ros.qos"


def test_one_public_way_per_model_operation():
    """Outside arm_model, the model is used through Robot: the numpy oracle is for the tests,
    and the packed parameter vector is passed to arm_model.fast whole, never read."""
    for package in PACKAGES:
        if package == "arm_model":
            continue
        for path in _files(package):
            rel = path.relative_to(ROOT).as_posix()
            assert "arm_model.oracle" not in _imports(path), rel
            text = path.read_text()
            for token in ("packed_model[", "_unpack", "._params"):
                assert token not in text, f"{rel} reads the packed model ({token})"


def test_the_in_process_runner_uses_only_the_ros_free_plumbing():
    for path in _files("arm_loop"):
        for module in (x for x in _imports(path) if x.startswith("arm_ros")):
            assert f"{module.replace('.', '/')}.py" in ROS_FREE_PLUMBING or module == "arm_ros", \
                (path, module)


def _literals(path: Path):
    """(line, value) of every tuple or list literal of constants in a file, and of every
    float constant."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, (ast.Tuple, ast.List)) and len(node.elts) >= 2 and all(
                isinstance(e, ast.Constant) for e in node.elts):
            yield node.lineno, tuple(e.value for e in node.elts)
        elif isinstance(node, ast.Constant) and isinstance(node.value, float):
            yield node.lineno, node.value


def test_every_loop_choice_list_and_the_papers_gains_are_written_once():
    """The choices of every schema parameter (laws, loop modes, disturbance kinds, policies,
    integrators, splines) and the holds are one literal each in the whole code, and the
    paper's Kp = 900 one constant (its Kv = 60 is a number of seconds elsewhere too, so a
    literal cannot tell): everything else imports them."""
    from arm_control.laws import KP_PAPER
    from arm_loop.settings import HOLDS
    from arm_motion.schemas import SCHEMAS
    choice_lists = {tuple(p.choices) for schema in SCHEMAS.values() for p in schema
                    if p.choices} | {tuple(HOLDS)}
    places = {value: [] for value in choice_lists | {KP_PAPER}}
    sources = [p for package in PACKAGES for p in _files(package)] + sorted(
        (ROOT / "bench").glob("*.py")) + [ROOT / "launch" / "arm.launch.py"]
    for path in sources:
        for line, value in _literals(path):
            if value in places and not isinstance(value, bool):
                places[value].append(f"{path.relative_to(ROOT)}:{line}")
    for value, where in places.items():
        assert len(where) == 1, f"{value!r} is written in {where}: import it from one place"


def test_the_loop_settings_hold_exactly_the_loop_parameters_of_the_two_nodes():
    """LoopSettings' two sides are the simulator's and the controller's loop parameters (but
    the files, made content, and the controller's copies of the plant's rate and mode)."""
    import dataclasses

    from arm_control.parameters import SCHEMA as CONTROLLER
    from arm_loop.settings import ControllerSettings, PlantSettings
    from arm_sim.parameters import SCHEMA as SIMULATOR
    files = {"robot_description_file", "scenario_file"}
    for side, schema in ((PlantSettings, SIMULATOR), (ControllerSettings, CONTROLLER)):
        fields = [f.name for f in dataclasses.fields(side)]
        expected = ["robot"] + [p.name for p in schema if p.loop and p.name not in files
                                and not p.follows.startswith("arm_simulator.")]
        assert fields == expected, side.__name__
