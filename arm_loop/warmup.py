"""Compile every numba kernel of the suite once, and say so: ``python -m arm_loop.warmup``.

The Makefile's install step runs it: the nodes' kernels (``arm_sim.warmup``) and the
in-process closed loop that ``--transport inproc``, ``make demo``'s continuous-time runs and
every sweep run (``arm_sim.compiled``: the loop and the flange errors). Without it the first
in-process run compiles for about half a minute, saying so. ROS-free.
"""
from __future__ import annotations

import sys
import time

import numpy as np

from arm_loop.run import run_closed_loop
from arm_loop.settings import ControllerSettings, LoopSettings, PlantSettings
from arm_model import Robot
from arm_model.warmup import announce
from arm_sim import compiled
from arm_sim import warmup as nodes

LOOP = (compiled._loop, compiled.flange_errors)


def compile_loop(robot: Robot) -> None:
    """The compiled loop and the flange errors, with the argument kinds a run passes (one
    compilation serves both laws, both holds and both modes: they are values, not types)."""
    run_closed_loop(LoopSettings(PlantSettings(robot, duration=0.002),
                                 ControllerSettings(robot)))
    compiled.flange_errors(robot.packed_model, np.zeros((1, robot.n)), np.zeros((1, robot.n)))


def main() -> int:
    code = nodes.main()
    start = time.perf_counter()
    say = (lambda text: print(f"arm_loop.warmup: {text}", flush=True))
    with announce(say, LOOP, "the in-process closed loop (--transport inproc, sweeps)"):
        compile_loop(Robot.default())
    say(f"the in-process loop is ready ({time.perf_counter() - start:.1f} s)")
    return code


if __name__ == "__main__":
    sys.exit(main())
