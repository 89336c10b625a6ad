"""Compile every numba kernel the suite's nodes run, once, and say so: ``python -m arm_sim.warmup``.

The Makefile's install step runs it, so that the first ``make demo`` or ``make test`` after an
install does not sit while four processes compile the same kernels at once; on a colcon
install run it after ``source install/setup.bash`` (the nodes otherwise compile at their first
start, saying so). The kernels are the model's (``arm_model.warmup``: kinematics for the
planner and the simulator's start pose, the control laws, forward dynamics) and the plant's
RK4 step and end stops. ROS-free.
"""
from __future__ import annotations

import sys
import time

import numpy as np

from arm_model import Robot
from arm_model.warmup import DYNAMICS, KERNELS, announce, compile_model
from arm_sim.integrate import _rk4, rk4_step
from arm_sim.plant import Plant
from arm_sim.stops import _end_stops, end_stops

PLANT = DYNAMICS + (_rk4, _end_stops)


def compile_plant(plant: Plant) -> None:
    """The plant's step compiled (or loaded) without moving it: forward dynamics, RK4 and the
    end stops with the argument kinds ``Plant.step`` passes (the plant's state, a writable
    torque, its wrench now; the stops act on copies of the state, here inside the limits)."""
    torque = np.zeros(plant.robot.n)
    wrench = plant.wrench.at(plant.t)
    plant.robot.forward_dynamics(plant.q, plant.qd, torque, wrench)
    if plant.integrator == "rk4":
        rk4_step(plant.robot, plant.q, plant.qd, torque, wrench, plant.dt, plant.substeps)
    end_stops(plant.robot, plant.position_lower, plant.position_upper, plant.q.copy(),
              plant.qd.copy())


def main() -> int:
    start = time.perf_counter()
    robot = Robot.default()
    say = (lambda text: print(f"arm_sim.warmup: {text}", flush=True))
    with announce(say, KERNELS + PLANT, "the kinematics, the control laws and the plant's "
                                        "RK4 step and end stops, for every node"):
        compile_model(robot)
        compile_plant(Plant(robot, np.zeros(robot.n)))
    say(f"every node's kernels are ready ({time.perf_counter() - start:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
