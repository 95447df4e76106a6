"""Rows of non-negative integers, tokenized by numpy at near memory speed.

:func:`int_rows` reads the body of a text recording (``<digits>\\t<digits>...``, one row a line)
into an int64 array without a Python loop over rows or values. It accepts a strict grammar
only, the one real OpenSignals files are written in:

- every row holds exactly ``n_cols`` values of 1 to 15 decimal digits (no sign, point, exponent
  or space), separated by one tab;
- a row may end with one tab; rows end with ``\\n`` or ``\\r\\n``; the last row needs no end
  (the caller strips the whitespace after it);
- no blank lines, no other bytes.

Anything else makes it return ``None`` (it never raises): the caller then runs its general
reader, which accepts what it always accepted and words the refusal with its line and column.
So the files accepted here are a subset of the general reader's, read to the same values.

How. The body is cut at line ends into chunks of about :data:`CACHE_CHUNK_BYTES` (their working
arrays stay in the CPU caches), tokenized one after the other. (In two threads it was no faster
on 2 cores and took 1.5-2x the CPU time: the numpy calls are short.) Values are read
by SWAR arithmetic on 64-bit words: the 8 bytes from a value's first digit are loaded as one
word, its digits shifted to the top bytes, and pairs, quads and the eight combined by three
multiplies (D. Lemire's eight-digit parse). A chunk is read one of two ways:

- *regular*: its rows all have the first row's bytes but for digits, and digits at the same
  places (a recorder's rows mostly do: counters and 16-bit samples keep their width for
  thousands of rows). The first row is checked by a regular expression, every row's bytes
  against it in one mask-and-compare pass, and each column's words copied from the file's
  bytes at a fixed stride;
- *irregular*, any other: its bytes are checked by counts (digits, tabs, line ends; each
  carriage return before a line end), the value starts found (a digit after a non-digit), the
  words loaded from them, a value's length taken from the next start (one tab between values:
  the lengths add up to the count of digits only if every gap inside a row is one byte) and the
  line end between rows read from the four bytes before each row's start.
"""

from __future__ import annotations

import re

import numpy as np

__all__ = ["CACHE_CHUNK_BYTES", "MAX_DIGITS", "int_rows"]

CACHE_CHUNK_BYTES = 1 << 18  # a chunk's working arrays stay in the CPU caches (L2, L3)
MAX_DIGITS = 15  # two 8-byte words; longer values (leading zeros, huge numbers): general reader
_LONGEST_LINE = 1 << 20  # bytes; a longer line is left to the general reader
_FRONT = 8  # bytes before a chunk in its buffer: words stay aligned, reads before a row inside
_PAD = 32  # bytes after it, line ends: every 8-byte load stays inside, and the last value ends

_U = np.uint64
_NIBBLES = _U(0x0F0F0F0F0F0F0F0F)
_LOW_OF_16 = _U(0x00FF00FF00FF00FF)
_LOW_OF_32 = _U(0x0000FFFF0000FFFF)
_POW10 = np.array([10**k for k in range(9)], dtype=np.uint64)
# The four bytes before a row's first digit, as a little-endian word (digits read as 0x3?: every
# byte is a digit, \t, \n or \r by then): (mask, value, the line end's size) of each line end.
_LINE_ENDS = [(np.uint32(mask), np.uint32(value), size) for mask, value, size in (
    (0xFFF00000, 0x0A300000, 1),  # <digit> \n
    (0xFFFFF000, 0x0A093000, 2),  # <digit> \t \n
    (0xFFFFF000, 0x0A0D3000, 2),  # <digit> \r \n
    (0xFFFFFFF0, 0x0A0D0930, 3),  # <digit> \t \r \n
)]
_DIGITS_AS_ZERO = bytes.maketrans(b"123456789", b"000000000")
_ROW = re.compile(rb"[0-9]{1,15}(?:\t[0-9]{1,15})*\t?\r?\n")
_VALUE = re.compile(rb"[0-9]+")


