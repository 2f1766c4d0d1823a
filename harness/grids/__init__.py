"""Grid construction: resolution, the compressed (row displacement) grid and its baselines."""
