"""ament_python package arm_motion: ``colcon build`` on ROS 2 Jazzy, or ``pip install -e .``."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "arm_motion"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["arm_model*", "arm_planner*", "arm_control*", "arm_sim*",
                                    "arm_loop*", "arm_bag*", "arm_report*", "arm_sweep*",
                                    "arm_ros*", "arm_motion*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml")),
        (f"share/{PACKAGE}/config/scenarios", glob("config/scenarios/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
    ],
    python_requires=">=3.10",
    install_requires=["numpy", "scipy", "PyYAML", "numba", "rosbags", "matplotlib", "pillow",
                      "tqdm", "viser", "yourdfpy", "dask[distributed]", "pyarrow", "mcap"],
    extras_require={
        "test": ["pytest", "pytest-timeout", "hypothesis", "yourdfpy", "colcon-common-extensions",
                 "psutil", "websockets"],
        "bench": ["pin", "mujoco"],
    },
    zip_safe=True,
    maintainer="arm_motion maintainers",
    maintainer_email="arm-motion@example.com",
    description="Planning, CTC and PD+G control, and Lagrangian simulation of a six-joint arm",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "simulator = arm_sim.node:main",
            "controller = arm_control.node:main",
            "planner = arm_planner.node:main",
            "recorder = arm_bag.node:main",
            "arm-motion = arm_motion.cli:main",
        ],
    },
)
