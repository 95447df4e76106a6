"""The Angles CSV: joint angles in clinical signs, written by ``gonioflow angles``.

Columns: ``time_s, hip_flexion_deg, knee_flexion_deg, ankle_dorsiflexion_deg``, then optionally
per joint ``<angle>_dps`` (velocity, deg/s), ``<angle>_dps2`` (acceleration, deg/s^2) and
``<angle>_dps3`` (jerk, deg/s^3), where ``<angle>`` is ``hip_flexion``, ``knee_flexion`` or
``ankle_dorsiflexion``. Any sampling rate; ``time_s`` strictly increasing (a split recording
jumps over its gaps). A user's own angle data in this form is a valid input.

Examples
--------
>>> import pandas as pd
>>> df = pd.DataFrame({"time_s": [0.0, 0.02], "hip_flexion_deg": [1.0, 2.0],
...                    "knee_flexion_deg": [0.0, 0.5], "ankle_dorsiflexion_deg": [0.0, 0.0]})
>>> back = parse_angles_csv(format_angles_csv(df), source="a.csv")
>>> back["hip_flexion_deg"].tolist()
[1.0, 2.0]
"""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

import numpy as np

from gonioflow.errors import InputError
from gonioflow.joints import ANGLE_COLUMNS, JOINTS

if TYPE_CHECKING:
    import pandas as pd

TIME_COLUMN = "time_s"
ANGLE_NAMES = [ANGLE_COLUMNS[j] for j in JOINTS]
DERIVATIVE_SUFFIXES = ("_dps", "_dps2", "_dps3")


def derivative_columns(angle_column: str) -> list[str]:
    """The derivative column names of an angle column (velocity, acceleration, jerk).

    Examples
    --------
    >>> derivative_columns("knee_flexion_deg")
    ['knee_flexion_dps', 'knee_flexion_dps2', 'knee_flexion_dps3']
    """
    stem = angle_column.removesuffix("_deg")
    return [stem + s for s in DERIVATIVE_SUFFIXES]


def format_angles_csv(frame: pd.DataFrame) -> str:
    """The CSV text of an angles DataFrame (time to 1 us, values to 1e-6).

    Examples
    --------
    >>> import pandas as pd
    >>> df = pd.DataFrame({"time_s": [0.0, 0.02], "knee_flexion_deg": [1.5, 2.0000004]})
    >>> print(format_angles_csv(df), end="")
    time_s,knee_flexion_deg
    0.000000,1.500000
    0.020000,2.000000
    """
    return frame.to_csv(index=False, float_format="%.6f", lineterminator="\n")


def parse_angles_csv(text: str, *, source: str) -> pd.DataFrame:
    """Read and check an Angles CSV.

    Raises
    ------
    InputError
        Missing columns, unknown columns, a non-numeric or non-finite value (its line and column),
        a time axis that does not strictly increase (its line), fewer than two rows.

    Examples
    --------
    >>> head = "time_s,hip_flexion_deg,knee_flexion_deg,ankle_dorsiflexion_deg\\n"
    >>> parse_angles_csv(head + "0.00,1,2,3\\n0.02,1,2,4\\n", source="a.csv").shape
    (2, 4)
    >>> parse_angles_csv(head + "0.00,1,2,3\\n0.00,1,2,4\\n", source="a.csv")
    Traceback (most recent call last):
    ...
    gonioflow.errors.InputError: a.csv: time_s does not strictly increase, line 3
    """
    import pandas as pd

    try:
        frame = pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InputError(source, f"not a readable CSV ({str(exc).strip()})") from None
    missing = [c for c in [TIME_COLUMN, *ANGLE_NAMES] if c not in frame.columns]
    if missing:
        raise InputError(source, f"missing column(s) {', '.join(missing)} (an Angles CSV has "
                         f"{TIME_COLUMN}, {', '.join(ANGLE_NAMES)})")
    allowed = {TIME_COLUMN, *ANGLE_NAMES, *(d for a in ANGLE_NAMES for d in derivative_columns(a))}
    unknown = [c for c in frame.columns if c not in allowed]
    if unknown:
        raise InputError(source, f"unknown column(s) {', '.join(unknown)}")
    if len(frame) < 2:
        raise InputError(source, "fewer than two rows")
    out = {}
    for col in frame.columns:
        values = pd.to_numeric(frame[col].str.strip(), errors="coerce").to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            row = int(bad[0])
            raise InputError(source, f"non-finite or non-numeric value {frame[col].iloc[row]!r} "
                             f"in {col}", f"line {row + 2}")
        out[col] = values
    steps = np.diff(out[TIME_COLUMN])
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        raise InputError(source, "time_s does not strictly increase", f"line {int(bad[0]) + 3}")
    return pd.DataFrame(out)
