"""The Reference file: robot joint reference in SI units, in the format ``-o``'s extension names.

Columns: ``time_s, q1_rad, q2_rad, q3_rad, dq1_rad_s, dq2_rad_s, dq3_rad_s, ddq1_rad_s2,
ddq2_rad_s2, ddq3_rad_s2`` (q1 hip, q2 knee, q3 ankle; the Nukawa paper's joint convention).

| extension | content |
|---|---|
| ``.csv`` | the columns, values at full precision (17 significant digits) |
| ``.parquet`` | the columns (needs pyarrow) |
| ``.mat`` | MATLAB/Simulink: one variable per column (named as the columns) and ``Ts`` (s) |
| ``.json`` | ``{"Ts": ..., "columns": {name: [values]}, "sidecar": {...}}`` |

The sidecar JSON (posture, limits, range-of-motion report, verification, deviation, provenance)
is written beside the file as ``<stem>.json``; for a ``.json`` output as
``<stem>.sidecar.json``. A Reference CSV and its sidecar are read back (checked) by
:func:`parse_reference` as the one :class:`~gonioflow.trajectories.reference.Reference` type.
Nothing here opens a file: the CLI reads and writes them (bytes and text in, bytes and text
out).

Examples
--------
>>> import numpy as np
>>> from gonioflow.trajectories.reference import build_reference
>>> t = np.arange(0, 4, 0.02)
>>> knee = 30 - 20 * np.cos(2 * np.pi * t / 4)
>>> ref = build_reference(t, np.stack([0 * t, knee, 0 * t], axis=1), posture="supine")
>>> frame = reference_frame(ref)
>>> list(frame.columns)[:4]
['time_s', 'q1_rad', 'q2_rad', 'q3_rad']
>>> parse_reference_csv(reference_bytes(ref, ".csv").decode(), source="r.csv").shape == \\
...     frame.shape
True
>>> back = parse_reference(reference_bytes(ref, ".csv").decode(), sidecar_text(ref),
...                        source="r.csv", sidecar_source="r.json", dt_s=0.02)
>>> bool(np.array_equal(back.q_rad, ref.q_rad)), back.position_limits_rad[1][1] > 0
(True, True)
"""

from __future__ import annotations

import io
import json
import math
import re
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gonioflow.errors import InputError
from gonioflow.jsonio import dumps, loads

if TYPE_CHECKING:
    import pandas as pd

from gonioflow.trajectories.reference import Reference

REFERENCE_COLUMNS = (
    ["time_s"] + [f"q{k}_rad" for k in (1, 2, 3)] + [f"dq{k}_rad_s" for k in (1, 2, 3)]
    + [f"ddq{k}_rad_s2" for k in (1, 2, 3)]
)
FORMATS = (".csv", ".parquet", ".mat", ".json")


SIDECAR_SCHEMA = "gonioflow.reference"
#: Plausible magnitudes of a reference's columns (rad, rad/s, rad/s^2): a joint angle past a
#: full turn, or a rate no robot joint reaches, is a unit or data error, never a motion.
MAX_ABS_Q_RAD = 2 * math.pi
MAX_ABS_DQ_RAD_S = 100.0
MAX_ABS_DDQ_RAD_S2 = 1e4
#: A median time step this long or longer, s, is taken for time stamps in milliseconds.
MILLISECOND_STEP_S = 1.0
#: How far over a kinematic limit a reference read back may be (relative): its file's
#: rounding (a CSV of 9 decimals puts a jerk 4e-6 over), not an edit (a 0.3 rad step is 10x).
READ_BACK_RTOL = 1e-3
#: How far a desired sample may lie outside the sidecar's range of motion (rounding), rad.
ROM_TOLERANCE_RAD = 1e-6


def _example_reference() -> Reference:
    from gonioflow.trajectories.reference import build_reference

    t = np.arange(0, 2, 0.02)
    return build_reference(t, np.stack([0 * t, 20 - 10 * np.cos(np.pi * t), 0 * t], axis=1),
                           posture="supine")


def reference_frame(ref: Reference) -> pd.DataFrame:
    """The reference as a DataFrame with the Reference columns.

    Examples
    --------
    >>> frame = reference_frame(_example_reference())
    >>> frame.columns[-1], bool(frame["time_s"].diff().iloc[1] == 0.02)
    ('ddq3_rad_s2', True)
    """
    import pandas as pd

    data = np.column_stack([ref.time_s, ref.q_rad, ref.dq_rad_s, ref.ddq_rad_s2])
    return pd.DataFrame(data, columns=REFERENCE_COLUMNS)


