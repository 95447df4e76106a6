"""The README's console examples run: each command, in a folder holding what it names, prints
the lines the README shows (a line ending in ``...`` is a prefix; a line ``...`` stands for
lines left out) and exits 0, or 2 where the README shows an ``error:``.

The bundled session is there as ``data/session`` and ``session``; the files the examples take
as given are made first, as a user makes them: the heel slide's Angles CSV (``calibrate`` and
``angles``), and with ``../shared`` the real ``sync_cable_light.txt`` and GON.h5's Angles CSV
(its one-joint protocol, as in ``tests/test_cli_partial_joints.py``). The design-range
``sweep`` and ``tune`` examples take seconds to minutes and are not run here (``bench/`` and
``tests/test_cli_sweep.py`` run them on smaller ranges).
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
from helpers import SAMPLES

ROOT = Path(__file__).resolve().parents[1]
NOT_RUN = {"sweep", "tune"}  # the whole design range: too long for the suite
GON_PROTOCOL = ('[second_axis]\nknee = "PORT1_CHN1"\n'
                '[[event]]\njoint = "knee"\nangle_deg = 0\ntime_s = 2.5\nsecond_axis_deg = 0\n'
                '[[event]]\njoint = "knee"\nangle_deg = 75\ntime_s = 17.0\n')


def console_examples() -> list[tuple[int, list[tuple[list[str], list[str]]]]]:
    """Each ``console`` block of the README: its line, and its commands with the lines shown."""
    text = (ROOT / "README.md").read_text()
    out = []
    for m in re.finditer(r"^( *)```console\n(.*?)^\1```", text, flags=re.S | re.M):
        indent = len(m.group(1))
        steps: list[tuple[list[str], list[str]]] = []
        for raw in m.group(2).splitlines():
            line = raw[indent:]
            if line.startswith("$ "):
                argv = shlex.split(line[2:])
                assert argv[0] == "gonioflow", line
                steps.append((argv[1:], []))
            elif line.strip():
                steps[-1][1].append(line.rstrip())
        out.append((text[: m.start()].count("\n") + 1, steps))
    return out


EXAMPLES = console_examples()


def test_the_readme_has_its_console_examples():
    commands = [argv[0] for _, steps in EXAMPLES for argv, _ in steps]
    assert len(EXAMPLES) >= 6 and {"calibrate", "reference", "replay", "ingest"} <= set(commands)
    assert NOT_RUN <= set(commands)


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """A folder with the bundled session and the inputs the examples take as given."""
    root = tmp_path_factory.mktemp("readme")
    (root / "data").symlink_to(ROOT / "data", target_is_directory=True)
    (root / "session").symlink_to(ROOT / "data" / "session", target_is_directory=True)
    given = [["calibrate", "session/calibration.txt", "--protocol",
              "session/calibration_protocol.toml", "-o", "given_cal.json"],
             ["angles", "session/06_heel_slide.txt", "--calibration", "given_cal.json", "-o",
              "heel_slide_angles.csv"]]
    if (SAMPLES / "GON.h5").is_file():
        (root / "sync_cable_light.txt").symlink_to(SAMPLES / "sync_cable_light.txt")
        (root / "gon.toml").write_text(GON_PROTOCOL)
        given += [["calibrate", str(SAMPLES / "GON.h5"), "--protocol", "gon.toml", "-o",
                   "gon_cal.json"],
                  ["angles", str(SAMPLES / "GON.h5"), "--calibration", "gon_cal.json", "-o",
                   "gon_angles.csv"]]
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(root)
        for argv in given:
            code, _, err = _run(argv)
            assert code == 0, (argv, err)
    return root


def _run(argv: list[str]) -> tuple[int, str, str]:
    """The CLI in this process, in the current folder: exit code, stdout, stderr."""
    import contextlib
    import io

    from gonioflow.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
            pytest.raises(SystemExit) as exc:
        main(argv)
    return exc.value.code, out.getvalue(), err.getvalue()


def _matches(shown: str, line: str) -> bool:
    line = line.strip()
    if shown.endswith("..."):
        return line.startswith(shown[:-3].rstrip())
    return line == shown


RUN = [(n, steps) for n, steps in EXAMPLES if not any(a[0] in NOT_RUN for a, _ in steps)]


@pytest.mark.parametrize("line, steps", RUN, ids=[f"README.md:{n}" for n, _ in RUN])
def test_a_console_example_prints_what_the_readme_shows(line, steps, workspace, monkeypatch):
    needs = [a for argv, _ in steps for a in argv if a in ("sync_cable_light.txt",
                                                          "gon_angles.csv")]
    if needs and not (workspace / needs[0]).exists():
        pytest.skip(f"README.md:{line} reads a real sample: ../shared is absent")
    monkeypatch.chdir(workspace)
    for argv, shown in steps:
        code, out, err = _run(argv)
        lines = (out + err).splitlines()
        refused = any(s.startswith("error:") for s in shown)
        assert code == (2 if refused else 0), (argv, code, err)
        at = 0
        for s in (s for s in shown if s.strip() != "..."):
            found = next((i for i in range(at, len(lines)) if _matches(s.strip(), lines[i])),
                         None)
            assert found is not None, f"README.md:{line}: `{shlex.join(argv)}` printed " \
                                      f"no line {s.strip()!r} (after line {at}):\n{out}{err}"
            at = found + 1
