"""Atomic writes leave either the whole new file or nothing."""

from __future__ import annotations

import os
import re

import pytest
from helpers import SESSION

from gonioflow.atomic import atomic_path, write_bytes_atomic


def test_failure_leaves_nothing_and_keeps_the_old_file(tmp_path):
    target = tmp_path / "out.csv"
    write_bytes_atomic(target, b"old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("disk full")
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_directory_is_renamed_into_place(tmp_path):
    target = tmp_path / "session"
    with atomic_path(target, directory=True) as tmp:
        (tmp / "a.txt").write_text("a")
        assert not target.exists()
    assert (target / "a.txt").read_text() == "a"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["session"]


def test_output_set_commit_that_fails_is_rolled_back(tmp_path):
    """A rename failing half-way through the commit puts the files moved so far back."""
    from gonioflow.atomic import OutputSet
    from gonioflow.errors import InputError

    (tmp_path / "a.txt").write_text("old a")
    outs = OutputSet(tmp_path).open()
    outs.write_text(tmp_path / "a.txt", "new a")
    outs.write_text(tmp_path / "new.txt", "new")
    outs.write_text(tmp_path / "b" / "c.txt", "new c")
    (tmp_path / "b").write_text("a file where the set wants a folder")  # made meanwhile
    with pytest.raises(InputError, match="cannot be written"):
        outs.commit()
    assert (tmp_path / "a.txt").read_text() == "old a"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b"]


def test_output_set_abandoned_removes_the_folders_it_made(tmp_path):
    from gonioflow.atomic import OutputSet

    with pytest.raises(KeyError):
        with OutputSet(tmp_path / "x" / "y") as outs:
            outs.write_text(tmp_path / "x" / "y" / "z" / "f.txt", "f")
            raise KeyError("a refusal")
    assert list(tmp_path.iterdir()) == []


def test_output_set_replaces_files_keeping_others_and_removes_stale(tmp_path):
    from gonioflow.atomic import OutputSet

    for name in ("mine.txt", "ref.csv", "fivebar.csv"):
        (tmp_path / name).write_text("old")
    with OutputSet(tmp_path) as outs:
        outs.write_text(tmp_path / "ref.csv", "new")
        outs.remove(tmp_path / "fivebar.csv")  # an earlier run's, not this one's
        assert (tmp_path / "ref.csv").read_text() == "old"  # nothing in place before the end
    assert (tmp_path / "ref.csv").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt", "ref.csv"]


def test_output_set_shared_with_worker_processes_commits_their_files_in_order(tmp_path):
    """Files written by spawned workers into a shared set land at the commit, in adoption order."""
    from executor_tasks import writes_into_a_shared_set

    from gonioflow.atomic import OutputSet
    from gonioflow.studies.executors import run_tasks

    out = tmp_path / "out"
    out.mkdir()
    (out / "stale_y.txt").write_text("old")
    (out / "x.txt").write_text("old x")
    with OutputSet(out) as outs:
        shared = outs.share()
        results = dict(run_tasks(writes_into_a_shared_set,
                                 [(shared, "x", False), (shared, "y", False)],
                                 executor="process", workers=2))
        for index in sorted(results):
            outs.adopt(results[index])
        # nothing in place before the commit
        assert (out / "x.txt").read_text() == "old x" and not (out / "y.txt").exists()
        order = [t.name for t, _ in outs._targets.items()]
    assert order == ["b.txt", "x.txt", "b.txt", "y.txt"]
    pids = {(out / f"{n}.txt").read_text().split("pid ")[1] for n in "xy"}
    assert str(os.getpid()) not in pids  # written by the workers, not here
    assert (out / "x" / "b.txt").read_text().startswith("x b")
    assert sorted(p.name for p in out.iterdir()) == ["x", "x.txt", "y", "y.txt"]  # stale removed


def test_a_refusal_in_a_worker_keeps_its_words_and_the_set_leaves_nothing(tmp_path):
    from executor_tasks import writes_into_a_shared_set

    from gonioflow.atomic import OutputSet
    from gonioflow.errors import InputError
    from gonioflow.studies.executors import ExecutorError, run_tasks

    out = tmp_path / "out"
    with pytest.raises(ExecutorError) as exc, OutputSet(out) as outs:
        shared = outs.share()
        for _, written in run_tasks(writes_into_a_shared_set, [(shared, "z", True)],
                                    executor="process", workers=1):
            outs.adopt(written)
    cause = exc.value.__cause__
    assert isinstance(cause, InputError)
    assert (cause.file, cause.what, cause.where) == ("z.txt", "refused in a worker", "line 3")
    assert str(cause) == "z.txt: refused in a worker, line 3"
    assert not out.exists()  # the folder made for the set is gone again


def test_input_error_pickles_with_its_three_parts():
    import pickle

    from gonioflow.errors import InputError

    for err in (InputError("a.csv", "bad", "line 2"), InputError("b.csv", "bad")):
        back = pickle.loads(pickle.dumps(err))
        assert (back.file, back.what, back.where, str(back)) == (
            err.file, err.what, err.where, str(err))


def test_a_file_where_a_folder_should_be_is_named(tmp_path, capsys):
    """An output below a path that is a file: the file named, in words, by every writer (one
    file, an output set, a command); nothing written, the file untouched."""
    from helpers import run_cli

    from gonioflow.atomic import OutputSet, write_text_atomic
    from gonioflow.errors import InputError

    blocker = tmp_path / "results.csv"
    blocker.write_text("mine\n")
    why = f"cannot be written: {blocker} is a file, not a folder"
    with pytest.raises(InputError, match=re.escape(why)):
        write_text_atomic(blocker / "a" / "x.csv", "x")
    with pytest.raises(InputError, match=re.escape(why)):
        with OutputSet(blocker / "run") as outs:
            outs.write_text(blocker / "run" / "x.csv", "x")
    rec = tmp_path / "rec.txt"
    rec.write_bytes((SESSION / "06_heel_slide.txt").read_bytes())
    code, _, err = run_cli(["ingest", str(rec), "-o", str(blocker / "x.csv")], capsys)
    assert code == 2 and err == f"error: {blocker / 'x.csv'}: {why}\n"
    assert blocker.read_text() == "mine\n"