def sidecar_path(output: Path) -> Path:
    """Where the sidecar of ``output`` goes.

    Examples
    --------
    >>> sidecar_path(Path("ref.csv")).name, sidecar_path(Path("ref.json")).name
    ('ref.json', 'ref.sidecar.json')
    """
    suffix = ".sidecar.json" if output.suffix.lower() == ".json" else ".json"
    return output.with_name(output.stem + suffix)


def reference_bytes(ref: Reference, suffix: str) -> bytes:
    """The reference file's content for an extension (see the module docstring).

    Raises
    ------
    InputError
        An unsupported extension, or Parquet without pyarrow.

    Examples
    --------
    >>> import io
    >>> from scipy.io import loadmat
    >>> mat = loadmat(io.BytesIO(reference_bytes(_example_reference(), ".mat")))
    >>> float(mat["Ts"][0, 0]), mat["q2_rad"].shape[1]
    (0.02, 1)
    """
    suffix = suffix.lower()
    frame = reference_frame(ref)
    if suffix == ".csv":
        # full precision: the verification of the written samples must hold for the file
        return frame.to_csv(index=False, float_format="%.17g", lineterminator="\n").encode()
    if suffix == ".parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise InputError("reference", "Parquet output needs pyarrow: "
                             "pip install 'gonioflow[parquet]'") from None
        buf = io.BytesIO()
        frame.to_parquet(buf, index=False)
        return buf.getvalue()
    if suffix == ".mat":
        from scipy.io import savemat

        buf = io.BytesIO()
        savemat(buf, {name: frame[name].to_numpy().reshape(-1, 1) for name in frame.columns}
                | {"Ts": np.array([[ref.sidecar["dt_s"]]])})
        return buf.getvalue()
    if suffix == ".json":
        doc = {"Ts": ref.sidecar["dt_s"],
               "columns": {name: frame[name].tolist() for name in frame.columns},
               "sidecar": ref.sidecar}
        return dumps(doc).encode()
    raise InputError("reference", f"unsupported output {suffix!r}: use one of "
                     f"{', '.join(FORMATS)}")


def written_positions_rad(content: bytes, suffix: str) -> np.ndarray:
    """The q columns (n, 3) read back from a reference file's bytes, with independent readers.

    Examples
    --------
    >>> ref = _example_reference()
    >>> bool(np.array_equal(written_positions_rad(reference_bytes(ref, ".csv"), ".csv"),
    ...                     ref.q_rad))
    True
    """
    import pandas as pd

    names = ["q1_rad", "q2_rad", "q3_rad"]
    suffix = suffix.lower()
    if suffix == ".csv":
        frame = pd.read_csv(io.BytesIO(content))  # pandas reads floats exactly
        return frame[names].to_numpy(float)
    if suffix == ".parquet":
        return pd.read_parquet(io.BytesIO(content))[names].to_numpy(float)
    if suffix == ".mat":
        from scipy.io import loadmat

        mat = loadmat(io.BytesIO(content))
        return np.column_stack([mat[n][:, 0] for n in names])
    if suffix == ".json":
        cols = json.loads(content)["columns"]
        return np.column_stack([np.asarray(cols[n], dtype=float) for n in names])
    raise InputError("reference", f"unsupported output {suffix!r}")


def parse_reference_csv(text: str, *, source: str) -> pd.DataFrame:
    """Read and check a Reference CSV.

    Raises
    ------
    InputError
        Missing columns, non-finite values (their line), times that do not increase.

    Examples
    --------
    >>> text = reference_bytes(_example_reference(), ".csv").decode()
    >>> lines = text.splitlines()
    >>> lines[1] = "nan" + lines[1][lines[1].index(","):]
    >>> parse_reference_csv("\\n".join(lines), source="r.csv")
    Traceback (most recent call last):
    ...
    gonioflow.errors.InputError: r.csv: non-finite or non-numeric value in time_s, line 2
    """
    import pandas as pd

    try:
        frame = pd.read_csv(io.StringIO(text))
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise InputError(source, f"not a readable CSV ({str(exc).strip()})") from None
    return _checked_table(frame, source=source, row="line", first=2)


