"""Atomic file output: write to a temporary file beside the target, then rename it into place.

A reader never sees a half-written file, and a failed write leaves no file behind.

Examples
--------
>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> write_bytes_atomic(d / "a.txt", b"hello")
>>> (d / "a.txt").read_bytes()
b'hello'
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from gonioflow.errors import InputError


@contextlib.contextmanager
def atomic_path(target: str | Path, *, directory: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; on success rename it onto ``target``.

    Parameters
    ----------
    target : str or Path
        Where the file (or directory) should end up.
    directory : bool
        Yield a temporary directory instead of a file path (the whole directory is renamed).

    Raises
    ------
    InputError
        The target cannot be written (no permission, a file where a folder should be, disk full).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> with atomic_path(d / "b.txt") as tmp:
    ...     _ = tmp.write_text("x")
    >>> (d / "b.txt").read_text()
    'x'
    """
    target = Path(target).absolute()
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        if directory:
            tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp",
                                        dir=target.parent))
        else:
            fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp",
                                        dir=target.parent)
            os.close(fd)
            tmp = Path(name)
    except OSError as exc:
        raise InputError(str(target), _cannot(exc, target)) from None
    try:
        yield tmp
        # mkstemp makes the file private (0600); give it the mode any new file gets here
        os.chmod(tmp, (0o777 if directory else 0o666) & ~_umask())
        if directory and target.exists():
            shutil.rmtree(target)
        os.replace(tmp, target)
    except BaseException as exc:
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise InputError(str(target), f"cannot be written ({exc.strerror or exc})") from None
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes_atomic(target: str | Path, data: bytes) -> None:
    """Write ``data`` to ``target`` atomically.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> write_bytes_atomic(d / "sub" / "c.bin", b"\\x00\\x01")   # makes the missing folder
    >>> (d / "sub" / "c.bin").read_bytes(), sorted(p.name for p in (d / "sub").iterdir())
    (b'\\x00\\x01', ['c.bin'])
    """
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)


