"""The first start after an install: said before it compiles, and compiled once ahead of need.

``arm_model.warmup.announce`` says "compiling the dynamics (first start after an install)"
exactly when numba's cache lacks a kernel; ``python -m arm_sim.warmup`` (the Makefile's install
step) leaves nothing for the nodes' cores to compile: each kernel they call is then a cache hit
for the very argument types they pass."""
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from arm_model import jitcache
from arm_model.warmup import COMPILING, announce

REPO = Path(__file__).resolve().parents[2]


def _module(tmp_path, name: str, cache: bool):
    (tmp_path / f"{name}.py").write_text(
        f"from numba import njit\n\n\n@njit(cache={cache})\ndef twice(x):\n    return 2.0 * x\n")
    sys.path.insert(0, str(tmp_path))
    try:
        return __import__(name).twice
    finally:
        sys.path.remove(str(tmp_path))


def test_announce_says_so_only_when_the_cache_lacks_a_kernel(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))  # empty: a fresh install
    twice = _module(tmp_path, f"announce_{os.getpid()}", cache=True)
    assert jitcache.uncached([twice]) == [twice]
    said = []
    with announce(said.append, [twice], "twice"):
        assert twice(1.5) == 3.0
    assert len(said) == 2, said
    assert said[0] == (f"{COMPILING}: twice; numba caches it in {twice._cache.cache_path} for "
                       f"later starts")
    assert said[1].startswith("compiled in ") and said[1].endswith(" s: twice")
    assert jitcache.uncached([twice]) == []  # now on disk: the next start loads it, silently
    with announce(said.append, [twice], "twice"):
        twice(2.0)
    assert len(said) == 2


def test_a_kernel_without_a_disk_cache_always_compiles(tmp_path):
    twice = _module(tmp_path, f"uncached_{os.getpid()}", cache=False)
    assert jitcache.uncached([twice]) == [twice]


# What the nodes' cores call at start and in their loops, with the argument kinds they pass:
# arrays from messages are lists made arrays, the trajectory is the planner's (read-only).
NODE_CORES = textwrap.dedent('''
    import json
    import numpy as np
    from numba.core.registry import CPUDispatcher
    from arm_model import Robot, fast, jitcache
    from arm_model.warmup import KERNELS
    from arm_sim import integrate, stops
    from arm_sim.warmup import PLANT
    from arm_control.controller import Controller
    from arm_control.laws import sampled_pd_bounds, unstable_joints
    from arm_planner.planner import make_plan
    from arm_planner.scenario import load_scenario
    from arm_sim.plant import Plant

    uncached = [f.__name__ for f in jitcache.uncached(KERNELS + PLANT)]
    robot = Robot.default()
    scenario = load_scenario("pick_place", robot)
    plan = make_plan(scenario, robot)                       # the planner
    plant = Plant(robot, scenario.initial_positions)         # the simulator: start, steps
    for _ in range(3):
        plant.step(np.asarray([0.5, -1.0, 2.0, 0.1, 0.2, 0.3]))
    near = Plant(robot, [0.0, 0.0, 0.0, 0.0, 0.0, 3.049])  # the wrist into its end stop
    near.step(np.asarray([0.0, 0.0, 0.0, 0.0, 0.0, 1000.0]))
    assert near.stops[5] == 1
    zero = np.zeros(robot.n)                                 # the controller, both laws
    for law in ("ctc", "pdg"):
        controller = Controller(robot, law, [900.0] * 6, [60.0] * 6)
        sampled_pd_bounds(robot, zero, [60.0] * 6, 1000.0, "lockstep")
        unstable_joints(robot, law, [900.0] * 6, [60.0] * 6, 1000.0, "lockstep")
        q, qd = np.asarray(plant.q.tolist()), np.asarray(plant.qd.tolist())
        controller.set_trajectory(plan.trajectory, 0.0, q, 0.0, qd)
        for k in range(3):
            controller.update(k / 1000.0, np.asarray(q.tolist())[np.arange(6)], qd)
    misses = {f"{module.__name__}.{name}": [str(s) for s in f.stats.cache_misses]
              for module in (fast, integrate, stops) for name, f in vars(module).items()
              if isinstance(f, CPUDispatcher) and f.stats.cache_misses}
    print(json.dumps({"uncached": uncached, "misses": misses}))
''')


@pytest.mark.slow  # compiles every kernel of the nodes once (~40 s)
@pytest.mark.timeout(600)
def test_the_warm_up_leaves_nothing_for_the_nodes_cores_to_compile(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO), NUMBA_CACHE_DIR=str(tmp_path / "cache"))

    def python(*args):
        done = subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True,
                              timeout=500, cwd=tmp_path)
        assert done.returncode == 0, done.stdout + done.stderr
        return done.stdout

    first = python("-m", "arm_sim.warmup")
    assert f"arm_sim.warmup: {COMPILING}: " in first and "compiled in " in first, first
    again = python("-m", "arm_sim.warmup")
    assert COMPILING not in again and "every node's kernels are ready" in again, again
    # a miss names the kernel and the argument types the warm-up did not compile (it found
    # the planner's read-only IK seed)
    result = json.loads(python("-c", NODE_CORES).splitlines()[-1])
    assert result == {"uncached": [], "misses": {}}, result