def int_rows(data: bytes, start: int, stop: int, n_cols: int, *,
             chunk_bytes: int | None = None) -> np.ndarray | None:
    """The rows of ``data[start:stop]`` as an int64 array of shape (n_cols, n_rows), or None.

    Parameters
    ----------
    data : bytes
        The whole file.
    start, stop : int
        The body: from the first row's start to its last row's last digit.
    n_cols : int
        Values per row.
    chunk_bytes : int, optional
        About how many bytes are tokenized at a time (default :data:`CACHE_CHUNK_BYTES`).

    Returns
    -------
    numpy.ndarray or None
        Column-major values (each column contiguous); None when the body is not strictly in
        the grammar above (a bad byte, a wrong count of values, a blank line, a value of more
        than :data:`MAX_DIGITS` digits, ...): the caller's general reader decides then.

    Examples
    --------
    >>> int_rows(b"0\\t7\\t\\r\\n1\\t65535\\t", 0, 13, 2).tolist()
    [[0, 1], [7, 65535]]
    >>> int_rows(b"0\\t7\\n1\\t-5", 0, 8, 2) is None      # a sign: left to the general reader
    True
    """
    if n_cols < 1 or stop <= start or not 48 <= data[stop - 1] <= 57:
        return None
    if chunk_bytes is None:
        chunk_bytes = CACHE_CHUNK_BYTES
    cuts = [start]
    while cuts[-1] + chunk_bytes < stop:
        nl = data.find(b"\n", cuts[-1] + chunk_bytes, stop)
        if nl < 0:
            break
        cuts.append(nl + 1)
    cuts.append(stop)
    spans = list(zip(cuts[:-1], cuts[1:], strict=True))
    longest = max(b - a for a, b in spans)
    if longest > chunk_bytes + _LONGEST_LINE:  # no recorder writes such lines: no scratch for it
        return None
    body = np.frombuffer(data, dtype=np.uint8)
    scratch = _Scratch(longest)
    rows = [_line_ends(body[a:b], scratch) for a, b in spans]
    rows[-1] += 1  # the last row has no line end
    first_row = np.cumsum([0, *rows])
    out = np.empty((n_cols, int(first_row[-1])), dtype=np.int64)
    for i, (a, b) in enumerate(spans):
        dest = out[:, first_row[i] : first_row[i + 1]]
        if not _chunk(body, a, b, i == len(spans) - 1, dest, scratch):
            return None
    return out


class _Scratch:
    """Working arrays for chunks of up to ``size`` bytes (allocated once)."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.buf = np.empty(_FRONT + size + _PAD, dtype=np.uint8)
        self.words = self.buf[_FRONT : _FRONT + (size + _PAD) // 8 * 8].view(np.uint64)
        self.quads = np.ndarray((self.buf.size - 3,), dtype="<u4", buffer=self.buf,
                                strides=(1,))  # quads[i]: the 4 bytes from buf[i] on
        self.flags = np.empty(size, dtype=bool)
        self.flags2 = np.empty(size, dtype=bool)
        self.bytes = np.empty(size, dtype=np.uint8)
        self._layout: tuple[bytes, np.ndarray, np.ndarray] | None = None
        tokens = size // 2 + 1  # at most one value every two bytes
        self.starts, self.x, self.shift, self.tmp = (
            np.empty(tokens, dtype=np.uint64) for _ in range(4))

    def layout(self, row: bytes) -> tuple[np.ndarray, np.ndarray]:
        """``row``'s layout repeated over the chunk: (mask, masked bytes). Kept for reuse."""
        key = row.translate(_DIGITS_AS_ZERO)
        if self._layout is None or self._layout[0] != key:
            first = np.frombuffer(key, dtype=np.uint8)
            mask = np.where(first == 48, 0xF0, 0xFF).astype(np.uint8)
            reps = self.size // len(key) + 1
            self._layout = key, np.tile(mask, reps), np.tile(first & mask, reps)
        return self._layout[1], self._layout[2]


def _line_ends(chunk: np.ndarray, scratch: _Scratch) -> int:
    flags = scratch.flags[: chunk.size]
    return int(np.count_nonzero(np.equal(chunk, 10, out=flags)))


def _chunk(body: np.ndarray, a: int, b: int, last: bool, dest: np.ndarray,
           sc: _Scratch) -> bool:
    """Tokenize ``body[a:b]``, whole rows, into ``dest`` (n_cols, n_rows).

    Every row but the body's last (``last``: this chunk ends the body) ends in a line end.
    False if the chunk is not strictly in the grammar.
    """
    if int(body[a:b].max()) > 57:  # (digits are the largest bytes allowed)
        return False
    if not last and _regular(body, a, b, dest, sc):
        return True
    m = b - a
    n_rows = dest.shape[1]
    buf = sc.buf
    buf[:_FRONT] = 10
    buf[_FRONT : _FRONT + m] = body[a:b]
    buf[_FRONT + m : _FRONT + m + _PAD] = 10  # a line end after the body's last digit
    c = buf[_FRONT : _FRONT + m]
    # Bytes: digits, tabs, line ends and carriage returns (each before a line end), nothing else.
    digit = np.greater_equal(c, 48, out=sc.flags[:m])
    if not digit[0]:  # (a chunk ends in a line end, the body in a digit: int_rows cuts them so)
        return False
    n_digits = int(np.count_nonzero(digit))
    tabs = int(np.count_nonzero(np.equal(c, 9, out=sc.flags2[:m])))
    # the bytes left (line ends were counted by _line_ends) must be \r, each before a \n
    crs = m - n_digits - tabs - (n_rows - 1 if last else n_rows)
    if crs:
        at = np.flatnonzero(np.equal(c, 13, out=sc.flags2[:m]))
        if at.size != crs or np.any(buf[_FRONT + 1 + at] != 10):
            return False
    return _irregular(c, digit, n_digits, last, dest, sc)