def write_text_atomic(target: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8, "\\n" line ends) to ``target`` atomically.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "angle.txt"
    >>> write_text_atomic(target, "90\\N{DEGREE SIGN}\\n")
    >>> target.read_bytes()
    b'90\\xc2\\xb0\\n'
    """
    write_bytes_atomic(target, text.encode("utf-8"))


class OutputSet:
    """A command's output files written as a set: all of them in place, or none touched.

    Every file is first written into one hidden staging folder inside ``root``
    (``root/.gonioflow-XXXXXXXX.tmp/``, the targets' paths mirrored under it); nothing in
    place changes while the command works, so a refusal, a crash or a full disk during the
    writing leaves the earlier outputs untouched and nothing new behind (the staging folder and
    any folder the set created are removed). :meth:`commit` then moves the files into place
    by renames only (no data is written, so a full disk cannot strike there), in the order
    they were first written; a rename that fails is rolled back (the files already moved are
    put back as they were). Only a kill or a power cut in the middle of the renames can leave
    a mix of old and new files (and a stale staging folder, removed by the next set in that
    folder's place... or by hand).

    Use it as a context manager: the set is committed when the block ends normally and
    abandoned when it raises (``SystemExit`` included: exit after the block).

    Parameters
    ----------
    root : str or Path
        The folder the outputs go in or under (made when missing, removed again when the set
        is abandoned and the folder was made for it).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> with OutputSet(d) as outs:
    ...     outs.write_text(d / "ref.json", "{}")
    ...     outs.write_text(d / "ref.csv", "time_s\\n")
    ...     sorted(p.name for p in d.iterdir() if not p.name.startswith("."))
    []
    >>> sorted(p.name for p in d.iterdir())
    ['ref.csv', 'ref.json']
    >>> try:
    ...     with OutputSet(d) as outs:
    ...         outs.write_text(d / "ref.csv", "new")
    ...         raise ValueError("a later stage refused")
    ... except ValueError:
    ...     pass
    >>> (d / "ref.csv").read_text(), sorted(p.name for p in d.iterdir())
    ('time_s\\n', ['ref.csv', 'ref.json'])
    """

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root).absolute()
        self.staging: Path | None = None
        self._targets: dict[Path, Path] = {}     # target -> staged path, in writing order
        self._removals: list[Path] = []
        self._made: list[Path] = []              # folders made for the set (outermost first)

    # ---- the set's life
    def __enter__(self) -> OutputSet:
        self.open()
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is None:
            self.commit()
        else:
            self.abandon()

    def open(self) -> OutputSet:
        """Make the staging folder (and ``root``): an unwritable folder is refused now."""
        if self.staging is not None:
            return self
        try:
            self._make_dirs(self.root)
            self.staging = Path(tempfile.mkdtemp(prefix=".gonioflow-", suffix=".tmp",
                                                 dir=self.root))
        except OSError as exc:
            self._remove_made()
            raise InputError(str(self.root), _cannot(exc, self.root / "_")) from None
        return self

    def abandon(self) -> None:
        """Drop everything staged and the folders made for the set; the outputs in place stay."""
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)
            self.staging = None
        self._targets.clear()
        self._remove_made()

    # ---- writing
    def path(self, target: str | Path, *, directory: bool = False) -> Path:
        """The staged path to write ``target`` to (a folder when ``directory``).

        A staged folder replaces the target folder as a whole at the commit.
        """
        self.open()
        target = Path(target).absolute()
        try:
            rel = target.relative_to(self.root)
        except ValueError:
            raise InputError(str(target), f"is outside the output folder {self.root}") from None
        if not rel.parts:
            raise InputError(str(target), "is the output folder itself, not a file in it")
        staged = self.staging / "new" / rel
        try:
            staged.parent.mkdir(parents=True, exist_ok=True)
            if directory:
                staged.mkdir(exist_ok=True)
        except OSError as exc:
            raise InputError(str(target), _cannot(exc, target)) from None
        self._targets.setdefault(target, staged)
        return staged

    def staged(self, target: str | Path) -> Path:
        """Where ``target`` (a file or a folder) is now: staged when the set writes it."""
        target = Path(target).absolute()
        if self.staging is not None:
            with contextlib.suppress(ValueError):
                staged = self.staging / "new" / target.relative_to(self.root)
                if staged.exists():
                    return staged
        return target

    def write_bytes(self, target: str | Path, data: bytes) -> None:
        """Stage ``data`` as ``target``."""
        staged = self.path(target)
        try:
            with open(staged, "wb") as fh:
                fh.write(data)
        except OSError as exc:
            raise InputError(str(target), _cannot(exc)) from None

    def write_text(self, target: str | Path, text: str) -> None:
        """Stage ``text`` (UTF-8, "\\n" line ends) as ``target``."""
        self.write_bytes(target, text.encode("utf-8"))

    def remove(self, target: str | Path) -> None:
        """Remove ``target`` at the commit (an earlier run's output this run does not make)."""
        self._removals.append(Path(target).absolute())

    # ---- sharing the set with worker processes
    def share(self) -> SharedOutputs:
        """What a worker process needs to write into this set (:class:`SharedOutputs`).

        The set is opened (its staging folder made). The worker writes through
        :meth:`SharedOutputs.outputs`, a set of its own that stages into this set's folder and
        is never committed there; this process then takes its files with :meth:`adopt`, in
        the order the worker wrote them.
        """
        self.open()
        return SharedOutputs(self.root, self.staging)

    def adopt(self, written: SharedWrites) -> None:
        """Take a worker's staged files and removals into the set, in their writing order."""
        for target, staged in written.targets:
            self._targets.setdefault(Path(target), Path(staged))
        self._removals.extend(Path(t) for t in written.removals)

    # ---- committing
    def commit(self) -> None:
        """Move every staged file into place (renames only); roll back if one fails."""
        if self.staging is None:
            return
        old = self.staging / "old"
        done: list[tuple[Path, Path | None]] = []   # (target, where its old version is)
        mode_file, mode_dir = 0o666 & ~_umask(), 0o777 & ~_umask()
        try:
            old.mkdir()
            items = [(t, s) for t, s in self._targets.items()] + [
                (t, None) for t in self._removals if t not in self._targets]
            for k, (target, staged) in enumerate(items):
                self._make_dirs(target.parent)
                backup = None
                if target.exists() or target.is_symlink():
                    backup = old / str(k)
                    if staged is not None and not staged.is_dir() and target.is_file() \
                            and not target.is_symlink() and _linked(target, backup):
                        pass  # a file replaced by os.replace: never missing in between
                    else:
                        os.rename(target, backup)
                done.append((target, backup))
                if staged is not None:
                    os.chmod(staged, mode_dir if staged.is_dir() else mode_file)
                    os.replace(staged, target)
        except OSError as exc:
            for target, backup in reversed(done):
                with contextlib.suppress(OSError):
                    if backup is not None and backup.is_file() and target.is_file():
                        os.replace(backup, target)
                        continue
                    if target.is_dir() and not target.is_symlink():
                        shutil.rmtree(target)
                    elif target.exists() or target.is_symlink():
                        target.unlink()
                    if backup is not None:
                        os.rename(backup, target)
            failed = target if done else self.root
            self.abandon()
            raise InputError(str(failed), _cannot(exc)) from None
        shutil.rmtree(self.staging, ignore_errors=True)
        self.staging = None
        self._targets.clear()
        self._made.clear()

    # ---- folders made for the set
    def _make_dirs(self, folder: Path) -> None:
        missing = []
        p = folder
        while not p.exists() and p != p.parent:
            missing.append(p)
            p = p.parent
        for p in reversed(missing):
            p.mkdir()
            self._made.append(p)

    def _remove_made(self) -> None:
        for p in reversed(self._made):
            with contextlib.suppress(OSError):
                p.rmdir()  # only when empty
        self._made.clear()


@dataclass(frozen=True)
class SharedWrites:
    """A worker's writes into a shared output set: (target, staged path) pairs and removals."""

    targets: tuple[tuple[str, str], ...]
    removals: tuple[str, ...]


@dataclass(frozen=True)
class SharedOutputs:
    """An :class:`OutputSet`'s root and staging folder, to write into it from another process.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> with OutputSet(d) as outs:
    ...     shared = outs.share()                 # pickled to a worker process
    ...     mine = shared.outputs()               # in the worker
    ...     mine.write_text(d / "a.txt", "from a worker")
    ...     outs.adopt(shared.written(mine))      # back in this process
    >>> (d / "a.txt").read_text()
    'from a worker'
    """

    root: Path
    staging: Path

    def outputs(self) -> OutputSet:
        """A set staging into the shared folder; hand it to :meth:`written`, never commit it."""
        outs = OutputSet(self.root)
        outs.staging = self.staging
        return outs

    def written(self, outs: OutputSet) -> SharedWrites:
        """What ``outs`` (from :meth:`outputs`) wrote, for :meth:`OutputSet.adopt`."""
        return SharedWrites(tuple((str(t), str(s)) for t, s in outs._targets.items()),
                            tuple(str(t) for t in outs._removals))


def _linked(target: Path, backup: Path) -> bool:
    """Hard-link ``target`` as ``backup`` (False where the file system has no hard links)."""
    try:
        os.link(target, backup)
    except OSError:
        return False
    return True


def _cannot(exc: OSError, target: Path | None = None) -> str:
    """Why ``target`` cannot be written, in words: a file where a folder should be named."""
    if target is not None:
        try:
            for parent in Path(target).absolute().parents:
                if parent.exists():
                    if not parent.is_dir():
                        return f"cannot be written: {parent} is a file, not a folder"
                    break
        except OSError:  # a folder that cannot be searched: the error as the system gave it
            pass
    return f"cannot be written ({exc.strerror or exc})"
