"""Every loop parameter of the simulator and the controller, through both transports.

For each parameter that changes what the closed loop computes (``Param.loop`` in the
schemas), a parameter file with a non-default value runs ``arm-motion run`` over DDS
(lockstep: three node processes and a recorder) and in process: the states must agree to
1e-12, step by step; a value the in-process path cannot honour is refused with its name. A
loop parameter added to a schema without a case here fails the first test.
"""
import numpy as np
import pytest
import yaml

from arm_model import config_file
from arm_motion import orchestrator
from arm_motion.schemas import SCHEMAS
from arm_ros import contract
from arm_ros.params import defaults

SIM, CTL, PLANNER = contract.SIMULATOR, contract.CONTROLLER, contract.PLANNER
BASE = {SIM: {"duration": 0.25}}  # 0.25 s of the pick-and-place: short, and it moves
WRENCH = [4.0, -2.0, 15.0, 0.3, 0.0, -0.2]
FRICTION = str(config_file("robot_friction.yaml"))
PDG = {"control_law": "pdg"}

# (node, parameter) -> the file's values for the case (the parameter and what it needs to
# act), and what the in-process run must say when it cannot honour it (None: it runs)
CASES = {
    (SIM, "robot_description_file"): ({SIM: {"robot_description_file": FRICTION}}, None),
    (SIM, "scenario_file"): ({SIM: {"scenario_file": "scenarios/step.yaml"},
                              PLANNER: {"scenario_file": "scenarios/step.yaml"}}, None),
    (SIM, "initial_positions"): ({SIM: {"initial_positions": [0.1, -0.2, 0.3, 0.0, 0.2, -0.1]}},
                                 None),
    (SIM, "initial_velocities"): ({SIM: {"initial_velocities": [0.05] * 6}}, None),
    (SIM, "rate_hz"): ({SIM: {"rate_hz": 500.0}}, None),
    (SIM, "mode"): ({SIM: {"mode": "realtime"}}, "arm_simulator.mode: realtime needs"),
    (SIM, "duration"): ({SIM: {"duration": 0.15}}, None),
    (SIM, "on_command_timeout"): ({SIM: {"on_command_timeout": "zero"}}, None),
    (SIM, "integrator"): ({SIM: {"integrator": "dop853", "duration": 0.05}}, None),
    (SIM, "substeps"): ({SIM: {"substeps": 3}}, None),
    (SIM, "divergence_velocity_factor"): ({SIM: {"divergence_velocity_factor": 2.0}}, None),
    (SIM, "on_divergence"): ({SIM: {"on_divergence": "exit"}}, None),
    (SIM, "disturbance_type"): ({SIM: {"disturbance_type": "step",
                                       "disturbance_magnitude": [1.0] * 6}}, None),
    (SIM, "disturbance_magnitude"): ({SIM: {"disturbance_type": "noise", "disturbance_magnitude":
                                            [0.5, 1.0, 1.5, 0.2, 0.2, 0.1]}}, None),
    (SIM, "disturbance_start"): ({SIM: {"disturbance_type": "step", "disturbance_start": 0.1,
                                        "disturbance_magnitude": [2.0] * 6}}, None),
    (SIM, "disturbance_frequency"): ({SIM: {"disturbance_type": "sine",
                                            "disturbance_frequency": 7.0,
                                            "disturbance_magnitude": [1.5] * 6}}, None),
    (SIM, "disturbance_seed"): ({SIM: {"disturbance_type": "noise", "disturbance_seed": 42,
                                       "disturbance_magnitude": [0.8] * 6}}, None),
    (SIM, "wrench"): ({SIM: {"wrench": WRENCH}}, None),
    (SIM, "wrench_start"): ({SIM: {"wrench": WRENCH, "wrench_start": 0.1}}, None),
    (SIM, "wrench_stop"): ({SIM: {"wrench": WRENCH, "wrench_stop": 0.1}}, None),
    (CTL, "robot_description_file"): ({CTL: {"robot_description_file": FRICTION}}, None),
    (CTL, "control_law"): ({CTL: PDG}, None),
    (CTL, "kp"): ({CTL: {"kp": [400.0, 500.0, 600.0, 700.0, 800.0, 1000.0]}}, None),
    (CTL, "kv"): ({CTL: {"kv": [40.0, 45.0, 50.0, 55.0, 65.0, 70.0]}}, None),
    (CTL, "gravity_compensation"): ({CTL: {**PDG, "gravity_compensation": False}}, None),
    (CTL, "start_tolerance"): ({CTL: {"start_tolerance": 0.01}}, None),
    (CTL, "on_start_error"): ({CTL: {"on_start_error": "reject"}}, None),
    # followers: the file's own value gives way to the simulator's in a run
    (CTL, "rate_hz"): ({CTL: {"rate_hz": 250.0}}, None),
    (CTL, "loop_mode"): ({CTL: {"loop_mode": "realtime"}}, None),
    (CTL, "on_sampling_bound"): ({CTL: {**PDG, "on_sampling_bound": "refuse"}}, None),
    (CTL, "wrench"): ({CTL: {"wrench": WRENCH}}, None),
    (CTL, "wrench_start"): ({CTL: {"wrench": WRENCH, "wrench_start": 0.1}}, None),
    (CTL, "wrench_stop"): ({CTL: {"wrench": WRENCH, "wrench_stop": 0.1}}, None),
}