def _checked_table(frame: pd.DataFrame, *, source: str, row: str, first: int) -> pd.DataFrame:
    """The Reference columns of a table, checked; a bad value is named ``<row> <n>``."""
    import pandas as pd

    missing = [c for c in REFERENCE_COLUMNS if c not in frame.columns]
    if missing:
        raise InputError(source, f"missing column(s) {', '.join(missing)}")
    values = frame[list(REFERENCE_COLUMNS)].apply(pd.to_numeric, errors="coerce").to_numpy(float)
    bad = np.argwhere(~np.isfinite(values))
    if bad.size:
        r, col = map(int, bad[0])
        raise InputError(source, f"non-finite or non-numeric value in {REFERENCE_COLUMNS[col]}",
                         f"{row} {r + first}")
    if values.shape[0] < 2:
        raise InputError(source, "time_s must strictly increase over two or more rows")
    back = np.flatnonzero(np.diff(values[:, 0]) <= 0)
    if back.size:  # the first sample not after the one before it
        raise InputError(source, "time_s does not strictly increase",
                         f"{row} {int(back[0]) + 1 + first}")
    step = float(np.median(np.diff(values[:, 0])))
    if step >= MILLISECOND_STEP_S:
        raise InputError(source, f"time_s steps by {step:.4g} s (median): the time stamps look "
                         "like milliseconds; time_s must be in seconds")
    for col, name in enumerate(REFERENCE_COLUMNS[1:], start=1):
        limit, unit = ((MAX_ABS_Q_RAD, "rad") if name.startswith("q") else
                       (MAX_ABS_DQ_RAD_S, "rad/s") if name.startswith("dq") else
                       (MAX_ABS_DDQ_RAD_S2, "rad/s^2"))
        bad = np.flatnonzero(np.abs(values[:, col]) > limit)
        if bad.size:
            row = int(bad[0])
            raise InputError(source, f"{name} is {values[row, col]:.4g} {unit}: implausible "
                             f"(beyond +-{limit:.4g} {unit})", f"line {row + 2}")
    return pd.DataFrame(values, columns=REFERENCE_COLUMNS)


