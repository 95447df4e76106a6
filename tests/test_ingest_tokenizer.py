"""The numpy tokenizer of OpenSignals rows (gonioflow.ingest._tokenize) against independent reads.

Values are checked against ``numpy.loadtxt``, against a plain-Python reading of the tokenizer's
grammar (``_grammar`` below) and against the general reader (pandas' tokenizer and the
line-by-line diagnosis, ``_parse_rows_general``), which reads every body the tokenizer declines.
Refusals deep in large files must name the line planted and read as the general reader words
them.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from helpers import opensignals_text, plux_header, run_cli, sample
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gonioflow.errors import InputError
from gonioflow.ingest import parse_recording
from gonioflow.ingest._tokenize import CACHE_CHUNK_BYTES, MAX_DIGITS, _regular, _Scratch, int_rows
from gonioflow.ingest.opensignals_txt import _parse_rows, _parse_rows_general

HEADER_LINES = 3  # opensignals_text writes the first line, the JSON line and "# EndOfHeader"
#: The tokenizer's default chunk in this module: the "large" files cross several chunks with
#: fewer rows (the same code as with the 256 KB default, which the tests also run explicitly).
SMALL_CHUNK_BYTES = 16_384
ROWS = 1_500  # in the large files: about four chunks of SMALL_CHUNK_BYTES


@pytest.fixture(autouse=True)
def small_chunks(monkeypatch):
    """The tokenizer's default chunk here is :data:`SMALL_CHUNK_BYTES` (callers pass none)."""
    import gonioflow.ingest._tokenize as tokenize

    monkeypatch.setattr(tokenize, "CACHE_CHUNK_BYTES", SMALL_CHUNK_BYTES)



def _body(data: bytes) -> tuple[int, int]:
    """Where the rows are, as the reader cuts them: after the header, up to the last digit."""
    start = data.index(b"\n", data.index(b"# EndOfHeader")) + 1
    return start, len(data.rstrip(b" \t\r\n"))


def _grammar(body: bytes, n_cols: int) -> np.ndarray | None:
    """The tokenizer's grammar read the plain way: (n_cols, n_rows) values, or None."""
    rows = []
    for line in body.split(b"\n"):
        line = line.removesuffix(b"\r").removesuffix(b"\t")
        fields = line.split(b"\t")
        if len(fields) != n_cols or not all(re.fullmatch(rb"[0-9]{1,15}", f) for f in fields):
            return None
        rows.append([int(f) for f in fields])
    return np.array(rows, dtype=np.int64).T


def _text(rows: np.ndarray, *, eol: str = "\n", tab: bool = True, zeros=None) -> bytes:
    """Rows as text; ``zeros[r, j]`` leading zeros before value (r, j)."""
    end = ("\t" if tab else "") + eol
    if zeros is None:
        zeros = np.zeros(rows.shape, dtype=int)
    return "".join("\t".join("0" * z + str(v) for v, z in zip(row, pad, strict=True)) + end
                   for row, pad in zip(rows.tolist(), zeros.tolist(), strict=True)).encode()


def _loadtxt(body: bytes, n_cols: int) -> np.ndarray:
    lines = body.decode().replace("\r", "").splitlines()
    return np.loadtxt(lines, dtype=np.int64, delimiter="\t", usecols=range(n_cols), ndmin=2).T


def _rows(n: int, n_cols: int, seed: int) -> np.ndarray:
    """A counter, a digital line and analog values of every width 1-5 digits."""
    rng = np.random.default_rng(seed)
    rows = rng.integers(0, 65536, (n, n_cols)) // 10 ** rng.integers(0, 5, (n, n_cols))
    rows[:, 0] = np.arange(n)
    if n_cols > 1:
        rows[:, 1] = rng.integers(0, 2, n)
    return rows


@pytest.mark.parametrize("eol", ["\n", "\r\n"])
@pytest.mark.parametrize("tab", [True, False])
@pytest.mark.parametrize("chunk_bytes", [1, 100, 5000, CACHE_CHUNK_BYTES])
def test_generated_bodies_equal_loadtxt_and_the_general_reader(eol, tab, chunk_bytes):
    rows = _rows(2000, 8, seed=len(eol) + 2 * tab)
    data = b"# EndOfHeader\n" + _text(rows, eol=eol, tab=tab)
    start, stop = _body(data)
    values = int_rows(data, start, stop, 8, chunk_bytes=chunk_bytes)
    assert values is not None  # in the grammar: read here, not handed on
    np.testing.assert_array_equal(values, rows.T)
    np.testing.assert_array_equal(values, _loadtxt(data[start:stop], 8))
    np.testing.assert_array_equal(values, _parse_rows_general(data, start, stop, 8, 2, "g.txt"))
    assert values.flags.c_contiguous and values.dtype == np.int64


