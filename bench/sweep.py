"""Speed of the in-process loop and of sweeps, each against a peer measured in the same run.

    .venv/bin/python -m pip install -e '.[bench]'     (pin, mujoco)
    .venv/bin/python bench/sweep.py [--seconds S] [--runs N] [--skip-sweep] [--skip-ab]

1. Steps/s of one pick-and-place run, CTC + RK4 at 1 kHz, on one core: the compiled loop
   (``run_closed_loop``'s default engine), the Python reference loop (engine="python"), and
   MuJoCo on the same arm (the URDF of ``robot_urdf``, rotor inertia as
   armature, RK4 at 1 ms, PD + bias torque computed in Python each step).
1b. The named Model and Data against the positional tuples of the commit before them
   (``bench/fast_named.py``: both compiled in this run, the same bits checked, the two loops
   alternated on the same run; new / old >= 0.97 wanted).
2. Forward dynamics per call: ours inside the compiled loop (``fast.forward_dynamics_into``),
   ours from Python (``Robot.forward_dynamics``), Pinocchio's ``aba`` from Python.
3. Sweep runs/s: serially and on a LocalCluster of 2 worker processes, the best of 3 sweeps
   each, and the per-task overhead of the Dask engine.

Every figure is printed with the load average: the machine is shared.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import fast_named  # noqa: E402
from arm_control.laws import KP_PAPER, KV_PAPER, LAWS  # noqa: E402
from arm_model import Robot, fast  # noqa: E402
from arm_loop import (ControllerSettings, LoopSettings, PlantSettings,  # noqa: E402
                      run_closed_loop)


def load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def pick_place(robot):
    from arm_planner.planner import make_plan
    from arm_planner.scenario import load_scenario, resolve
    scenario = load_scenario(resolve("pick_place"), robot)
    return scenario, make_plan(scenario, robot, "clamped", 20)


def fastest(repeat: int, run, after=lambda result: result):
    """(wall s, after(result)) of the fastest of ``repeat`` calls run(attempt), the one least
    disturbed by other processes; ``after`` runs outside the timing."""
    best = (np.inf, None)
    for attempt in range(repeat):
        start = time.perf_counter()
        result = run(attempt)
        elapsed = time.perf_counter() - start
        result = after(result)
        if elapsed < best[0]:
            best = (elapsed, result)
    return best


def steps_per_second(fn, repeat: int) -> float:
    """Best of ``repeat``: fn() -> steps (the same each call)."""
    seconds, steps = fastest(repeat, lambda _: fn())
    return steps / seconds


def mujoco_loop(robot, scenario, plan, seconds: float):
    import mujoco

    from arm_model.urdf import robot_urdf
    model = mujoco.MjModel.from_xml_string(robot_urdf(robot))
    model.opt.timestep = 0.001
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    model.dof_armature[:] = [j.motor.gear_ratio ** 2 * j.motor.rotor_inertia for j in robot.joints]
    data = mujoco.MjData(model)
    kp, kv = np.full(robot.n, KP_PAPER), np.full(robot.n, KV_PAPER)
    trajectory = plan.trajectory
    steps = int(round(seconds * 1000.0))

    def run():
        mujoco.mj_resetData(model, data)
        data.qpos[:] = scenario.initial_positions
        for k in range(steps):
            q_d, qd_d, _ = trajectory.sample(k * 0.001)
            data.qfrc_applied[:] = (kp * (q_d - data.qpos) + kv * (qd_d - data.qvel)
                                    + data.qfrc_bias)
            mujoco.mj_step(model, data)
        return steps

    mujoco.mj_forward(model, data)
    return run


def bench_loop(args) -> None:
    robot = Robot.default()
    scenario, plan = pick_place(robot)
    duration = args.seconds

    def ours(engine, seconds):
        def run():
            settings = LoopSettings(
                PlantSettings(robot, duration=seconds,
                              initial_positions=scenario.initial_positions),
                ControllerSettings(robot, control_law="ctc"))
            result = run_closed_loop(settings, plan.trajectory, engine=engine)
            return len(result.t)
        return run

    ours("compiled", 0.01)()  # compile (or load the cache)
    print(f"1. one run, pick-and-place, CTC + RK4 at 1 kHz ({load()})")
    rates = {"compiled loop": steps_per_second(ours("compiled", duration), args.repeat),
             "Python loop (reference)": steps_per_second(ours("python", min(duration, 1.0)),
                                                         args.repeat)}
    try:
        rates["MuJoCo, RK4, PD + bias from Python"] = steps_per_second(
            mujoco_loop(robot, scenario, plan, min(duration, 2.0)), args.repeat)
    except ImportError:
        print("   (mujoco not installed: pip install -e '.[bench]')")
    compiled = rates["compiled loop"]
    for name, rate in rates.items():
        print(f"   {name:40s} {rate:10,.0f} steps/s   compiled / this = {compiled / rate:5.2f}")
    print(f"   targets: >= 100,000 steps/s (stage 2: 150,000): "
          f"{'met' if compiled >= 100_000 else 'missed'} / "
          f"{'met' if compiled >= 150_000 else 'missed'}   ({load()})")


def bench_named(args) -> None:
    print(f"1b. named model and data (this tree) against the positional tuples of "
          f"{args.ab_base}, in this run")
    fast_named.run(args.ab_base, rounds=10, repeat=args.repeat, seconds=args.seconds,
                   indent="   ")


def bench_forward_dynamics(args) -> None:
    from numba import njit

    @njit(cache=False)
    def into_loop(model, q, qd, tau, wrench, count):
        data = fast.make_data(q.shape[0])
        out = np.empty(q.shape[0])
        total = 0.0
        for _ in range(count):
            q[0] += 1e-12  # a new state each call
            fast.forward_dynamics_into(model, q, qd, tau, wrench, data, out)
            total += out[0]
        return total

    robot = Robot.default()
    rng = np.random.default_rng(0)
    q, qd = rng.uniform(-2, 2, 6), rng.normal(size=6)
    tau = robot.inverse_dynamics(q, qd, rng.normal(size=6))
    model = fast.unpack(robot.packed_model)
    wrench = np.zeros(6)
    into_loop(model, q.copy(), qd, tau, wrench, 10)
    samples = []
    for _ in range(args.repeat * 5):
        start = time.perf_counter()
        into_loop(model, q.copy(), qd, tau, wrench, 20000)
        samples.append((time.perf_counter() - start) / 20000 * 1e6)
    figures = {"ours, in the compiled loop (forward_dynamics_into)": min(samples)}

    def per_call(fn):
        fn()
        best = np.inf
        for _ in range(args.repeat * 20):
            start = time.perf_counter()
            for _ in range(200):
                fn()
            best = min(best, (time.perf_counter() - start) / 200 * 1e6)
        return best

    figures["ours, from Python (Robot.forward_dynamics)"] = per_call(
        lambda: robot.forward_dynamics(q, qd, tau))
    try:
        from model import pinocchio_model
        pin_model, pin = pinocchio_model(robot)
        pin_data = pin_model.createData()
        aba = per_call(lambda: pin.aba(pin_model, pin_data, q, qd, tau))
        check = pin.aba(pin_model, pin_data, q, qd, tau)
        figures["Pinocchio aba, from Python"] = aba
    except ImportError:
        aba = None
        print("   (pin not installed: pip install -e '.[bench]')")
    print(f"2. forward dynamics, best us per call ({load()})")
    for name, us in figures.items():
        ratio = f"   / aba = {us / aba:4.2f}" if aba else ""
        print(f"   {name:52s} {us:6.2f} us{ratio}")
    if aba:
        inside = figures["ours, in the compiled loop (forward_dynamics_into)"]
        print(f"   target within 1.5x of aba: {'met' if inside <= 1.5 * aba else 'missed'} "
              f"in the loop ({inside / aba:.2f}x); from Python "
              f"{figures['ours, from Python (Robot.forward_dynamics)'] / aba:.2f}x. "
              f"(aba's armature is diagonal; ours has the rotors' full coupling: "
              f"|qdd - aba| = {np.max(np.abs(robot.forward_dynamics(q, qd, tau) - check)):.2g})")


def _cpu_seconds() -> float:
    import resource
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _noop(x):
    return x


def bench_sweep(args) -> None:
    import tempfile

    import yaml
    from dask.distributed import Client

    import arm_sweep as sweeps
    from arm_sweep.runs import _warm
    half = max(args.runs // 2, 1)
    spec = {"base": {"scenario": "pick_place", "spline": "clamped"}, "grid": {"law": list(LAWS)},
            "sample": {"method": "lhs", "n": half, "seed": 1,
                       "ranges": {"mass_scale": [0.7, 1.3], "payload_kg": [0.0, 2.0]}}}
    print(f"3. sweep of {2 * half} pick-and-place runs (CTC and PD+G, model error and payload), "
          f"best of {min(args.repeat, 3)} each ({load()})")
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "spec.yaml"
        path.write_text(yaml.safe_dump(spec))
        runs = sweeps.load_spec(path).runs()
        _warm()
        for run in runs:  # robots loaded and scenarios planned once, outside either timing
            sweeps.build(run)
        repeat = min(args.repeat, 3)
        serial_s, (serial, loop_s) = fastest(
            repeat,
            lambda attempt: sweeps.sweep(path, Path(folder) / f"serial{attempt}", workers=0,
                                         progress=False),
            lambda summary: (summary, sum(sweeps.read_results(summary.out).column("wall_s")
                                          .to_pylist())))
        start = time.perf_counter()
        with sweeps.local_cluster(2) as cluster, Client(cluster) as client:
            client.run(_warm)  # the workers open no file: the runs carry their content
            startup_s = time.perf_counter() - start
            # Dask's own cost per task: round trips of tasks that do nothing, 2 in flight
            count = 400
            begin = time.perf_counter()
            for future in [client.submit(_noop, i, pure=False) for i in range(count)]:
                future.result()
            per_task_s = (time.perf_counter() - begin) / count * 2  # 2 workers share them
            def on_cluster(attempt):
                before, main_before = client.run(_cpu_seconds), _cpu_seconds()
                summary = sweeps.sweep(path, Path(folder) / f"cluster{attempt}",
                                       client=client, progress=False)
                return summary, before, main_before

            def cpu_used(result):
                summary, before, main_before = result
                return (summary, {k: v - before[k] for k, v in client.run(_cpu_seconds).items()},
                        _cpu_seconds() - main_before)
            cluster_s, (parallel, cpu, main_cpu) = fastest(repeat, on_cluster, cpu_used)
        same = all(_rows(Path(folder) / "serial0") == _rows(Path(folder) / f"cluster{attempt}")
                   for attempt in range(repeat))
    runs = serial.done
    task_s = 2 * cluster_s / parallel.tasks  # a task's share of the two workers' time
    print(f"   serially, this process             {runs / serial_s:8.2f} runs/s "
          f"({serial_s:.2f} s; the loops alone {loop_s:.2f} s)")
    print(f"   LocalCluster, 2 worker processes   {runs / cluster_s:8.2f} runs/s "
          f"({cluster_s:.2f} s, {parallel.tasks} tasks; start-up and warm-up {startup_s:.1f} s "
          f"not counted)   speed-up {serial_s / cluster_s:.2f}x (target >= 1.7x: "
          f"{'met' if serial_s / cluster_s >= 1.7 else 'missed'})")
    print(f"   CPU the workers got: " + ", ".join(f"{v / cluster_s * 100:.0f} %" for v in
                                                 cpu.values()) + " of a core each; this "
          f"process (scheduler, client, table) {main_cpu / cluster_s * 100:.0f} %")
    print(f"   per-task overhead: {per_task_s * 1e3:.2f} ms of a task's {task_s * 1e3:.0f} ms = "
          f"{per_task_s / task_s * 100:.2f} % (target < 5 %: "
          f"{'met' if per_task_s / task_s < 0.05 else 'missed'})")
    print(f"   rows equal serial and on the cluster (wall_s aside): {same}")
    one, two = _plain_processes()
    print(f"   peer: the same loop in plain processes, no Dask: 2 at once do {2 * one / two:.2f}x "
          f"the work of 1 in the same time (1: {one:.2f} s, 2: {two:.2f} s); Dask / peer = "
          f"{serial_s / cluster_s / (2 * one / two):.2f}   ({load()})")


_PLAIN = """
from arm_model import Robot
from arm_loop import ControllerSettings, LoopSettings, PlantSettings, run_closed_loop
from arm_control.reference import JointTrajectory
import numpy as np, time
robot = Robot.default()
path = JointTrajectory(robot.joint_names, [0.0], [np.deg2rad([30, -45, 60, 20, 45, -30])])
def settings(duration):
    return LoopSettings(PlantSettings(robot, duration=duration), ControllerSettings(robot))
