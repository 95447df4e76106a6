"""gonioflow.replay: not built yet (see the project's issues)."""