@pytest.mark.parametrize("eol", ["\n", "\r\n", "\t\n", "\t\r\n"])
def test_rows_of_one_layout_read_column_by_column(eol):
    # every row with the same widths: each chunk but the last takes the strided (regular) path
    n = 4000
    rows = np.column_stack([np.arange(10**5, 10**5 + n), np.arange(n) % 2,
                            np.full(n, 123456789012), 20000 + np.arange(n) % 70000 % 9999])
    data = _text(rows, eol=eol.lstrip("\t"), tab=eol.startswith("\t"))
    start, stop = 0, len(data.rstrip())
    values = int_rows(data, start, stop, 4, chunk_bytes=1000)
    np.testing.assert_array_equal(values, rows.T)
    # and the first chunk alone is taken by the regular path (a direct call, real arrays)
    cut = data.index(b"\n", 1000) + 1
    body = np.frombuffer(data, dtype=np.uint8)
    dest = np.empty((4, data.count(b"\n", 0, cut)), dtype=np.int64)
    assert _regular(body, 0, cut, dest, _Scratch(cut))
    np.testing.assert_array_equal(dest, rows[: dest.shape[1]].T)


@pytest.mark.parametrize("eol", ["\n", "\r\n"])
@pytest.mark.parametrize("regular", [True, False])
def test_every_width_up_to_fifteen_digits_in_every_column(eol, regular):
    widths = np.arange(1, MAX_DIGITS + 1)
    n = 600
    rng = np.random.default_rng(3)
    digits = widths[(np.arange(n)[:, None] + np.arange(4)) % widths.size]
    if regular:
        digits = np.broadcast_to(digits[:1], digits.shape)
    # the largest value of each width, or a random one with leading zeros to fill the width
    big = 10 ** digits.astype(object) - 1
    small = np.array([[int(rng.integers(0, 10 ** min(int(d), 18))) for d in row] for row in digits],
                     dtype=object)
    rows = np.where(rng.random(digits.shape) < 0.5, big, small).astype(np.int64)
    zeros = digits - np.array([[len(str(v)) for v in row] for row in rows.tolist()])
    data = _text(rows, eol=eol, zeros=zeros)
    values = int_rows(data, 0, len(data.rstrip()), 4, chunk_bytes=2000)
    assert values is not None
    np.testing.assert_array_equal(values, rows.T)
    np.testing.assert_array_equal(values, _loadtxt(data, 4))


@pytest.mark.parametrize("body", [
    b"0\t0000000000000001\t5\n1\t2\t3\n",      # 16 characters (leading zeros)
    b"0\t9223372036854775807\t5\n1\t2\t3\n",   # int64's largest, 19 digits
    b"0\t1234567890123456\t5\n1\t2\t3\n",      # 16 digits
])
def test_values_past_fifteen_digits_go_to_the_general_reader(body):
    data = b"# EndOfHeader\n" + body
    start, stop = _body(data)
    assert int_rows(data, start, stop, 3) is None
    np.testing.assert_array_equal(_parse_rows(data, start, stop, 3, 2, "x.txt"),
                                  _loadtxt(body, 3))


@pytest.mark.parametrize("body", [b"\t56\n1\t2\n", b"\t5\t6\n1\t2\n", b"\n1\t2\n1\t2\n",
                                  b" 1\t2\n1\t2\n"])
@pytest.mark.parametrize("rows_before", [0, 3000])
def test_a_row_that_does_not_start_with_a_digit_is_refused(body, rows_before):
    # also as the first row of a chunk, deep in a file
    before = b"# EndOfHeader\n" + _text(_rows(rows_before, 2, seed=1))
    data = before + body
    start, stop = _body(data)
    chunk = max(1, len(before) - start - 1)  # so that a chunk starts at the bad row
    assert int_rows(data, start, stop, 2, chunk_bytes=chunk) is None
    with pytest.raises(InputError) as exc:
        _parse_rows(data, start, stop, 2, 2, "x.txt")
    assert f"line {2 + rows_before}" in str(exc.value)


def test_a_line_longer_than_a_megabyte_goes_to_the_general_reader():
    data = b"# EndOfHeader\n0\t1\n" + b"1" * (1 << 20) + b"1\t2\n2\t3\n"
    start, stop = _body(data)
    assert int_rows(data, start, stop, 2) is None
    with pytest.raises(InputError, match="too large for a sample, line 3, column 1"):
        _parse_rows(data, start, stop, 2, 2, "x.txt")


