"""arm_motion package."""
