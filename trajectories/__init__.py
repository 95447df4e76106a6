"""gonioflow.trajectories: not built yet (see the project's issues)."""
