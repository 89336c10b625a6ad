"""The suite's ROS 2 plumbing, written once: the topic contract, the parameter schemas, the
node skeleton. Imports nothing from ``arm_motion`` (see test/test_architecture.py)."""
