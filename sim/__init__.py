"""gonioflow.sim: not built yet (see the project's issues)."""
