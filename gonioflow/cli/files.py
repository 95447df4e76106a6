"""The commands' shared file helpers: reading inputs, refusing to overwrite them, the session.

Every input is read here with a one-line refusal (missing, not a file, unreadable, not UTF-8);
an output that is one of the inputs is refused before anything is written.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import TYPE_CHECKING

from gonioflow.errors import InputError

if TYPE_CHECKING:
    from gonioflow.replay.table6 import ReplayedExercise
    from gonioflow.trajectories.fivebar import Geometry
    from gonioflow.trajectories.reference import Reference

DEFAULT_GEOMETRY = "fivebar_default.toml"


def resolved(path: Path) -> Path:
    """``path.resolve()``, or a one-line refusal for a symlink loop (a RuntimeError in 3.11)."""
    try:
        return path.resolve()
    except (RuntimeError, OSError) as exc:
        what = "is a symlink loop" if "loop" in str(exc).lower() or getattr(
            exc, "errno", None) == 40 else f"cannot be resolved ({exc})"
        raise InputError(str(path), what) from None


def _stat_problem(path: Path) -> str | None:
    """Why ``path`` is no readable regular file (None: it is one)."""
    import errno
    import stat

    try:
        mode = path.stat().st_mode
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            return "is a symlink loop"
        if exc.errno == errno.ENOENT:
            return "no such file"
        return f"cannot be read ({exc.strerror})"
    if stat.S_ISDIR(mode):
        return "is a directory, not a file"
    if not stat.S_ISREG(mode):
        return "is not a regular file (a pipe, a device or a socket?)"
    return None


def refuse_overwriting_input(output: Path, *inputs: Path) -> None:
    """Refuse an output path that is one of the inputs (or a recording's annotation sidecar)."""
    out = resolved(output)
    for path in inputs:
        sidecar = path.with_name(f"{path.stem}_EventsAnnotation.txt")
        if out in (resolved(path), resolved(sidecar)):
            raise InputError(str(output), f"is the input {path}: refusing to overwrite it")


def refuse_file_as_folder(folder: Path) -> None:
    """Refuse an output folder that exists and is not a folder."""
    if folder.exists() and not folder.is_dir():
        raise InputError(str(folder), "exists and is not a folder")


def read_input_bytes(path: Path) -> bytes:
    """The bytes of an input file, or a one-line refusal (missing, not a file, unreadable)."""
    problem = _stat_problem(path)
    if problem is not None:
        raise InputError(str(path), problem)
    try:
        return path.read_bytes()
    except OSError as exc:
        raise InputError(str(path), f"cannot be read ({exc.strerror})") from None


def decode_text(data: bytes, path: Path) -> str:
    """Bytes read from ``path`` as text, or a one-line refusal.

    UTF-8 (a byte-order mark is skipped), or UTF-16 with its byte-order mark; line ends
    "\\n", "\\r\\n" or "\\r" alone (an old Mac's) all read as "\\n".
    """
    from gonioflow.ingest.detect import decode_text_bytes

    return decode_text_bytes(data, str(path))


def read_input_text(path: Path) -> str:
    """The UTF-8 text of an input file, or a one-line refusal."""
    return decode_text(read_input_bytes(path), path)


def read_json(path: Path) -> object:
    """A JSON input file, or a one-line refusal."""
    from gonioflow.jsonio import loads

    return loads(read_input_text(path), source=str(path))


def read_reference(path: Path, *, dt_s: float | None = None, name: Path | None = None
                   ) -> tuple[Reference, dict]:
    """A reference file (.csv, .parquet, .mat or .json) and its sidecar, checked.

    With the files' facts: ``file`` and ``sidecar`` (paths as given), ``sha256`` and
    ``sidecar_sha256``. ``dt_s``: the period the samples must have (the robot's, for a
    replay). A ``.json`` reference embeds its sidecar: used when no sidecar file is beside it.
    ``name``: the path to name in messages and facts (``path`` is then a staged copy of it).
    """
    from gonioflow.reference_io import (
        FORMATS,
        check_reference_kinematics,
        check_reference_rom,
        parse_reference_file,
        sidecar_path,
    )

    shown = path if name is None else name
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise InputError(str(shown), f"a reference is one of {', '.join(FORMATS)} (as written "
                         "by gonioflow reference)")
    side, shown_side = sidecar_path(path), sidecar_path(shown)
    data = read_input_bytes(path)
    side_data = read_input_bytes(side) if side.is_file() else None
    ref = parse_reference_file(data, suffix,
                               None if side_data is None else decode_text(side_data, shown_side),
                               source=str(shown), sidecar_source=str(shown_side), dt_s=dt_s)
    check_reference_rom(ref, source=str(shown), sidecar_source=str(shown_side),
                        patient_rom=_patient_rom(ref.sidecar, side, str(shown_side)))
    check_reference_kinematics(ref, source=str(shown), sidecar_source=str(shown_side),
                               csv=suffix == ".csv")
    facts = {"file": str(shown), "sha256": hashlib.sha256(data).hexdigest(),
             "sidecar": str(shown_side),
             "sidecar_sha256": hashlib.sha256(side_data or b"").hexdigest()}
    return ref, facts


def _patient_rom(sidecar: dict, side: Path, side_source: str):
    """The range of motion of the patient limits file a sidecar names (None: it names none).

    The file is looked for as named (from the current folder), then beside the sidecar.
    """
    from gonioflow.reference_io import patient_limits_file
    from gonioflow.trajectories.rom import parse_limits_toml, table4_limits

    named = patient_limits_file(sidecar)
    if named is None:
        return None
    for candidate in (Path(named), side.parent / Path(named).name):
        if candidate.is_file():
            return parse_limits_toml(read_input_text(candidate), source=str(candidate),
                                     base=table4_limits())
    raise InputError(side_source, f"its range of motion comes from the patient limits file "
                     f"{named}, which is not found (as named, nor beside the sidecar): it is "
                     "needed to check the sidecar's limits")


def read_limits(limits_path: Path | None, *, rom_k_sd: float = 0.0, source: str) -> tuple:
    """The kinematic limits (None: the defaults) and the range of motion for a reference.

    The range of motion is Table 4's tightened by ``rom_k_sd`` standard deviations, then the
    limits TOML's ``[rom.<joint>]`` where it gives them; ``source`` names the angles in a
    refusal of ``--rom-k-sd``.
    """
    from gonioflow.trajectories.limits import parse_kinematic_limits
    from gonioflow.trajectories.rom import parse_limits_toml, table4_limits

    try:
        base_rom = table4_limits(k_sd=rom_k_sd)
    except ValueError as exc:
        raise InputError(source, f"--rom-k-sd: {exc}") from None
    if limits_path is None:
        return None, base_rom
    text = read_input_text(limits_path)
    return (parse_kinematic_limits(text, source=str(limits_path)),
            parse_limits_toml(text, source=str(limits_path), base=base_rom))


def refuse_clobbering_sidecar(side: Path) -> None:
    """A reference's sidecar may replace an earlier reference sidecar, never another file."""
    from gonioflow.reference_io import is_reference_sidecar

    if not side.exists():
        return
    try:
        ours = is_reference_sidecar(side.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError):
        ours = False
    if not ours:
        raise InputError(str(side), "exists and is not a reference sidecar: choose another -o "
                         "(the sidecar is written beside the output as <stem>.json)")


def load_geometry(path: Path | None) -> Geometry:
    """The five-bar geometry of a TOML file, or the shipped default (``fivebar_default.toml``)."""
    import tomllib

    from gonioflow.trajectories.fivebar import FiveBarError, geometry_from_dict

    if path is None:
        from importlib.resources import files

        source = f"gonioflow.trajectories/{DEFAULT_GEOMETRY}"
        text = (files("gonioflow.trajectories") / DEFAULT_GEOMETRY).read_text(encoding="utf-8")
    else:
        source = str(path)
        text = read_input_text(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(source, f"not valid TOML ({exc})") from None
    try:
        return geometry_from_dict(data)
    except FiveBarError as exc:
        raise InputError(source, str(exc)) from None


def bundled_session_dir() -> Path:
    """The folder of the sample session shipped with gonioflow (``data/session``)."""
    from importlib.resources import files

    return Path(str(files("gonioflow.data"))) / "session"


def bundled_session() -> tuple:
    """The bundled session: its calibration recording, that calibration, the exercise files."""
    from gonioflow.calibrate import calibrate_recording, parse_protocol
    from gonioflow.ingest import read_recording

    session = bundled_session_dir()
    calibration = session / "calibration.txt"
    protocol_path = session / "calibration_protocol.toml"
    exercises = sorted(p for p in session.glob("[0-9][0-9]_*.txt")
                       if not p.stem.endswith("_truth"))
    if not calibration.is_file() or not protocol_path.is_file() or not exercises:
        raise InputError(str(session), "the bundled session is incomplete")
    rec = read_recording(calibration)
    cal = calibrate_recording(rec, parse_protocol(protocol_path.read_text(),
                                                  source=str(protocol_path)), sha256=rec.sha256)
    return rec, cal, exercises


def read_replay_dir(folder: Path) -> ReplayedExercise:
    """A replay folder's row for the table: its scores, Table 6 number and backrest.

    Raises InputError (one line) for a missing folder, a missing, unreadable or malformed
    ``scores.json``, and names that disagree on the exercise number.
    """
    from gonioflow.replay.table6 import ReplayedExercise, exercise_from_name, scores_problem

    if not folder.exists():
        raise InputError(str(folder), "no such folder")
    if not folder.is_dir():
        raise InputError(str(folder), "is not a folder (give replay folders, written by "
                         "gonioflow replay REF.csv -o DIR)")
    path = folder / "scores.json"
    if not path.exists():
        raise InputError(str(path), "no such file: not a replay folder (gonioflow replay "
                         "REF.csv -o DIR writes DIR/scores.json)")
    from gonioflow.jsonio import loads

    scores = loads(read_input_text(path), source=str(path))
    problem = scores_problem(scores)
    if problem is not None:
        raise InputError(str(path), *problem)
    inputs = scores.get("inputs")
    reference = inputs.get("reference") if isinstance(inputs, dict) else None
    if not isinstance(reference, dict):
        raise InputError(str(path), "has no inputs.reference (what was replayed)",
                         "key inputs.reference")
    from gonioflow.trajectories.posture import backrest_problem

    backrest = reference.get("backrest_deg")
    problem = backrest_problem(backrest)
    if problem is not None:
        raise InputError(str(path), f"inputs.reference.{problem}",
                         "key inputs.reference.backrest_deg")
    name = resolved(folder).name
    names = [("the folder name", name)]
    for what, value in (("the reference", reference.get("file")),
                        ("the reference's input", (reference.get("provenance") or {}).get(
                            "input") if isinstance(reference.get("provenance"), dict)
                         else None)):
        if isinstance(value, str):
            names.append((what, Path(value).name))
    if name == "replay":
        names.append(("the parent folder name", resolved(folder).parent.name))
    found = [(what, value, exercise_from_name(value)) for what, value in names]
    found = [f for f in found if f[2] is not None]
    if len({number for _, _, number in found}) > 1:
        said = ", ".join(f"{what} {value} says {number}" for what, value, number in found)
        raise InputError(str(folder), f"which Table 6 exercise is it? {said}")
    number = found[0][2] if found else None
    return ReplayedExercise(name, number, float(backrest), scores)
