"""Outputs as a set on a real full disk: a failed command leaves the earlier outputs as they were.

The disk is a small tmpfs mounted for the test (CI runs as root); where ``mount`` is not
allowed, the commands run in a subprocess under ``RLIMIT_FSIZE`` (a file may not grow past a
few kilobytes: the write fails with EFBIG as on a full disk). No mock: the commands write real
files with the operating system refusing them. Each test runs the command once with room (the
"earlier outputs"), then again with the disk full, and checks that the second run exited 2
with one ``error:`` line naming the cause, that every earlier file is byte for byte the same,
and that nothing new (no staging folder, no partial file) is left.
"""

from __future__ import annotations

import contextlib
import io
import os
import resource
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import session_files


def _can_mount() -> bool:
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    return True


class Disk:
    """A folder on a small disk, and a way to fill it (tmpfs) or limit file sizes (rlimit)."""

    def __init__(self, root: Path, mode: str) -> None:
        self.root, self.mode, self.limit = root, mode, None

    def fill(self, free: int) -> None:
        """Leave about ``free`` bytes free (tmpfs), or cap each file written at ``free`` bytes."""
        if self.mode == "rlimit":
            self.limit = free
            return
        filler = self.root / ".filler"
        with open(filler, "wb", buffering=0) as fh:
            with contextlib.suppress(OSError):
                while True:
                    fh.write(b"\0" * 4096)
        page = os.statvfs(self.root).f_frsize
        size = filler.stat().st_size
        os.truncate(filler, max(size - (free // page) * page, 0))

    def run(self, *argv: str) -> tuple[int, str]:
        """Run ``gonioflow ARGV``: the exit code and stderr.

        In this process where the disk itself is full (tmpfs) or nothing is limited; in a
        subprocess under the file-size limit otherwise (the limit is the process's).
        """
        limit = self.limit
        if self.mode == "tmpfs" or limit is None:
            from gonioflow.cli import main

            err = io.StringIO()
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                try:
                    main(list(argv))
                    code = 0
                except SystemExit as exc:
                    code = exc.code if isinstance(exc.code, int) else 1
            return code, err.getvalue()

        def preexec() -> None:
            if limit is not None:
                signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of a kill
                resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

        done = subprocess.run([sys.executable, "-m", "gonioflow.cli", *argv],
                              capture_output=True, text=True, preexec_fn=preexec, timeout=600)
        return done.returncode, done.stderr


@pytest.fixture
def disk(tmp_path):
    root = tmp_path / "disk"
    root.mkdir()
    if _can_mount():
        mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(root)],
                                 capture_output=True).returncode == 0
        if mounted:
            try:
                yield Disk(root, "tmpfs")
            finally:
                subprocess.run(["umount", str(root)], check=False)
            return
    if not hasattr(resource, "RLIMIT_FSIZE"):
        pytest.skip("neither a tmpfs mount (needs root) nor RLIMIT_FSIZE is available")
    yield Disk(root, "rlimit")


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """A calibration, a short heel-slide recording, its angles and reference (off the disk)."""
    return session_files(tmp_path_factory.mktemp("inputs"), rows=4000)


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != ".filler"}


def _refused_and_untouched(disk: Disk, before: dict[str, bytes], code: int, err: str) -> None:
    assert code == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines[-1].startswith("error: ") and "cannot be written" in lines[-1], err
    assert "Traceback" not in err and "internal error" not in err
    assert _snapshot(disk.root) == before  # the earlier outputs, byte for byte, and no more
    hidden = [p.name for p in disk.root.rglob(".gonioflow-*")]
    assert hidden == []


def _sizes(folder: Path) -> dict[str, int]:
    return {p.name: p.stat().st_size for p in folder.iterdir() if p.is_file()}


def test_replay_on_a_full_disk_keeps_the_earlier_folder(disk, inputs):
    # room for each file but not for all: file by file, the trace, scores and plots would be
    # replaced and the report (the largest) refused, a folder half old, half new
    out = disk.root / "replay"
    code, err = disk.run("replay", str(inputs["ref"]), "-o", str(out))
    assert code in (0, 1), err  # 1: the supervisor's stop, the folder written all the same
    before = _snapshot(disk.root)
    assert {"replay/trace.csv", "replay/scores.json", "replay/report.html"} <= set(before)
    sizes = sorted(_sizes(out).values())
    assert sizes[-1] == (out / "report.html").stat().st_size
    disk.fill(sizes[-2] + 8192)
    code, err = disk.run("replay", str(inputs["ref"]), "-o", str(out), "--kp", "120")
    _refused_and_untouched(disk, before, code, err)


def test_reference_on_a_full_disk_leaves_no_csv_without_its_sidecar(disk, inputs):
    # room for the CSV, not for the CSV and its sidecar
    out = disk.root / "r.csv"
    disk.fill(inputs["ref"].stat().st_size + 4096)
    code, err = disk.run("reference", str(inputs["angles"]), "--posture", "reclined",
                         "-o", str(out))
    _refused_and_untouched(disk, {}, code, err)


def test_reference_on_a_full_disk_keeps_the_earlier_pair(disk, inputs):
    out = disk.root / "r.csv"
    code, err = disk.run("reference", str(inputs["angles"]), "--posture", "reclined",
                         "-o", str(out))
    assert code == 0, err
    before = _snapshot(disk.root)
    assert set(before) == {"r.csv", "r.json"}
    disk.fill(4096)
    code, err = disk.run("reference", str(inputs["angles"]), "--posture", "supine",
                         "-o", str(out))
    _refused_and_untouched(disk, before, code, err)


def test_angles_with_plot_on_a_full_disk_leaves_no_csv_without_its_png(disk, inputs):
    # room for the CSV, not for the CSV and its plot
    csv, png = disk.root / "a.csv", disk.root / "a.png"
    disk.fill(inputs["angles"].stat().st_size + 8192)
    code, err = disk.run("angles", str(inputs["rec"]), "--calibration", str(inputs["cal"]),
                         "-o", str(csv), "--plot", str(png))
    _refused_and_untouched(disk, {}, code, err)


def test_run_on_a_full_disk_leaves_nothing(disk, inputs):
    # room for the angles and their plot, not for the rest of the run
    out = disk.root / "run"
    disk.fill(inputs["angles"].stat().st_size + 200_000)
    code, err = disk.run("run", str(inputs["rec"]), "--calibration", str(inputs["cal"]),
                         "--posture", "reclined", "-o", str(out))
    _refused_and_untouched(disk, {}, code, err)
    assert not out.exists()