def reference_table(content: bytes, suffix: str, *, source: str) -> tuple[pd.DataFrame,
                                                                         dict | None]:
    """The checked Reference columns of a file in any format ``reference_bytes`` writes.

    Returns the columns and, for a ``.json`` file, the sidecar it embeds (None otherwise). A
    ``.mat`` file's ``Ts`` must match its time steps; every refusal is one line naming
    ``source`` (row numbers count from 1 outside a CSV, whose lines count its header).

    Examples
    --------
    >>> ref = _example_reference()
    >>> for suffix in (".csv", ".mat", ".json"):
    ...     frame, side = reference_table(reference_bytes(ref, suffix), suffix, source="r")
    ...     print(suffix, bool(np.array_equal(frame["q2_rad"], ref.q_rad[:, 1])), side is None)
    .csv True True
    .mat True True
    .json True False
    >>> reference_table(b"PAR1", ".parquet", source="r.parquet")
    Traceback (most recent call last):
    ...
    gonioflow.errors.InputError: r.parquet: is not a readable Parquet file (...)
    """
    import pandas as pd

    suffix = suffix.lower()
    if suffix == ".csv":
        try:
            text = content.decode("utf-8")
        except UnicodeDecodeError:
            raise InputError(source, "is not UTF-8 text") from None
        return parse_reference_csv(text, source=source), None
    if suffix == ".parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise InputError(source, "reading Parquet needs pyarrow: "
                             "pip install 'gonioflow[parquet]'") from None
        try:
            frame = pd.read_parquet(io.BytesIO(content))
        except Exception as exc:  # pyarrow's errors are many (ArrowInvalid, OSError, ...)
            raise InputError(source, f"is not a readable Parquet file ({_first(exc)})") from None
        return _checked_table(frame, source=source, row="row", first=1), None
    if suffix == ".mat":
        from scipy.io import loadmat

        try:
            mat = loadmat(io.BytesIO(content))
        except Exception as exc:  # scipy raises ValueError, TypeError, MatReadError, ...
            raise InputError(source, f"is not a readable MAT file ({_first(exc)})") from None
        columns = {}
        for name in REFERENCE_COLUMNS:
            value = mat.get(name)
            if value is None:
                continue
            value = np.asarray(value)
            if value.ndim != 2 or 1 not in value.shape or not np.issubdtype(value.dtype,
                                                                           np.number):
                raise InputError(source, f"variable {name} must be a numeric column vector")
            columns[name] = value.reshape(-1).astype(float)
        sizes = {v.size for v in columns.values()}
        if len(sizes) > 1:
            raise InputError(source, "its column variables differ in length")
        frame = _checked_table(pd.DataFrame(columns), source=source, row="row", first=1)
        ts = np.asarray(mat.get("Ts", np.nan), dtype=float).reshape(-1)
        steps = np.diff(frame["time_s"].to_numpy())
        if ts.size != 1 or not (math.isfinite(ts[0]) and ts[0] > 0) or not np.allclose(
                steps, ts[0], rtol=1e-6):
            raise InputError(source, f"Ts must be the sample period of time_s, got {ts.tolist()}")
        return frame, None
    if suffix == ".json":
        try:
            text = content.decode("utf-8")
        except UnicodeDecodeError:
            raise InputError(source, "is not UTF-8 text") from None
        doc = loads(text, source=source)
        cols = doc.get("columns") if isinstance(doc, dict) else None
        if not isinstance(cols, dict) or not all(isinstance(v, list) for v in cols.values()):
            raise InputError(source, "is not a Reference JSON (no \"columns\" of lists)")
        if len({len(v) for v in cols.values()}) > 1:
            raise InputError(source, "its columns differ in length")
        try:
            frame = pd.DataFrame({k: pd.to_numeric(pd.Series(v, dtype=object), errors="coerce")
                                  for k, v in cols.items()})
        except (TypeError, ValueError) as exc:
            raise InputError(source, f"its columns are not numbers ({_first(exc)})") from None
        side = doc.get("sidecar")
        return (_checked_table(frame, source=source, row="row", first=1),
                side if isinstance(side, dict) else None)
    raise InputError(source, f"unsupported reference {suffix!r}: use one of {', '.join(FORMATS)}")


def _first(exc: Exception) -> str:
    """An exception's first line, for a one-line refusal."""
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def sidecar_text(ref: Reference) -> str:
    """The sidecar JSON of a reference, as written beside its file.

    Examples
    --------
    >>> json.loads(sidecar_text(_example_reference()))["schema"]
    'gonioflow.reference'
    """
    return dumps(ref.sidecar, indent=2) + "\n"


def is_reference_sidecar(text: str) -> bool:
    """Whether ``text`` is a reference sidecar (a JSON object of the sidecar schema).

    Examples
    --------
    >>> is_reference_sidecar(sidecar_text(_example_reference())), is_reference_sidecar("[1]")
    (True, False)
    """
    try:
        doc = json.loads(text)
    except (json.JSONDecodeError, RecursionError):
        return False
    return isinstance(doc, dict) and doc.get("schema") == SIDECAR_SCHEMA


def parse_sidecar(text: str, *, source: str) -> dict:
    """Read and check a reference sidecar: a dict with ``dt_s`` (float) and the range of motion.

    Raises
    ------
    InputError
        Not JSON, no ``dt_s``, no ``limits.position_rad`` with three finite ``[min, max]``
        pairs (rad, min < max), a ``phases_s`` that is not each phase's ``[start_s, end_s]``.

    Examples
    --------
    >>> parse_sidecar('{"dt_s": 0.02}', source="r.json")
    Traceback (most recent call last):
    ...
    gonioflow.errors.InputError: r.json: has no limits.position_rad (the range of motion per \
robot joint)
    """
    doc = loads(text, source=source)
    if not isinstance(doc, dict) or "dt_s" not in doc:
        raise InputError(source, "is not a reference sidecar (no dt_s)")
    pos = (doc.get("limits") or {}).get("position_rad") if isinstance(
        doc.get("limits"), dict) else None
    if not isinstance(pos, dict):
        raise InputError(source, "has no limits.position_rad (the range of motion per "
                         "robot joint)")
    for key in ("q1", "q2", "q3"):
        pair = pos.get(key)
        try:
            lo, hi = (float(v) for v in pair)
        except (TypeError, ValueError):
            raise InputError(source, f"limits.position_rad.{key} must be [min, max] in "
                             f"rad, got {_short(pair)}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise InputError(source, f"limits.position_rad.{key} must be finite with "
                             f"min < max, got {_short(pair)}")
        if max(abs(lo), abs(hi)) > MAX_ABS_Q_RAD:
            raise InputError(source, f"limits.position_rad.{key} [{lo:.4g}, {hi:.4g}] rad "
                             "reaches past a full turn: implausible")
    if "backrest_deg" in doc:
        check_backrest_deg(doc["backrest_deg"], source)
    if "phases_s" in doc:
        _check_phases(doc["phases_s"], source)
    try:
        doc["dt_s"] = float(doc["dt_s"])
    except (TypeError, ValueError):
        raise InputError(source, f"dt_s must be a number, got {_short(doc['dt_s'])}") from None
    if not (math.isfinite(doc["dt_s"]) and 0 < doc["dt_s"] < MILLISECOND_STEP_S):
        raise InputError(source, f"dt_s must be a period in seconds (0 to 1 s), got "
                         f"{doc['dt_s']:.4g}")
    return doc