def _regular(body: np.ndarray, a: int, b: int, dest: np.ndarray, sc: _Scratch) -> bool:
    """Read ``body[a:b]`` if its rows all have its first row's layout; False if they have not.

    The first row must be in the grammar (a regular expression says); every row must have its
    bytes but for digits, and digits where it has them. The values are then read column by
    column, each from the same place in every row (a strided view of the file's bytes).
    """
    m = b - a
    n_cols, n_rows = dest.shape
    head = body[a : min(b, a + 4096)].tobytes()
    width = head.find(b"\n") + 1
    if (width == 0 or width * n_rows != m or b + 16 > body.size
            or _ROW.fullmatch(head, 0, width) is None):
        return False
    values = [(v.start(), v.end() - v.start()) for v in _VALUE.finditer(head, 0, width)]
    if len(values) != n_cols:
        return False
    # Each row & mask == the first row's layout (0xF0 on digits: the "0x3" all digits have;
    # 0xFF on the rest, which must be the same bytes; bytes are <= "9", checked by the caller).
    mask, layout = sc.layout(head[:width])
    diff = sc.bytes[:m]
    np.bitwise_and(body[a:b], mask[:m], out=diff)
    np.bitwise_xor(diff, layout[:m], out=diff)
    if _any(diff):
        return False
    x = sc.x[: n_cols * n_rows].reshape(n_cols, n_rows)
    for j, (at, _) in enumerate(values):
        x[j] = _column(body, a + at, width, n_rows)  # (a copy is faster than a ufunc on it)
    shift = np.array([[64 - 8 * min(size, 8)] for _, size in values], dtype=np.uint64)
    np.left_shift(x, shift, out=x)  # the digits to the top bytes (at most eight)
    _number(x, out=dest.view(np.uint64))
    for j, (at, size) in enumerate(values):
        if size > 8:  # the digits after the eighth
            tail = sc.tmp[:n_rows]
            tail[...] = _column(body, a + at + 8, width, n_rows)
            np.left_shift(tail, _U(64 - 8 * (size - 8)), out=tail)
            _number(tail, out=tail)
            dest[j] = dest[j] * int(_POW10[size - 8]) + tail.view(np.int64)
    return True


def _any(a: np.ndarray) -> bool:
    """Whether a uint8 array has a nonzero byte (read eight at a time)."""
    n = a.size // 8 * 8
    return bool(a[:n].view(np.uint64).any() or a[n:].any())


def _column(buf: np.ndarray, offset: int, stride: int, count: int) -> np.ndarray:
    """The 8 bytes from ``buf[offset + k * stride]`` on, as words (a strided, unaligned view)."""
    return np.ndarray((count,), dtype="<u8", buffer=buf, offset=offset, strides=(stride,))


def _irregular(c: np.ndarray, digit: np.ndarray, n_digits: int, last: bool, dest: np.ndarray,
               sc: _Scratch) -> bool:
    """Read a chunk of rows of any layout: values located by their starts."""
    m = c.size
    n_cols, n_rows = dest.shape
    starts = sc.flags2[:m]
    starts[0] = True
    np.greater(digit[1:], digit[:-1], out=starts[1:])
    found = np.flatnonzero(starts)
    if found.size != n_rows * n_cols:
        return False
    s = sc.starts[: found.size].view(np.int64).reshape(n_cols, n_rows)  # s[j, r]: row r's j-th
    s[...] = found.reshape(n_rows, n_cols).T
    del found
    following = np.empty(n_rows, dtype=np.int64)  # where the next row starts
    following[:-1] = s[0, 1:]
    following[-1] = m  # (the body's last row: one past its last digit, digit[m - 1] above)
    last_len = following - s[-1]  # the last value's length, once its line end is taken off
    ends = following[:-1] if last else following
    if ends.size:  # (each line end follows a digit: the last values' lengths are >= 1)
        size = _line_end_sizes(sc.quads, ends + (_FRONT - 4))
        if size is None:
            return False
        last_len[: ends.size] -= size
    # Inside rows each value is taken to end one byte before the next starts. Each gap is >= 1
    # byte, so those lengths add up to the count of digits only if every gap is one byte (a
    # tab: every \n is in a line end above, and every \r before a \n).
    inside = int(s[-1].sum() - s[0].sum()) - n_rows * (n_cols - 1)
    if inside + int(last_len.sum()) != n_digits:
        return False
    x, shift, tmp = (a[: s.size].reshape(n_cols, n_rows) for a in (sc.x, sc.shift, sc.tmp))
    _load8(sc.words, s.view(np.uint64), tmp, shift, out=x)
    if n_cols > 1:  # 64 - 8 x length = 72 - 8 x (next start - start)
        np.subtract(s[1:], s[:-1], out=shift[:-1].view(np.int64))
        np.left_shift(shift[:-1], _U(3), out=shift[:-1])
        np.subtract(_U(72), shift[:-1], out=shift[:-1])
    shift[-1] = 64 - 8 * last_len
    long = shift.view(np.int64) <= 0  # 8 digits or more (9+: a counter past 10^8, say)
    if long.any():
        lengths = (64 - shift.view(np.int64)[long]) >> 3
        if lengths.max() > MAX_DIGITS:
            return False
        shift[long] = 0  # their first eight digits; the others are added below
    np.left_shift(x, shift, out=x)  # the digits to the top bytes
    _number(x, out=dest.view(np.uint64))
    if long.any():
        _long_values(sc.words, s[long], lengths, dest, long)
    return True


