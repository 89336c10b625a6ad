"""The first start after an install compiles the dynamics: say so, and compile ahead of need.

numba compiles each kernel of ``arm_model.fast`` at its first call in a fresh install (seconds
each) and caches it on disk (``cache=True``: ``__pycache__`` beside the source, or under
NUMBA_CACHE_DIR), from where every later start loads it in milliseconds. ``announce`` says
``compiling the dynamics (first start after an install)`` before a block that will compile,
and how long it took after; ``compile_model`` calls every kernel the nodes call, with the
argument kinds they pass (numba compiles once per kind: a read-only array is another one).
``python -m arm_sim.warmup`` runs it with the plant's step (the Makefile's install step).
"""
from __future__ import annotations

import time
from contextlib import contextmanager

import numpy as np

from arm_model import fast, jitcache

COMPILING = "compiling the dynamics (first start after an install)"

# what each user of the model calls, compiled at its first call
KINEMATICS = (fast.frames, fast.solve_wrist_position)       # ikine: a scenario's start, a plan
LAWS = (fast.inverse_dynamics, fast.inertia_matrix)         # CTC, PD+G's G, the sampled bound
DYNAMICS = (fast.forward_dynamics,)                         # the plant
KERNELS = KINEMATICS + (fast.jacobian,) + LAWS + DYNAMICS


@contextmanager
def announce(say, kernels, what: str):
    """Around a block that calls ``kernels``: when any of them is not cached yet, ``say`` (a
    logger's info, print) ``COMPILING: what`` before the block and the time it took after;
    nothing when all are cached (the block then loads them in milliseconds)."""
    cold = jitcache.uncached(kernels)
    if not cold:
        yield
        return
    where = getattr(getattr(cold[0], "_cache", None), "cache_path", "memory")
    say(f"{COMPILING}: {what}; numba caches it in {where} for later starts")
    start = time.perf_counter()
    yield
    say(f"compiled in {time.perf_counter() - start:.1f} s: {what}")


def compile_model(robot) -> None:
    """Call each kernel of ``KERNELS`` on ``robot`` (an arm_model.Robot) with the float arrays
    the planner, the controller and the simulator pass (writable, and read-only where they
    pass that too): compiled, or loaded from the cache."""
    n = robot.n
    q = np.linspace(-0.5, 0.5, n)
    zero = np.zeros(n)
    robot.ikine(robot.fkine(q), q)
    seed = q.copy()
    seed.setflags(write=False)  # the planner seeds each via point with its last solution
    robot.ikine(robot.fkine(q), seed)
    robot.jacobian(q)
    robot.inertia(q)
    robot.inverse_dynamics(q, zero, zero)
    robot.gravity(q)
    robot.forward_dynamics(q, zero, zero)