def _assert_same_refusal(data: bytes, n_cols: int, line: int):
    """The refusal of the reader equals the general reader's, and names ``line``."""
    start, stop = _body(data)
    with pytest.raises(InputError) as general:
        _parse_rows_general(data, start, stop, n_cols, HEADER_LINES + 1, "big.txt")
    with pytest.raises(InputError) as ours:
        parse_recording(data, source="big.txt")
    assert str(ours.value) == str(general.value)
    assert re.search(rf"\bline {line}\b", str(ours.value)), str(ours.value)
    return str(ours.value)


BAD_VALUES = [(b"12x45", "non-integer value '12x45'"), (b" 7", "non-integer value ' 7'"),
              (b"-4", "negative value '-4'"), (b"1.5", "non-integer value '1.5'"),
              (b"1e3", "non-integer value '1e3'"), (b"", "non-integer value ''"),
              (b"+5", "non-integer value '+5'"), (b"99999999999999999999999", "too large")]


@pytest.fixture(scope="module")
def big():
    """A valid ROWS-row file (several chunks) and where each of its rows starts."""
    head = {"AA": plux_header("AA", labels=("a", "b", "c", "d", "e", "f"))}
    rows = np.column_stack([np.arange(ROWS), np.arange(ROWS) // 7 % 2,
                            _rows(ROWS, 6, seed=9)[:, :6] % 60000 + 1])
    data = opensignals_text(head, rows.tolist())
    starts = [m.end() for m in re.finditer(rb"\n", data)][HEADER_LINES - 1 : -1]
    return data, starts


