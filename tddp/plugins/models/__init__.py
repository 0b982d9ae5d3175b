"""Standard models (registered by name in `tddp.plugins`, imported on first use)."""
