"""The one exception type for bad input: it renders as ``<file>: <what>[, <where>]``."""

from __future__ import annotations


class InputError(Exception):
    """Input that gonioflow refuses, with the file, what is wrong and where.

    The command line prints it as one line ``error: <file>: <what>, <where>`` and exits 2.

    Parameters
    ----------
    file : str
        The file (or other source) the problem is in.
    what : str
        What is wrong, in plain words.
    where : str, optional
        Where: ``"line 12"``, ``"t = 3.250 s"``, a channel name.

    Examples
    --------
    >>> str(InputError("a.txt", "row has 3 columns, expected 5", "line 9"))
    'a.txt: row has 3 columns, expected 5, line 9'
    """

    def __init__(self, file: str, what: str, where: str | None = None) -> None:
        self.file = str(file)
        self.what = what
        self.where = where
        super().__init__(str(self))

    def __str__(self) -> str:
        text = f"{self.file}: {self.what}"
        return f"{text}, {self.where}" if self.where else text
