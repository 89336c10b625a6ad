"""arm_planner package."""
