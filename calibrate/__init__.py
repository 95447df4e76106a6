"""gonioflow.calibrate: not built yet (see the project's issues)."""
