"""Model demo: forward kinematics and joint torques of the default robot at a few poses.

This is what `make demo` runs until the orchestrator lands.
"""
from __future__ import annotations

import numpy as np

from arm_model import Robot


def main() -> None:
    robot = Robot.default()
    np.set_printoptions(precision=4, suppress=True)
    print(f"robot {robot.name!r}: {robot.n} joints {robot.joint_names} ({robot.source})")
    for label, q_deg in (("home", [0, 0, 0, 0, 0, 0]),
                         ("step target", [30, -45, 60, 20, 45, -30])):
        q = np.radians(q_deg)
        pose = robot.fkine(q)
        print(f"\n{label}: q = {q_deg} deg")
        print(f"  flange position  [m]   {pose[:3, 3]}")
        print(f"  flange z axis          {pose[:3, 2]}")
        print(f"  gravity torque G [N m] {robot.gravity(q)}")
        print(f"  diag B(q)   [kg m^2]   {np.diag(robot.inertia(q))}")
        back = robot.ikine(pose, q + 0.05)
        print(f"  ikine(fkine(q)) - q    {np.degrees(back - q)} deg")


if __name__ == "__main__":
    main()
