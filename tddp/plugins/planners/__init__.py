"""Standard planners."""
