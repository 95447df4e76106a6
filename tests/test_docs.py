"""The examples in the docs run: module docstring examples and the README's Python block."""

from __future__ import annotations

import doctest
import importlib
import os
import pkgutil
import re
from pathlib import Path

import pytest

PACKAGES = ["gonioflow", "gonioflow.ingest", "gonioflow.calibrate", "gonioflow.filters",
            "gonioflow.trajectories", "gonioflow.replay", "gonioflow.sim"]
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


def test_public_functions_have_examples_somewhere():
    # every stage module that defines public functions shows at least one example
    missing = []
    for name in _modules():
        module = importlib.import_module(name)
        if module.__name__.rsplit(".", 1)[-1].startswith("cli"):  # commands: documented by --help
            continue
        publics = [v for k, v in vars(module).items() if callable(v) and not k.startswith("_")
                   and getattr(v, "__module__", "") == name]
        if publics and ">>>" not in (module.__doc__ or "") + "".join(
                (f.__doc__ or "") for f in publics):
            missing.append(name)
    assert missing == []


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
