"""Model speed: median microseconds per call on the default robot, against Pinocchio in the same run.

    make bench            (installs the bench extra, `pin`, then runs this)
    .venv/bin/python bench/model.py [--repeat N]

Pinocchio's model is the same chain (lumped link + stator inertials, rotor
reflected inertia as diagonal armature), so the work per call is comparable;
its rnea/aba/crba are called from Python, as ours are.
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from arm_model import Robot, fast


def median_us(fn, repeat: int) -> float:
    fn()  # compile / warm caches
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(20):
            fn()
        samples.append((time.perf_counter() - start) / 20 * 1e6)
    return statistics.median(samples)


def pinocchio_model(robot: Robot):
    """The same DH chain as a Pinocchio model (joint i placed by the fixed part of T(i-1, i))."""
    import pinocchio as pin

    model = pin.Model()
    model.gravity.linear = robot.gravity_vector
    mass, com, tensor = fast.lumped_links(robot.joints)
    parent, placement = 0, pin.SE3.Identity()
    for i, joint in enumerate(robot.joints):
        joint_id = model.addJoint(parent, pin.JointModelRZ(), placement, joint.name)
        model.appendBodyToJoint(joint_id, pin.Inertia(mass[i], com[i], tensor[i]),
                                _fixed_part(joint.dh))
        model.armature[i] = joint.motor.gear_ratio ** 2 * joint.motor.rotor_inertia
        parent, placement = joint_id, _fixed_part(joint.dh)
    return model, pin


def _fixed_part(dh):
    """Tz(d) Tx(a) Rx(alpha) as an SE3 (the joint's own rotation Rz(q) is the Pinocchio joint)."""
    import pinocchio as pin

    ca, sa = np.cos(dh.alpha), np.sin(dh.alpha)
    rotation = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    return pin.SE3(rotation, np.array([dh.a, 0.0, dh.d]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=200)
    args = parser.parse_args()
    robot = Robot.default()
    rng = np.random.default_rng(0)
    q, qd, qdd = rng.uniform(-2, 2, 6), rng.normal(size=6), rng.normal(size=6)
    tau = robot.inverse_dynamics(q, qd, qdd)
    pose = robot.fkine(q)
    near = q + 0.01

    ours = {
        "inertia": lambda: robot.inertia(q),
        "gravity": lambda: robot.gravity(q),
        "coriolis": lambda: robot.coriolis(q, qd),
        "inverse_dynamics": lambda: robot.inverse_dynamics(q, qd, qdd),
        "forward_dynamics": lambda: robot.forward_dynamics(q, qd, tau),
        "fkine": lambda: robot.fkine(q),
        "jacobian": lambda: robot.jacobian(q),
        "ikine (nearby seed)": lambda: robot.ikine(pose, near),
    }
    theirs = {}
    try:
        model, pin = pinocchio_model(robot)
        data = model.createData()
        frame = model.nframes - 1
        theirs = {
            "inertia": ("crba", lambda: pin.crba(model, data, q)),
            "gravity": ("computeGeneralizedGravity",
                        lambda: pin.computeGeneralizedGravity(model, data, q)),
            "coriolis": ("computeCoriolisMatrix",
                         lambda: pin.computeCoriolisMatrix(model, data, q, qd)),
            "inverse_dynamics": ("rnea", lambda: pin.rnea(model, data, q, qd, qdd)),
            "forward_dynamics": ("aba", lambda: pin.aba(model, data, q, qd, tau)),
            "fkine": ("forwardKinematics+updateFramePlacement",
                      lambda: (pin.forwardKinematics(model, data, q),
                               pin.updateFramePlacement(model, data, frame))),
            "jacobian": ("computeFrameJacobian",
                         lambda: pin.computeFrameJacobian(model, data, q, frame,
                                                          pin.LOCAL_WORLD_ALIGNED)),
        }
        # same dynamics up to the rotor coupling terms that armature leaves out
        check = np.abs(pin.rnea(model, data, q, qd, qdd) - tau).max()
        print(f"pinocchio {pin.__version__}: |rnea - ours| = {check:.3g} N m "
              "(rotor gyroscopic coupling, which Pinocchio's diagonal armature omits)")
    except ImportError:
        print("pinocchio not installed (pip install pin, or `make bench`): ours only")

    print(f"{'function':24s} {'ours us':>9s} {'pinocchio us':>13s} {'ratio':>7s}  reference")
    for name, fn in ours.items():
        mine = median_us(fn, args.repeat)
        if name in theirs:
            label, reference = theirs[name]
            other = median_us(reference, args.repeat)
            print(f"{name:24s} {mine:9.2f} {other:13.2f} {mine / other:7.2f}  pin.{label}")
        else:
            print(f"{name:24s} {mine:9.2f} {'-':>13s} {'-':>7s}")


if __name__ == "__main__":
    main()
