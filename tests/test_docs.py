"""The examples in the docs run: module docstring examples and the README's Python block."""

from __future__ import annotations

import doctest
import importlib
import inspect
import os
import pkgutil
import re
from pathlib import Path

import pytest

PACKAGES = ["gonioflow", "gonioflow.ingest", "gonioflow.calibrate", "gonioflow.filters",
            "gonioflow.trajectories", "gonioflow.replay", "gonioflow.studies", "gonioflow.sim"]
ROOT = Path(__file__).resolve().parents[1]


def _modules():
    names = []
    for pkg_name in PACKAGES:
        pkg = importlib.import_module(pkg_name)
        names.append(pkg_name)
        names += [f"{pkg_name}.{m.name}" for m in pkgutil.iter_modules(pkg.__path__)]
    return sorted(set(names))


@pytest.mark.parametrize("name", _modules())
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


KNOWN_WITHOUT_EXAMPLES: set[str] = set()  # none: every public function shows an example


def test_every_public_function_has_its_own_example():
    # every public function of a non-CLI, non-private module shows ">>>" in its own docstring
    missing = []
    for name in _modules():
        if name.rsplit(".", 1)[-1].startswith(("cli", "_")):  # commands: --help; private: internal
            continue
        module = importlib.import_module(name)
        for attr, value in vars(module).items():
            if (inspect.isfunction(value) and not attr.startswith("_")
                    and value.__module__ == name and ">>>" not in (value.__doc__ or "")):
                missing.append(f"{name}.{attr}")
    missing = sorted(set(missing) - KNOWN_WITHOUT_EXAMPLES)
    assert not missing, "public functions without '>>>' in their docstring: " + ", ".join(missing)


def test_readme_python_block_runs_on_the_bundled_session():
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    session = ROOT / "data" / "session"
    if not (session / "calibration.txt").is_file():
        pytest.fail("the bundled session is missing data/session/calibration.txt")
    cwd = os.getcwd()
    os.chdir(session)
    try:
        namespace: dict = {}
        exec(compile(block, "README.md", "exec"), namespace)  # noqa: S102
    finally:
        os.chdir(cwd)
    assert namespace["dev"].channels[0].sensor == "GONIO"
    assert namespace["df"].columns[0] == "time_s"


def test_sweep_docs_python_block_runs():
    text = (ROOT / "docs" / "sweep.md").read_text()
    block = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    namespace: dict = {}
    exec(compile(block, "docs/sweep.md", "exec"), namespace)  # noqa: S102
    rows = namespace["rows"]
    assert [(r["height_m"], r["mass_kg"]) for r in rows] == [(1.5, 60.0), (1.5, 80.0),
                                                             (1.7, 60.0), (1.7, 80.0)]
    assert all(r["status"] == "completed" and r["knee_max_abs_error_deg"] < 10 for r in rows)


def _python_blocks(path: Path) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", path.read_text(), re.S | re.M)


DOCS_WITH_PYTHON = sorted(p.name for p in (ROOT / "docs").glob("*.md") if _python_blocks(p))


def test_the_docs_have_python_blocks():
    assert {"replay.md", "sim.md", "sweep.md"} <= set(DOCS_WITH_PYTHON)


@pytest.mark.parametrize("doc", DOCS_WITH_PYTHON)
def test_every_python_block_of_the_docs_runs(doc):
    """Each ```python block of docs/*.md runs as it stands, in a fresh namespace, beside the
    bundled session (docs/sweep.md's is checked further above)."""
    blocks = _python_blocks(ROOT / "docs" / doc)
    cwd = os.getcwd()
    os.chdir(ROOT / "data" / "session")
    try:
        for k, block in enumerate(blocks):
            exec(compile(block, f"docs/{doc} block {k + 1}", "exec"), {})  # noqa: S102
    finally:
        os.chdir(cwd)