def _deep_rows(data: bytes, starts: list[int]) -> list[int]:
    """Rows to spoil: one inside the tokenizer's first chunk, its last row and the second chunk's
    first (cut as it cuts them), one inside the second (the body's last chunk), the file's last.
    """
    cut = data.index(b"\n", _body(data)[0] + SMALL_CHUNK_BYTES) + 1
    first_of_second = starts.index(cut)
    return [first_of_second // 2, first_of_second - 1, first_of_second,
            (first_of_second + len(starts)) // 2, len(starts) - 1]


@pytest.mark.parametrize("value, what", BAD_VALUES)
def test_a_bad_value_deep_in_a_large_file_is_refused_at_its_line(big, value, what):
    data, starts = big
    for k in _deep_rows(data, starts)[1:]:
        at = data.index(b"\t", starts[k]) + 1  # the row's second value (DI)
        end = data.index(b"\t", at)
        spoiled = data[:at] + value + data[end:]
        message = _assert_same_refusal(spoiled, 8, HEADER_LINES + 1 + k)
        assert what in message and message.endswith(f"line {HEADER_LINES + 1 + k}, column 2")


@pytest.mark.parametrize("edit, what, below", [
    (lambda row: row.replace(b"\t", b"", 1), "row has 7 columns, expected 8", 0),
    (lambda row: row.replace(b"\t\n", b"\t5\t\n"), "row has 9 columns, expected 8", 0),
    (lambda row: re.sub(rb"^(\d+)\t\d+", rb"\1\t", row), "non-integer value ''", 0),
    (lambda row: row + b"\n", "blank line between data rows", 1),
    (lambda row: row.replace(b"\t", b"\r\t", 1), "non-integer value '", 0),
    (lambda row: row.replace(b"\t", b" \t", 1), "non-integer value '", 0),
    (lambda row: row.replace(b"\t\n", b"\x00\t\n"), "\\x00'", 0),
    (lambda row: row.replace(b"\t\n", b"\t\t\n"), "row has 9 columns, expected 8", 0),
])
def test_a_bad_row_deep_in_a_large_file_is_refused_at_its_line(big, edit, what, below):
    data, starts = big
    for k in _deep_rows(data, starts)[1:4]:  # (the last row: see the truncation test)
        end = data.index(b"\n", starts[k]) + 1
        spoiled = data[: starts[k]] + edit(data[starts[k] : end]) + data[end:]
        assert what in _assert_same_refusal(spoiled, 8, HEADER_LINES + 1 + k + below)


SEPARATORS = [b" ", b",", b"\x00", b"\x0b", b"\r", b"/", b":", b"\xff", b"\n", b"\t\t", b"\r\n"]


@pytest.mark.parametrize("separator", SEPARATORS)
def test_a_separator_other_than_one_tab_deep_in_a_large_file_is_refused_at_its_line(
        big, regular_big, separator):
    files = (big, regular_big) if b"\r" not in regular_big[0] else (regular_big,)  # big once
    for data, starts in files:
        for k in _deep_rows(data, starts)[::2]:
            at = starts[k]
            for _ in range(3):
                at = data.index(b"\t", at) + 1  # after the fourth value
            spoiled = data[: at - 1] + separator + data[at:]
            _assert_same_refusal(spoiled, 8, HEADER_LINES + 1 + k)


@pytest.fixture(scope="module", params=["\n", "\r\n"])
def regular_big(request):
    """A valid ROWS-row file whose rows all have one layout (6-digit counter, 5-digit values)."""
    head = {"AA": plux_header("AA", labels=("a", "b", "c", "d", "e", "f"))}
    rows = np.column_stack([np.arange(10**5, 10**5 + ROWS), np.arange(ROWS) // 7 % 2,
                            _rows(ROWS, 6, seed=5)[:, :6] % 50000 + 10000])
    data = opensignals_text(head, rows.tolist())
    if request.param == "\r\n":
        data = data.replace(b"\t\n", b"\t\r\n")
    starts = [m.end() for m in re.finditer(rb"\n", data)][HEADER_LINES - 1 : -1]
    return data, starts


def test_rows_of_one_layout_with_a_row_of_another_line_end(regular_big):
    data, starts = regular_big
    crlf = b"\r\n" in data
    rows = _loadtxt(data[_body(data)[0]:], 8)
    for k in _deep_rows(data, starts)[:4]:
        end = data.index(b"\n", starts[k]) + 1
        row = data[starts[k] : end]
        # the same length and digits, another line end: read when it is one, refused if not
        other = row.replace(b"\t\r\n", b"\t\t\n") if crlf else row.replace(b"\t\n", b"\r\n")
        spoiled = data[: starts[k]] + other + data[end:]
        if crlf:
            assert "row has 9 columns" in _assert_same_refusal(spoiled, 8, HEADER_LINES + 1 + k)
        else:
            start, stop = _body(spoiled)
            np.testing.assert_array_equal(int_rows(spoiled, start, stop, 8), rows)
        # a line end and a tab swapped (the same bytes, the same digits' places)
        swapped = row.replace(b"\t", b"\n", 1)
        swapped = swapped[: swapped.rindex(b"\n")] + b"\t" + swapped[swapped.rindex(b"\n") + 1 :]
        spoiled = data[: starts[k]] + swapped + data[end:]
        _assert_same_refusal(spoiled, 8, HEADER_LINES + 1 + k)


@pytest.mark.parametrize("what, value, column", [
    ("channel a (16-bit ADC) value 65536 outside 0..65535", b"65536", 3),
    ("DI value 2 outside 0..1", b"2", 2),
])
def test_an_out_of_range_value_deep_in_a_large_file_is_refused_at_its_line(big, what, value,
                                                                           column):
    data, starts = big
    for k in _deep_rows(data, starts):
        at = starts[k]
        for _ in range(column - 1):
            at = data.index(b"\t", at) + 1
        spoiled = data[:at] + value + data[data.index(b"\t", at):]
        with pytest.raises(InputError) as exc:
            parse_recording(spoiled, source="big.txt")
        assert str(exc.value) == f"big.txt: {what}, device AA, line {HEADER_LINES + 1 + k}"


def test_a_truncated_last_row_of_a_large_file_is_refused_at_its_line(big, tmp_path, capsys):
    data, starts = big
    cut = data[: data.index(b"\t", starts[-1]) + 4]  # in the last row's third value
    line = HEADER_LINES + len(starts)
    with pytest.raises(InputError, match=rf"last row is truncated \(3 of 8 values.*line {line}$"):
        parse_recording(cut, source="t.txt")
    rec = parse_recording(cut, source="t.txt", allow_truncated=True)
    assert rec.devices[0].n_rows == len(starts) - 1
    path = tmp_path / "t.txt"
    path.write_bytes(cut)
    code, _, err = run_cli(["ingest", str(path)], capsys)
    assert code == 2 and err.strip().splitlines() == [
        f"error: {path}: last row is truncated (3 of 8 values, no end of line); "
        f"--allow-truncated keeps the complete rows, line {line}"]


class _SlowSha256:
    """hashlib.sha256 taking ``delay_s`` longer (or failing with ``fail``) in ``update``."""

    real = staticmethod(__import__("hashlib").sha256)  # taken before any monkeypatch

    def __init__(self, delay_s: float = 0.0, fail: BaseException | None = None):
        self._digest, self._delay_s, self._fail = self.real(), delay_s, fail

    def update(self, data) -> None:
        import time

        time.sleep(self._delay_s)
        if self._fail is not None:
            raise self._fail
        self._digest.update(data)

    def hexdigest(self) -> str:
        return self._digest.hexdigest()


def test_a_large_files_hash_is_its_bytes_hash_and_a_refusal_leaves_no_thread(
        big, tmp_path, monkeypatch):
    """read_recording hashes the bytes while they are parsed (in a thread): the digest is
    hashlib's of the whole file; a refused file's hashing thread is waited for, not left
    running; a hash that fails is an error, never a recording with the hash of nothing.
    """
    import hashlib
    import threading

    import gonioflow.ingest as ingest

    data, starts = big
    path = tmp_path / "big.txt"
    path.write_bytes(data)
    assert ingest.read_recording(path).sha256 == hashlib.sha256(data).hexdigest()
    # a slow hash (0.3 s) and a bad row: the refusal comes after the thread has ended
    monkeypatch.setattr(ingest.hashlib, "sha256", lambda: _SlowSha256(delay_s=0.3))
    at = data.index(b"\t", starts[-2]) + 1
    path.write_bytes(data[:at] + b"x" + data[at:])
    with pytest.raises(InputError, match="non-integer value"):
        ingest.read_recording(path)
    assert [t for t in threading.enumerate() if t.name == "gonioflow-sha256"] == []
    path.write_bytes(data)
    monkeypatch.setattr(ingest.hashlib, "sha256", lambda: _SlowSha256(fail=MemoryError()))
    with pytest.raises(MemoryError):
        ingest.read_recording(path)


def test_the_large_file_itself_is_read_here(big):
    data, _ = big
    start, stop = _body(data)
    values = int_rows(data, start, stop, 8)
    assert values is not None
    np.testing.assert_array_equal(values, _parse_rows_general(data, start, stop, 8, 4, "b"))
    np.testing.assert_array_equal(values, _loadtxt(data[start:stop], 8))


@pytest.mark.parametrize("name", [
    "ecg_sample.txt", "sync_cable_light.txt", "eda_hot_surface.txt",
    "signal_sample_single_hub_cACC_2017_1_20.txt",
])
@pytest.mark.parametrize("chunk_bytes", [4096, CACHE_CHUNK_BYTES])
def test_real_files_are_read_here_to_the_general_readers_values(name, chunk_bytes):
    data = sample(name).read_bytes()
    start, stop = _body(data)
    header = json.loads(data[:start].decode().splitlines()[1][2:])
    n_cols = sum(len(d["column"]) for d in header.values())
    values = int_rows(data, start, stop, n_cols, chunk_bytes=chunk_bytes)
    assert values is not None
    np.testing.assert_array_equal(values, _parse_rows_general(data, start, stop, n_cols, 4, name))
    np.testing.assert_array_equal(values, _loadtxt(data[start:stop], n_cols))


FUZZ = settings(max_examples=150, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])
PIECES = [b"0", b"7", b"42", b"65535", b"000123", b"123456789", b"1234567890123456", b"\t",
          b"\t", b"\t", b"\n", b"\r\n", b"\t\n", b"\t\r\n", b"\r", b" ", b"-", b".", b"x", b"\n\n"]


@FUZZ
@given(rows=st.lists(st.lists(st.integers(0, 99999), min_size=3, max_size=3), min_size=1,
                     max_size=30),
       edits=st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 3),
                                st.sampled_from(PIECES)), max_size=3),
       chunk_bytes=st.sampled_from([1, 7, 40, CACHE_CHUNK_BYTES]))
def test_any_body_is_read_exactly_as_the_grammar_says_or_declined(rows, edits, chunk_bytes):
    body = bytearray(_text(np.array(rows), tab=bool(len(rows) % 2)))
    for at, drop, piece in edits:  # replace a few bytes by separators, signs, digits
        at %= len(body) + 1
        body[at : at + drop] = piece
    data = b"# EndOfHeader\n" + bytes(body)
    start, stop = _body(data)
    if stop <= start:
        return
    expected = _grammar(data[start:stop], 3)
    values = int_rows(data, start, stop, 3, chunk_bytes=chunk_bytes)
    if expected is None:
        assert values is None
        return
    assert values is not None
    np.testing.assert_array_equal(values, expected)
    # whatever is read here the general reader reads to the same values
    np.testing.assert_array_equal(values, _parse_rows_general(data, start, stop, 3, 2, "f.txt"))