def _check_phases(phases: object, source: str) -> None:
    """``phases_s``: each phase's ``[start_s, end_s]``, finite, start <= end, or InputError."""
    if not isinstance(phases, dict):
        raise InputError(source, f"phases_s must map each phase to [start_s, end_s], got "
                         f"{_short(phases)}", "key phases_s")
    for name, span in phases.items():
        try:
            start, end = (float(v) for v in span)
        except (TypeError, ValueError):
            raise InputError(source, f"phases_s.{name} must be [start_s, end_s], got "
                             f"{_short(span)}", f"key phases_s.{name}") from None
        if not (math.isfinite(start) and math.isfinite(end) and 0 <= start <= end):
            raise InputError(source, f"phases_s.{name} must be finite times with 0 <= start "
                             f"<= end, got {_short(span)}", f"key phases_s.{name}")


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def sidecar_backrest_deg(text: str, *, source: str) -> float:
    """The backrest angle of a sidecar, deg: all the five-bar check needs of it.

    Examples
    --------
    >>> sidecar_backrest_deg('{"backrest_deg": 165}', source="r.json")
    165.0
    """
    data = loads(text, source=source)
    value = data.get("backrest_deg") if isinstance(data, dict) else None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(source, "needs a number backrest_deg")
    check_backrest_deg(float(value), source)
    return float(value)


def check_backrest_deg(value: object, source: str) -> None:
    """Refuse a backrest angle outside 0..180 deg (or not a finite number), naming ``source``.

    The one check of :func:`gonioflow.trajectories.posture.backrest_problem`.

    Examples
    --------
    >>> check_backrest_deg(200.0, "--backrest-deg")
    Traceback (most recent call last):
    ...
    gonioflow.errors.InputError: --backrest-deg: backrest_deg must be a number in 0..180 deg, \
not 200
    """
    from gonioflow.trajectories.posture import backrest_problem

    problem = backrest_problem(value)
    if problem is not None:
        raise InputError(source, problem)


_PATIENT_FILE = re.compile(r"^patient file (.+?)(?: \([^()]*\))?; otherwise ")


def patient_limits_file(sidecar: dict) -> str | None:
    """The patient limits TOML a sidecar's range of motion came from (None: Table 4's).

    Examples
    --------
    >>> patient_limits_file({"rom": {"limits_source": "patient file p.toml (knee max); "
    ...                              "otherwise Table 4 (Berryman Reese 2002), k = 0"}})
    'p.toml'
    >>> patient_limits_file({"rom": {"limits_source": "Table 4 (Berryman Reese 2002), k = 0"}})
    """
    rom = sidecar.get("rom")
    text = rom.get("limits_source") if isinstance(rom, dict) else None
    match = _PATIENT_FILE.match(text) if isinstance(text, str) else None
    return match.group(1) if match else None


