"""The named Model and Data of ``arm_model.fast`` (and the named tuples of ``arm_sim.compiled``)
against the positional tuples they replaced, in one process: the base commit's ``fast.py`` and
``compiled.py`` are loaded from git as modules of their own and compiled beside the current ones.

    .venv/bin/python bench/fast_named.py [--base COMMIT] [--rounds R] [--repeat N] [--seconds S]

(``bench/sweep.py`` runs it as its part 1b.)

1. Bits: the model functions on random states, and closed-loop runs of every kind (both laws,
   G off, delay, continuous hold, disturbance, wrench, friction, saturation, a wrong controller
   model, a divergence), old against new: how many output elements differ in any bit (0 wanted).
2. Speed: the pick-and-place CTC + RK4 run at 1 kHz by the old and the new loop, alternated
   ``rounds`` times (the order swapped every round, so that a drift of the machine's load
   favours neither); each round keeps the best of ``repeat`` runs of each. Printed: steps/s of
   each (best of all rounds), new / old of those bests and the median and range of the rounds'
   ratios. Target: new / old >= 0.97. Both loops are loaded alike: the new one from a copy of
   this tree's arm_sim/compiled.py. Then the control: that copy against this tree's
   arm_sim.compiled, the same code compiled twice, by the same alternation; how far its ratio
   is from 1 is what this A/B cannot resolve.
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from arm_control.controller import Controller  # noqa: E402
from arm_model import Robot, config_file, fast  # noqa: E402
from arm_model.description import read_yaml  # noqa: E402
from arm_sim import compiled  # noqa: E402
from arm_sim.disturbance import Disturbance, FlangeWrench  # noqa: E402
from arm_sim.plant import Plant  # noqa: E402

BASE = "768cd6c"  # the last commit with the positional model and data tuples
_IMPORT = "from arm_model import fast, jitcache\n"


def _git(*args: str) -> str:
    return subprocess.run(["git", "-C", str(ROOT), *args], check=True, capture_output=True,
                          text=True).stdout


def _load(name: str, source: str, folder: str):
    """``source`` as the module ``name``, its file kept in ~/.cache/arm_motion/``folder``/
    (rewritten only when it changed, so numba's cache beside it is reused)."""
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    path = cache / "arm_motion" / folder / f"{name}.py"
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.is_file() or path.read_text() != source:
        path.write_text(source)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # before it runs: a compiled module imports its fast one
    spec.loader.exec_module(module)
    return module


def load_base(commit: str = BASE):
    """(fast, compiled) modules of ``commit``'s arm_model/fast.py and arm_sim/compiled.py, the
    second calling the first (the first load compiles them, ~25 s)."""
    sha = _git("rev-parse", "--verify", f"{commit}^{{commit}}").strip()
    fast_name, compiled_name = f"base_fast_{sha[:12]}", f"base_compiled_{sha[:12]}"
    compiled_source = _git("show", f"{sha}:arm_sim/compiled.py")
    if compiled_source.count(_IMPORT) != 1:
        raise SystemExit(f"{commit}: arm_sim/compiled.py does not import fast as expected "
                         f"({_IMPORT.strip()!r})")
    folder = f"bench-base-{sha[:12]}"
    old_fast = _load(fast_name, _git("show", f"{sha}:arm_model/fast.py"), folder)
    old_compiled = _load(compiled_name, compiled_source.replace(
        _IMPORT, f"import {fast_name} as fast\nfrom arm_model import jitcache\n"), folder)
    assert old_compiled.fast is old_fast
    return old_fast, old_compiled


def load_copy():
    """This tree's arm_sim/compiled.py (calling this tree's fast.py) as a module of its own,
    compiled and loaded as the base's is, so that neither loop of the A/B is favoured by
    being the package's own, loaded first."""
    return _load("copy_compiled", Path(compiled.__file__).read_text(), "bench-copy")


# ---------------------------------------------------------------------------------------------
# 1. Bits


def _robot(name="robot.yaml", mass_factor=1.0, effort=None) -> Robot:
    data = read_yaml(config_file(name))
    for joint in data["joints"]:
        joint["link"]["mass"] *= mass_factor
        if effort is not None:
            joint["limits"]["effort"] = effort
    return Robot.from_dict(data)


def _differing(a, b) -> int:
    """Elements of two float arrays that differ in any bit (-0.0 against 0.0 and NaN too)."""
    a, b = np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float)
    if a.shape != b.shape:
        return max(a.size, b.size)
    return int(np.count_nonzero(a.view(np.int64) != b.view(np.int64)))


