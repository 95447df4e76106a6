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
        raise InputError(str(target), f"cannot be written ({exc.strerror or exc})") from None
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
