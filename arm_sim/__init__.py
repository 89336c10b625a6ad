"""arm_sim package."""
