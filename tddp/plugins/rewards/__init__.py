"""Standard rewards."""
