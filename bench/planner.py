"""Planner speed: milliseconds to plan a scenario (IK of every via point, splines, limit checks,
the JointTrajectory), against the target of 50 ms for pick_place.yaml at 20 points per segment.

    .venv/bin/python bench/planner.py [--scenario pick_place] [--points 20] [--spline clamped]
                                      [--repeat 50] [--target-ms 50]

Prints the minimum, median and maximum over ``--repeat`` runs after one warm-up run, and the
split between the IK of the via points and the rest; exits 1 if the median misses the target.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time

from arm_model import Robot
from arm_planner import load_scenario, make_plan
from arm_planner.spline import SPLINE_TYPES


def timed(fn, repeat: int) -> list[float]:
    fn()  # warm-up: imports, caches
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - start) * 1e3)
    return samples


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="pick_place")
    parser.add_argument("--points", type=int, default=20, help="points per segment")
    parser.add_argument("--spline", default="clamped", choices=SPLINE_TYPES)
    parser.add_argument("--repeat", type=int, default=50)
    parser.add_argument("--target-ms", type=float, default=50.0)
    args = parser.parse_args(argv)

    robot = Robot.default()
    scenario = load_scenario(args.scenario, robot)
    result = make_plan(scenario, robot, args.spline, args.points)
    total = timed(lambda: make_plan(scenario, robot, args.spline, args.points), args.repeat)
    line = (f"{args.scenario} ({scenario.kind}), {args.points} points per segment, "
            f"{args.spline}: {len(result.trajectory.times)} knots")
    if scenario.path is not None:
        via = scenario.path.via_points(args.points, scenario.profile)
        poses = via.poses()
        seed = scenario.initial_positions

        def ik_only():
            q = seed
            for pose in poses:
                q = robot.ikine(pose, q)

        ik = timed(ik_only, args.repeat)
        line += f"; robot.ikine of all {len(poses)} via points alone: median " \
                f"{statistics.median(ik):.2f} ms"
    median = statistics.median(total)
    print(line)
    print(f"plan: min {min(total):.2f} ms, median {median:.2f} ms, max {max(total):.2f} ms "
          f"over {args.repeat} runs (target: median < {args.target_ms:g} ms) -> "
          f"{'PASS' if median < args.target_ms else 'FAIL'}")
    return 0 if median < args.target_ms else 1


if __name__ == "__main__":
    sys.exit(main())