def check_reference_rom(ref: Reference, *, source: str, sidecar_source: str,
                        patient_rom=None) -> None:
    """Refuse a reference outside its sidecar's range of motion, or a range too wide.

    A reference built with ``--on-rom-violation warn`` whose sidecar lists its violations
    passed the range on purpose: it is not refused here (the replay's verdict flags it).

    The sidecar's range may be no wider than Table 4's (for its backrest) or than the
    patient limits file's it names.

    Parameters
    ----------
    ref : Reference
        As :func:`parse_reference` reads it.
    source, sidecar_source : str
        The CSV's and the sidecar's names in a refusal.
    patient_rom : RomLimits, optional
        The range of motion of the patient limits file the sidecar names (read by the caller:
        :func:`patient_limits_file`); None: Table 4's.

    Examples
    --------
    >>> ref = _example_reference()
    >>> check_reference_rom(ref, source="r.csv", sidecar_source="r.json")
    >>> ref.sidecar["limits"]["position_rad"]["q2"] = [-100.0, 100.0]
    >>> check_reference_rom(parse_reference(reference_bytes(ref, ".csv").decode(),
    ...     sidecar_text(ref), source="r.csv", sidecar_source="r.json"), source="r.csv",
    ...     sidecar_source="r.json")
    Traceback (most recent call last):
    ...
    gonioflow.errors.InputError: r.json: limits.position_rad.q2 [-100, 100] rad reaches past a \
full turn: implausible
    """
    from gonioflow.trajectories.reference import robot_position_limits_rad
    from gonioflow.trajectories.rom import table4_limits

    limits = ref.position_limits_rad
    if limits is None:
        return
    rom_report = ref.sidecar.get("rom") if isinstance(ref.sidecar.get("rom"), dict) else {}
    # ``--on-rom-violation warn`` built it past the range of motion on purpose, and said so in
    # its sidecar: the replay goes on and its verdict flags every excess (Table 6 replays the
    # paper's exercises 4 and 5 this way); any other reference must stay inside its range
    flagged = rom_report.get("policy") == "warn" and bool(rom_report.get("violations"))
    for k, (lo, hi) in enumerate(limits if not flagged else ()):
        q = ref.q_rad[:, k]
        over = np.flatnonzero((q < lo - ROM_TOLERANCE_RAD) | (q > hi + ROM_TOLERANCE_RAD))
        if over.size:
            i = int(over[0])
            raise InputError(source, f"q{k + 1}_rad = {math.degrees(q[i]):.2f} deg leaves the "
                             f"sidecar's range of motion [{math.degrees(lo):.2f}, "
                             f"{math.degrees(hi):.2f}] deg", f"t = {ref.time_s[i]:.3f} s")
    backrest = ref.sidecar.get("backrest_deg")
    if backrest is None:
        raise InputError(sidecar_source, "has no backrest_deg: its range of motion cannot be "
                         "checked against Table 4's (gonioflow reference writes both)")
    check_backrest_deg(backrest, sidecar_source)
    rom = patient_rom if patient_rom is not None else table4_limits()
    amin, amax = robot_position_limits_rad(rom, backrest_deg=float(backrest))
    for k, (lo, hi) in enumerate(limits):
        if lo < amin[k] - ROM_TOLERANCE_RAD or hi > amax[k] + ROM_TOLERANCE_RAD:
            raise InputError(sidecar_source, f"limits.position_rad.q{k + 1} "
                             f"[{math.degrees(lo):.2f}, {math.degrees(hi):.2f}] deg is wider "
                             f"than {rom.source.split(';')[0]} allows at backrest "
                             f"{float(backrest):g} deg ([{math.degrees(amin[k]):.2f}, "
                             f"{math.degrees(amax[k]):.2f}] deg)")