def model_bits(old_fast, rng, states: int = 200) -> tuple[int, int]:
    """(elements differing, elements compared) of the model functions, old against new, on
    random states of the default and the friction robot."""
    differ = total = 0
    for robot in (Robot.default(), _robot("robot_friction.yaml")):
        params = robot.packed_model
        models = {old_fast: old_fast.unpack(params), fast: fast.unpack(params)}
        datas = {old_fast: old_fast.make_data(robot.n), fast: fast.make_data(robot.n)}
        for _ in range(states):
            q = rng.uniform(-np.pi, np.pi, robot.n)
            qd, x = rng.normal(size=robot.n), 10.0 * rng.normal(size=robot.n)
            wrench = rng.normal(size=6)
            outputs = {}
            for module in (old_fast, fast):
                into_f, into_i = np.empty(robot.n), np.empty(robot.n)
                module.forward_dynamics_into(models[module], q, qd, x, wrench, datas[module],
                                             into_f)
                module.inverse_dynamics_into(models[module], q, qd, x, wrench, datas[module],
                                             into_i)
                outputs[module] = [
                    module.forward_dynamics(params, q, qd, x, wrench),
                    module.inverse_dynamics(params, q, qd, x, wrench), into_f, into_i,
                    module.inertia_matrix(params, q), module.coriolis(params, q, qd),
                    module.inertia_derivative(params, q), module.frames(params, q),
                    module.jacobian(params, q)]
            for a, b in zip(outputs[old_fast], outputs[fast], strict=True):
                differ += _differing(a, b)
                total += np.size(b)
    return differ, total


def _pair(plant_robot, controller_robot=None, *, law="ctc", kp=None, kv=None, gravity=True,
          trajectory=None, q0=None, rate_hz=1000.0, substeps=1, disturbance=None, wrench=None,
          knows_wrench=False):
    """A fresh Plant and Controller as ``arm_loop.run_closed_loop`` builds them."""
    controller_robot = controller_robot or plant_robot
    q0 = np.zeros(plant_robot.n) if q0 is None else q0
    plant = Plant(plant_robot, q0, rate_hz=rate_hz, substeps=substeps, disturbance=disturbance,
                  wrench=wrench)
    known = plant.wrench.at if knows_wrench and plant.wrench.active else None
    controller = Controller(controller_robot, law, kp, kv, gravity=gravity, wrench=known,
                            start_tolerance=np.inf, on_start_error="accept")
    if trajectory is not None:
        controller.set_trajectory(trajectory, 0.0, plant.q)
    return plant, controller


def pick_place(robot):
    from arm_planner.planner import make_plan
    from arm_planner.scenario import load_scenario, resolve
    scenario = load_scenario(resolve("pick_place"), robot)
    return scenario, make_plan(scenario, robot, "clamped", 20)


def loop_cases(robot, scenario, plan):
    """name -> (a function making a fresh (plant, controller), steps, run_loop's keywords)."""
    from arm_control.reference import JointTrajectory
    path, q0 = plan.trajectory, scenario.initial_positions
    step = JointTrajectory(robot.joint_names, [0.0], [np.deg2rad([30, -20, 40, 10, -30, 20])])
    heavy, friction = _robot(mass_factor=1.3), _robot("robot_friction.yaml", effort=8.0)
    return {
        "pick-and-place, CTC (the speed run)": (
            lambda: _pair(robot, trajectory=path, q0=q0), 5700, {}),
        "pick-and-place, PD+G, one period late": (
            lambda: _pair(robot, law="pdg", trajectory=path, q0=q0), 2000,
            {"command_delay": 1}),
        "step, PD+G without G": (
            lambda: _pair(robot, law="pdg", gravity=False, trajectory=step), 700, {}),
        "pick-and-place, continuous hold, PD+G, noise, known wrench, 2 substeps": (
            lambda: _pair(robot, law="pdg", trajectory=path, q0=q0, substeps=2,
                          disturbance=Disturbance("noise", np.full(6, 0.5), seed=11),
                          wrench=FlangeWrench([0.0, 0.0, 9.81, 0.0, 0.0, 0.0]),
                          knows_wrench=True), 1000,
            {"hold": "continuous", "controller_knows_wrench": True}),
        "pick-and-place, CTC, friction, saturated at 8 N m, controller 1.3x heavy, sine": (
            lambda: _pair(friction, heavy, trajectory=path, q0=q0,
                          disturbance=Disturbance("sine", np.full(6, 1.5), start=0.05,
                                                  frequency=7.0)), 2000, {}),
        "step, PD+G, Kv 205 at 1 kHz (wrist bound 200), noise: diverges": (
            lambda: _pair(robot, law="pdg", kv=np.full(6, 205.0), trajectory=step,
                          disturbance=Disturbance("noise", np.full(6, 0.5), seed=5)), 500, {}),
    }


def _told(keywords: dict, plant) -> dict:
    """The base commit's run_loop keywords as today's takes them: a wrench the controller
    knows is now the told wrench itself (here the plant's)."""
    keywords = dict(keywords)
    if keywords.pop("controller_knows_wrench", False):
        keywords["told_wrench"] = plant.wrench
    return keywords


