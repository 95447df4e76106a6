"""gonioflow's exceptions: one base, :class:`GonioflowError`, for everything gonioflow refuses.

- :class:`InputError`: a file or a command-line value is refused; it renders as
  ``<file>: <what>[, <where>]`` and the command line prints it as one line and exits 2.
- Each stage raises its own ``ValueError`` subclass for bad arguments (``SimInputError``,
  ``FilterInputError``, ``ReferenceBuildError``, ...); all of them derive from
  :class:`GonioflowError` too, so ``except GonioflowError`` catches every refusal and nothing
  else (a bug stays a bug).

Examples
--------
>>> from gonioflow.sim.errors import SimInputError
>>> issubclass(SimInputError, GonioflowError), issubclass(InputError, GonioflowError)
(True, True)
"""

from __future__ import annotations


class GonioflowError(Exception):
    """The base of every exception gonioflow raises on purpose (a refusal, not a bug)."""


class InputError(GonioflowError):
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

    def __reduce__(self) -> tuple:
        """Pickle by the three parts (a refusal raised in a worker process reaches the CLI)."""
        return (type(self), (self.file, self.what, self.where))