def check_reference_kinematics(ref: Reference, *, source: str, sidecar_source: str,
                               csv: bool = True) -> None:
    """The samples as ``gonioflow reference`` verified them, or a refusal.

    Within the sidecar's kinematic limits, and on to the end of its return to rest: a
    reference edited or cut after it was built and verified is refused: a sample that
    makes a joint's velocity, acceleration or jerk (finite differences, as the builder
    checks them) exceed the sidecar's ``limits.<joint>``, or samples that end before the
    sidecar's ``phases_s.return`` does. A sidecar without those keys (not written by
    ``gonioflow reference``) is not checked for them.

    Raises
    ------
    InputError
        Naming the joint, the quantity against its limit and the sample (its line in a CSV,
        its row otherwise), or the time the samples end.

    Examples
    --------
    >>> ref = _example_reference()
    >>> check_reference_kinematics(ref, source="r.csv", sidecar_source="r.json")
    >>> ref.q_rad[40, 1] += 0.2                      # an edit: a 0.2 rad step in one sample
    >>> check_reference_kinematics(ref, source="r.csv", sidecar_source="r.json")
    Traceback (most recent call last):
    ...
    gonioflow.errors.InputError: r.csv: q2's velocity is 9.529 rad/s there, over the 1.5 rad/s \
its sidecar's limits allow: changed since gonioflow reference verified it? (build it again), \
line 42
    """
    from gonioflow.joints import JOINTS
    from gonioflow.trajectories.jerk_limited import verify_limits
    from gonioflow.trajectories.limits import KEYS, KinematicLimits

    side = ref.sidecar
    limits = side.get("limits") if isinstance(side.get("limits"), dict) else {}
    if all(isinstance(limits.get(j), dict) for j in JOINTS):
        try:
            values = {key: np.array([float(limits[j][key]) for j in JOINTS]) for key in KEYS}
        except (KeyError, TypeError, ValueError):
            raise InputError(sidecar_source, f"limits.<joint> must give {', '.join(KEYS)} "
                             "as numbers") from None
        if not all(np.all(np.isfinite(v) & (v > 0)) for v in values.values()):
            raise InputError(sidecar_source, "limits.<joint>: every kinematic limit must be "
                             "finite and above 0")
        report = verify_limits(ref.q_rad, dt_s=ref.dt_s, limits=KinematicLimits(**values),
                               rtol=READ_BACK_RTOL)
        if not report["ok"]:
            words = {"velocity_rad_s": ("velocity", "rad/s", 1),
                     "acceleration_rad_s2": ("acceleration", "rad/s^2", 2),
                     "jerk_rad_s3": ("jerk", "rad/s^3", 3)}
            # the first sample that breaks a limit: a difference's last sample, the
            # velocity named first when one sample breaks several
            sample, order, k, key = min(
                (int(round(r["first_exceeded_s"] / ref.dt_s)) + words[key][2], words[key][2],
                 k, key) for k in range(3) for key, r in report[f"q{k + 1}"].items()
                if r["first_exceeded_s"] is not None)
            what, unit, _ = words[key]
            limit = report[f"q{k + 1}"][key]["limit"]
            here = abs(float(np.diff(ref.q_rad[:, k], order)[sample - order])) / ref.dt_s ** order
            raise InputError(source, f"q{k + 1}'s {what} is {here:.4g} {unit} there, over the "
                             f"{limit:g} {unit} its sidecar's limits allow: changed since "
                             "gonioflow reference verified it? (build it again)",
                             f"line {sample + 2}" if csv else f"row {sample + 1}")
    phases = side.get("phases_s")
    if isinstance(phases, dict) and isinstance(phases.get("return"), list | tuple):
        end = float(phases["return"][1])
        last = float(ref.time_s[-1] - ref.time_s[0])
        if last < end - 0.5 * ref.dt_s:
            raise InputError(source, f"its samples last {last:.2f} s, short of the {end:.2f} s "
                             "its sidecar's phases_s run to (the return to rest): cut since "
                             "gonioflow reference wrote it? (build it again)")


def parse_reference(csv_text: str, sidecar_json: str | None, *, source: str,
                    sidecar_source: str, dt_s: float | None = None) -> Reference:
    """A Reference CSV and its sidecar read back as a :class:`Reference`, checked.

    Parameters
    ----------
    csv_text, sidecar_json : str
        The CSV's and the sidecar's text (None: there is no sidecar, a refusal once the CSV
        is checked).
    source, sidecar_source : str
        Their names in a refusal.
    dt_s : float, optional
        The period the samples must have (the robot controller's, for a replay): the steps of
        ``time_s`` and the sidecar's ``dt_s`` are checked against it.

    Raises
    ------
    InputError
        Everything :func:`parse_reference_csv` and :func:`parse_sidecar` refuse, and samples
        not ``dt_s`` apart (the line of the first bad step).

    Examples
    --------
    >>> ref = _example_reference()
    >>> parse_reference(reference_bytes(ref, ".csv").decode(), sidecar_text(ref),
    ...                 source="r.csv", sidecar_source="r.json", dt_s=0.01)
    Traceback (most recent call last):
    ...
    gonioflow.errors.InputError: r.csv: samples must be 0.01 s apart (the robot's 100 Hz \
controller), found a step of 0.02 s, line 3
    """
    frame = parse_reference_csv(csv_text, source=source)
    return _reference_of(frame, sidecar_json, source=source, sidecar_source=sidecar_source,
                         dt_s=dt_s, csv=True)