def loop_bits(old_compiled, cases) -> list[tuple[str, int, int, bool]]:
    """Per case: (name, elements differing, elements compared, divergences equal)."""
    report = []
    for name, (make, steps, keywords) in cases.items():
        results = []
        for module in (old_compiled, compiled):
            plant, controller = make()
            results.append(module.run_loop(plant, controller, steps, **(
                keywords if module is old_compiled else _told(keywords, plant))))
        # today's run_loop also returns the refused (frozen) periods, which the base has not
        (t_old, rows_old, q_old, qd_old, div_old), (t_new, rows_new, q_new, qd_new, div_new) = \
            results[0], results[1][:5]
        pairs = [(t_old, t_new), (q_old, q_new), (qd_old, qd_new),
                 *zip(rows_old, rows_new, strict=True)]
        differ = sum(_differing(a, b) for a, b in pairs)
        total = sum(np.size(b) for _, b in pairs)
        report.append((name, differ, total, str(div_old) == str(div_new)))
    return report


# ---------------------------------------------------------------------------------------------
# 2. Speed


def ab(old, new, make, steps: int, rounds: int, repeat: int):
    """Steps/s of the ``old`` and ``new`` modules' run_loop on the run ``make()`` sets up,
    alternated: returns (best old, best new, each round's new / old)."""
    def best(module) -> float:
        fastest = np.inf
        for _ in range(repeat):
            plant, controller = make()  # outside the timing, as for either loop
            start = time.perf_counter()
            module.run_loop(plant, controller, steps)
            fastest = min(fastest, time.perf_counter() - start)
        return steps / fastest

    for module in (old, new):
        module.run_loop(*make(), 10)  # compile, or load the cache
    olds, news = [], []
    for round_ in range(rounds):
        if round_ % 2 == 0:
            olds.append(best(old))
            news.append(best(new))
        else:
            news.append(best(new))
            olds.append(best(old))
    return max(olds), max(news), [b / a for a, b in zip(olds, news)]


def load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def run(base: str = BASE, rounds: int = 10, repeat: int = 5, seconds: float = 5.7,
        indent: str = "") -> bool:
    """Both parts, printed; True when the bits are equal and new / old >= 0.97."""
    start = time.perf_counter()
    old_fast, old_compiled = load_base(base)
    new_compiled = load_copy()
    robot = Robot.default()
    scenario, plan = pick_place(robot)
    cases = loop_cases(robot, scenario, plan)
    differ, total = model_bits(old_fast, np.random.default_rng(0))
    print(f"{indent}bits, {base} (positional tuples) against this tree (named), {load()}")
    print(f"{indent}   model functions on random states: {differ} of {total:,} elements "
          f"differ")
    loops = loop_bits(old_compiled, cases)
    for name, loop_differ, loop_total, same_divergence in loops:
        print(f"{indent}   closed loop, {name}: {loop_differ} of {loop_total:,} elements differ"
              f"{'' if same_divergence else '; the divergences DIFFER'}")
    differ += sum(item[1] for item in loops)
    same = differ == 0 and all(item[3] for item in loops)
    print(f"{indent}   (the checks took {time.perf_counter() - start:.0f} s, compilation included)")
    make, _, _ = cases["pick-and-place, CTC (the speed run)"]
    steps = int(round(seconds * 1000.0))
    print(f"{indent}speed, pick-and-place CTC + RK4 at 1 kHz, {steps} steps, {rounds} rounds "
          f"alternated, best of {repeat} runs each ({load()})")
    old, new, ratios = ab(old_compiled, new_compiled, make, steps, rounds, repeat)
    ratio = new / old
    print(f"{indent}   old (positional) {old:10,.0f} steps/s")
    print(f"{indent}   new (named)      {new:10,.0f} steps/s   new / old = {ratio:.3f} "
          f"(target >= 0.97: {'met' if ratio >= 0.97 else 'missed'}); per round: median "
          f"{statistics.median(ratios):.3f}, {min(ratios):.3f} .. {max(ratios):.3f}")
    copied, again, control = ab(new_compiled, compiled, make, steps, rounds, repeat)
    print(f"{indent}   control, the new code twice (this tree's arm_sim.compiled against that "
          f"copy): {again / copied:.3f}; per round: median {statistics.median(control):.3f}, "
          f"{min(control):.3f} .. {max(control):.3f}: this far from 1 with no change of code   "
          f"({load()})")
    return same and ratio >= 0.97


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default=BASE, help=f"the old code's commit (default {BASE})")
    parser.add_argument("--rounds", type=int, default=10, help="alternations (default 10)")
    parser.add_argument("--repeat", type=int, default=5,
                        help="runs of each per round, the best kept (default 5)")
    parser.add_argument("--seconds", type=float, default=5.7,
                        help="sim seconds of the speed run (default: the scenario's 5.7)")
    args = parser.parse_args()
    print(f"cores: {os.cpu_count()}, {load()}")
    sys.exit(0 if run(args.base, args.rounds, args.repeat, args.seconds) else 1)


if __name__ == "__main__":
    main()
