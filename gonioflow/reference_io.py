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
``<stem>.sidecar.json``.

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
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gonioflow.errors import InputError

if TYPE_CHECKING:
    import pandas as pd

    from gonioflow.trajectories.reference import Reference

REFERENCE_COLUMNS = (
    ["time_s"] + [f"q{k}_rad" for k in (1, 2, 3)] + [f"dq{k}_rad_s" for k in (1, 2, 3)]
    + [f"ddq{k}_rad_s2" for k in (1, 2, 3)]
)
FORMATS = (".csv", ".parquet", ".mat", ".json")


def _example_reference() -> Reference:
    from gonioflow.trajectories.reference import build_reference

    t = np.arange(0, 2, 0.02)
    return build_reference(t, np.stack([0 * t, 20 + 10 * np.sin(np.pi * t), 0 * t], axis=1),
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
        return json.dumps(doc).encode()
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
    missing = [c for c in REFERENCE_COLUMNS if c not in frame.columns]
    if missing:
        raise InputError(source, f"missing column(s) {', '.join(missing)}")
    values = frame[REFERENCE_COLUMNS].apply(pd.to_numeric, errors="coerce").to_numpy(float)
    bad = np.argwhere(~np.isfinite(values))
    if bad.size:
        row, col = map(int, bad[0])
        raise InputError(source, f"non-finite or non-numeric value in {REFERENCE_COLUMNS[col]}",
                         f"line {row + 2}")
    if values.shape[0] < 2 or np.any(np.diff(values[:, 0]) <= 0):
        raise InputError(source, "time_s must strictly increase over two or more rows")
    return pd.DataFrame(values, columns=REFERENCE_COLUMNS)