def parse_reference_file(content: bytes, suffix: str, sidecar_json: str | None, *, source: str,
                         sidecar_source: str, dt_s: float | None = None) -> Reference:
    """A reference file of any format ``reference_bytes`` writes, and its sidecar, checked.

    As :func:`parse_reference`, for the bytes of a ``.csv``, ``.parquet``, ``.mat`` or
    ``.json`` file (``suffix``). A ``.json`` file embeds its sidecar: it is used when there is
    no sidecar file (``sidecar_json`` None), and must otherwise be the same as the sidecar
    file (but for ``verification.written_file_ok``, set once the file's bytes were checked).

    Examples
    --------
    >>> ref = _example_reference()
    >>> back = parse_reference_file(reference_bytes(ref, ".mat"), ".mat", sidecar_text(ref),
    ...                             source="r.mat", sidecar_source="r.json", dt_s=0.02)
    >>> bool(np.array_equal(back.q_rad, ref.q_rad)), back.sidecar["posture"]
    (True, 'supine')
    >>> parse_reference_file(reference_bytes(ref, ".json"), ".json", None, source="r.json",
    ...                      sidecar_source="r.sidecar.json").sidecar["posture"]
    'supine'
    """
    frame, embedded = reference_table(content, suffix, source=source)
    if embedded is not None:
        if sidecar_json is None:
            sidecar_json = json.dumps(embedded)
            sidecar_source = f"{source} (its sidecar)"
        elif _without_written_ok(loads(sidecar_json, source=sidecar_source)) != \
                _without_written_ok(embedded):  # the file's bytes are made before that check
            raise InputError(sidecar_source, f"is not the sidecar {source} embeds: which one "
                             "holds? (write the reference again)")
    return _reference_of(frame, sidecar_json, source=source, sidecar_source=sidecar_source,
                         dt_s=dt_s, csv=suffix.lower() == ".csv")


def _without_written_ok(doc: object) -> object:
    """A sidecar without ``verification.written_file_ok`` (set once the file was checked)."""
    if isinstance(doc, dict) and isinstance(doc.get("verification"), dict):
        doc = dict(doc) | {"verification": {k: v for k, v in doc["verification"].items()
                                            if k != "written_file_ok"}}
    return doc


def _reference_of(frame: pd.DataFrame, sidecar_json: str | None, *, source: str,
                  sidecar_source: str, dt_s: float | None, csv: bool) -> Reference:
    """A checked Reference table and its sidecar text as a :class:`Reference`.

    ``csv``: the table is a CSV's, a sample named by its line (the header is line 1), else by
    its row (from 1).
    """
    if sidecar_json is None:
        raise InputError(sidecar_source, "no such file: the reference's sidecar (written by "
                         "gonioflow reference beside REF.csv) is needed for its limits and "
                         "provenance")
    sidecar = parse_sidecar(sidecar_json, source=sidecar_source)
    t = frame["time_s"].to_numpy()
    if dt_s is not None:
        steps = t[1:] - t[:-1]
        off = np.flatnonzero(np.abs(steps - dt_s) > 1e-6 * dt_s)  # math.isclose's rel_tol
        if off.size:  # the first sample that is not dt_s after the one before it
            first = int(off[0])
            where = f"line {first + 3}" if csv else f"row {first + 2}"
            raise InputError(source, f"samples must be {dt_s:g} s apart (the robot's "
                             f"{1.0 / dt_s:g} Hz controller), found a step of "
                             f"{steps[first]:.6g} s", where)
        if not math.isclose(sidecar["dt_s"], dt_s, rel_tol=1e-9):
            raise InputError(sidecar_source, f"dt_s is {sidecar['dt_s']!r}, not the robot's "
                             f"{dt_s:g} s")

    def names(prefix: str, unit: str) -> list[str]:
        return [f"{prefix}{k}_{unit}" for k in (1, 2, 3)]

    return Reference(t, frame[names("q", "rad")].to_numpy(),
                     frame[names("dq", "rad_s")].to_numpy(),
                     frame[names("ddq", "rad_s2")].to_numpy(), sidecar)
