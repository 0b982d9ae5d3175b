"""Standard executors."""