def _line_end_sizes(quads: np.ndarray, before: np.ndarray) -> np.ndarray | int | None:
    """The size of the line end that ends 4 bytes after each of ``before``; None if one is not."""
    word = quads[before]
    for mask, value, size in _LINE_ENDS:  # most files: one kind of line end throughout
        if (word[0] & mask) == value:
            if np.all((word & mask) == value):
                return size
            break
    sizes = np.zeros(word.size, dtype=np.int64)
    for mask, value, size in _LINE_ENDS:
        sizes[(word & mask) == value] = size
    return sizes if sizes.all() else None


def _load8(words: np.ndarray, pos: np.ndarray, tmp: np.ndarray, tmp2: np.ndarray,
           out: np.ndarray) -> np.ndarray:
    """The 8 bytes from byte ``pos[k]`` on as little-endian words, from two aligned loads."""
    index = np.right_shift(pos, _U(3), out=tmp2).view(np.int64)
    np.take(words, index, out=out, mode="clip")
    index += 1
    np.take(words, index, out=tmp, mode="clip")
    np.bitwise_and(pos, _U(7), out=tmp2)
    np.left_shift(tmp2, _U(3), out=tmp2)  # 8 x the byte offset in the first word
    np.right_shift(out, tmp2, out=out)
    np.subtract(_U(56), tmp2, out=tmp2)
    np.left_shift(tmp, tmp2, out=tmp)
    np.left_shift(tmp, _U(8), out=tmp)  # two steps: a shift by 64 (offset 0) is not defined in C
    return np.bitwise_or(out, tmp, out=out)


def _number(x: np.ndarray, out: np.ndarray) -> None:
    """The digits in the top bytes of each word (zero bytes below them) as a number, in ``out``.

    Pairs, quads and the eight are combined by multiplies (Lemire's eight-digit parse); a zero
    byte reads as a leading zero. ``x`` is overwritten.
    """
    np.bitwise_and(x, _NIBBLES, out=x)
    np.multiply(x, _U(10 * 256 + 1), out=x)
    np.right_shift(x, _U(8), out=x)
    np.bitwise_and(x, _LOW_OF_16, out=x)
    np.multiply(x, _U(100 * 65536 + 1), out=x)
    np.right_shift(x, _U(16), out=x)
    np.bitwise_and(x, _LOW_OF_32, out=x)
    np.multiply(x, _U(10000 * (1 << 32) + 1), out=x)
    np.right_shift(x, _U(32), out=out)


def _long_values(words: np.ndarray, pos: np.ndarray, lengths: np.ndarray, dest: np.ndarray,
                 long: np.ndarray) -> None:
    """Complete the tokens of 8 to :data:`MAX_DIGITS` digits at ``pos`` with their later digits.

    ``dest[long]`` holds the value of their first eight digits.
    """
    more = lengths - 8  # 0 to 7 digits in the second word
    tail, shift, tmp = (np.empty(pos.size, dtype=np.uint64) for _ in range(3))
    _load8(words, (pos + 8).view(np.uint64), tmp, shift, out=tail)
    shift[...] = 64 - 8 * np.maximum(more, 1)
    np.left_shift(tail, shift, out=tail)
    _number(tail, out=tail)
    tail[more == 0] = 0
    dest[long] = dest[long] * _POW10[more] + tail.view(np.int64)