run_closed_loop(settings(0.01), path)
start = time.perf_counter()
for _ in range(30):
    run_closed_loop(settings(10.0), path)
print(time.perf_counter() - start)
"""


def _plain_processes() -> tuple[float, float]:
    """Wall s of a fixed amount of loop work in one process alone, and (the slower of) two
    processes doing it at once: what this machine's two cores give two processes now."""
    import subprocess

    def start():
        return subprocess.Popen([sys.executable, "-c", _PLAIN], stdout=subprocess.PIPE,
                                text=True)
    alone = start()
    one = float(alone.communicate(timeout=300)[0])
    pair = [start(), start()]
    two = max(float(p.communicate(timeout=300)[0]) for p in pair)
    return one, two


def _rows(out):
    import arm_sweep as sweeps
    rows = sweeps.read_results(out).to_pylist()
    return [repr(sorted((k, v) for k, v in row.items() if k != "wall_s")) for row in rows]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.7,
                        help="sim seconds of the loop runs (default: the scenario's 5.7)")
    parser.add_argument("--repeat", type=int, default=7, help="repetitions (best is kept)")
    parser.add_argument("--runs", type=int, default=64, help="runs of the sweep bench")
    parser.add_argument("--skip-sweep", action="store_true", help="only parts 1 and 2")
    parser.add_argument("--only-sweep", action="store_true", help="only part 3")
    parser.add_argument("--skip-ab", action="store_true", help="without part 1b")
    parser.add_argument("--ab-base", default=fast_named.BASE,
                        help=f"part 1b's old code: a commit with the positional tuples "
                             f"(default {fast_named.BASE})")
    args = parser.parse_args()
    print(f"cores: {os.cpu_count()}, {load()}")
    if not args.only_sweep:
        bench_loop(args)
        if not args.skip_ab:
            bench_named(args)
        bench_forward_dynamics(args)
    if not args.skip_sweep:
        bench_sweep(args)


if __name__ == "__main__":
    main()
