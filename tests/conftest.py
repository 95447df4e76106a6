"""Test-suite configuration: slow modules marked, and the demo run once for the whole session.

The end-to-end modules of several seconds each are marked ``slow``. They run by default (and
in ``.ci/run``); ``pytest -m "not slow"`` leaves them out while iterating. Marking by module
here keeps the test files themselves free of it.

``gonioflow demo`` is the suite's costliest step; ``test_demo.py`` and ``test_browser.py`` both
read its output. It runs once per session (:func:`demo_run`), and under pytest-xdist's
``--dist loadscope`` the two modules are one scope (:data:`SHARED_SCOPES`), so that one worker
runs both against the one demo folder instead of each worker running the demo.

A suite started as a background job of a shell without job control (``cmd &`` in a script, a
CI runner) inherits SIGINT ignored, and so would every process it starts: the Ctrl-C tests
could not interrupt anything. :func:`pytest_configure` gives this process Python's own
handler back (its children then start with the default disposition, as from a terminal).
"""

from __future__ import annotations

import contextlib
import io
import signal
from pathlib import Path

import pytest

SLOW_MODULES = {
    "test_cli_sweep.py", "test_demo.py", "test_executors.py", "test_fuzz.py", "test_browser.py",
    "test_tune.py", "test_table6.py", "test_cli_run.py",
}


def pytest_configure(config: pytest.Config) -> None:
    """Ctrl-C raises KeyboardInterrupt here even when SIGINT was ignored at start-up."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark every test of :data:`SLOW_MODULES` as ``slow``."""
    for item in items:
        if item.path.name in SLOW_MODULES:
            item.add_marker(pytest.mark.slow)


#: Test modules scheduled as the scope of another (they share a session fixture's output).
SHARED_SCOPES = {"tests/test_browser.py": "tests/test_demo.py"}


def pytest_xdist_make_scheduler(config, log):
    """Under ``--dist loadscope``, schedule the modules of :data:`SHARED_SCOPES` together."""
    if config.getoption("dist", None) != "loadscope":
        return None
    from xdist.scheduler import LoadScopeScheduling

    class SharedScopeScheduling(LoadScopeScheduling):
        def _split_scope(self, nodeid: str) -> str:
            scope = super()._split_scope(nodeid)
            return SHARED_SCOPES.get(scope, scope)

    return SharedScopeScheduling(config, log)


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory) -> tuple[Path, int, str]:
    """``gonioflow demo`` run once: its output folder, exit code and printed output.

    The tests that use it only read the folder.
    """
    from gonioflow.cli import main

    out = tmp_path_factory.mktemp("demo") / "demo"
    buffer = io.StringIO()
    with pytest.raises(SystemExit) as exc, contextlib.redirect_stdout(buffer):
        main(["demo", "-o", str(out)])
    return out, exc.value.code, buffer.getvalue()
