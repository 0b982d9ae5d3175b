"""Standard environments."""