def test_every_loop_parameter_of_the_two_nodes_has_a_case():
    loop = {(node, p.name) for node in (SIM, CTL) for p in SCHEMAS[node] if p.loop}
    assert set(CASES) == loop


def _gains(tmp_path, values: dict):
    """A parameter file: the shipped defaults, the BASE and the case's values."""
    document = {node: {"ros__parameters": defaults(schema)} for node, schema in SCHEMAS.items()}
    for changes in (BASE, values):
        for node, params in changes.items():
            document[node]["ros__parameters"].update(params)
    path = tmp_path / "gains.yaml"
    path.write_text(yaml.safe_dump(document))
    return str(path)


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """The in-process states of the BASE run with every other parameter at its default."""
    tmp_path = tmp_path_factory.mktemp("default")
    return _run(tmp_path, _gains(tmp_path, {}), "inproc").tracking


def _run(tmp_path, gains, transport):
    return orchestrator.run(orchestrator.RunOptions(
        gains=gains, transport=transport, out=str(tmp_path / transport), progress=False,
        plots=False))


@pytest.mark.slow  # three nodes and a recorder per case
@pytest.mark.timeout(240)
@pytest.mark.parametrize("case", list(CASES), ids=[f"{n}.{p}" for n, p in CASES])
def test_a_loop_parameter_gives_the_same_states_over_dds_and_in_process(tmp_path, case,
                                                                        domain_env, default_run):
    values, refused = CASES[case]
    gains = _gains(tmp_path, values)
    if refused is not None:
        with pytest.raises(ValueError, match=refused):
            _run(tmp_path, gains, "inproc")
        return
    inproc = _run(tmp_path, gains, "inproc").tracking
    dds = _run(tmp_path, gains, "dds").tracking
    np.testing.assert_array_equal(dds.t, inproc.t)
    np.testing.assert_allclose(dds.q, inproc.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(dds.qd, inproc.qd, rtol=0, atol=1e-12)
    np.testing.assert_allclose(dds.q_d, inproc.q_d, rtol=0, atol=1e-12)
    # and the value acted where it can: the run differs from the defaults' run
    node, name = case
    if (node, name) not in FOLLOWERS_AND_QUIET:
        same = len(default_run.t) == len(inproc.t) and np.array_equal(default_run.q, inproc.q)
        assert not same, "the value changed nothing"


# parameters whose non-default value leaves a run that goes well unchanged: the followers
# (the simulator's rate and mode decide), policies for what does not happen here (a timeout,
# a divergence, a start far from the trajectory, gains beyond the bound), and a divergence
# bound this run stays below
FOLLOWERS_AND_QUIET = {(CTL, "rate_hz"), (CTL, "loop_mode"), (SIM, "on_command_timeout"),
                       (SIM, "on_divergence"), (SIM, "divergence_velocity_factor"),
                       (CTL, "start_tolerance"), (CTL, "on_start_error"),
                       (CTL, "on_sampling_bound")}
