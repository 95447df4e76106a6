"""gonioflow.filters: not built yet (see the project's issues)."""
