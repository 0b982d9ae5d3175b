"""Standard models."""
