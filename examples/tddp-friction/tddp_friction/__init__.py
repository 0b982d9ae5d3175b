"""tddp-friction: a model plugin for tddp, shipped as its own package."""
