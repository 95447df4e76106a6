"""``gonioflow table6``: replay folders in the layout of the paper's Table 6, beside its figures.

Each folder is one ``gonioflow replay -o DIR`` output; its ``scores.json`` gives the figures.
The backrest is the one ``scores.json`` copied from the reference's sidecar when the replay ran
(``inputs.reference.backrest_deg``). The Table 6 exercise number comes from names starting with
``01_`` to ``06_``: the folder's name, the reference file's name (``inputs.reference.file``),
the name of the file the reference was made from (its sidecar's ``provenance.input``), and the
parent folder's name when the folder is called ``replay`` (the layout of ``gonioflow run``).
The names that carry a number must agree. When none carries one, the row is not a Table 6
exercise and its paper columns are empty.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from gonioflow.errors import InputError
from gonioflow.replay.table6 import ReplayedExercise


@click.command("table6")
@click.argument("replay_dirs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("-o", "--output", type=click.Path(path_type=Path),
              help="Write the table: TABLE.csv, or TABLE.md (the Markdown table, and the CSV "
                   "beside it as TABLE.csv).")
def table6(replay_dirs: tuple[Path, ...], output: Path | None) -> None:
    """Put replays (gonioflow replay -o DIR folders) in the layout of the paper's Table 6.

    One row per folder, in the order given: backrest, normalized ISE, maximum and minimum
    torque and angle per joint, each beside the Nukawa paper's Table 6 figure for the same
    exercise. The exercise number is read from names starting with 01_ to 06_ (the folder,
    or the reference it replayed: 06_heel_slide_replay, 06_heel_slide_ref.csv); other replays
    have no paper figures. A replay stopped by the safety supervisor is marked STOPPED, and
    its figures cover only the part replayed. Prints the Markdown table. See docs/replay.md.
    """
    from gonioflow.atomic import write_text_atomic
    from gonioflow.replay.table6 import table6_frame, table6_markdown

    if output is not None:
        suffix = output.suffix.lower()
        if suffix not in (".csv", ".md"):
            raise InputError(str(output), "the output must end in .csv or .md")
        if output.is_dir() or (suffix == ".md" and output.with_suffix(".csv").is_dir()):
            raise InputError(str(output), "is a directory; give a file name")
        for path in {output, output.with_suffix(".csv")}:
            refuse_overwriting_other_than_table6(path)
    frame = table6_frame([read_replay_dir(d) for d in replay_dirs])
    markdown = table6_markdown(frame)
    click.echo(markdown, nl=False)
    if output is not None:
        csv_path = output.with_suffix(".csv") if suffix == ".md" else output
        if suffix == ".md":
            write_text_atomic(output, markdown)
        write_text_atomic(csv_path, frame.to_csv(index=False))
        click.echo(f"written to {output}" + (f" and {csv_path}" if suffix == ".md" else ""))


def read_replay_dir(folder: Path) -> ReplayedExercise:
    """A replay folder's row for the table: its scores, Table 6 number and backrest.

    Raises InputError (one line) for a missing folder, a missing, unreadable or malformed
    ``scores.json``, and names that disagree on the exercise number.
    """
    from gonioflow.cli import read_input_text
    from gonioflow.replay.table6 import exercise_from_name, scores_problem

    if not folder.exists():
        raise InputError(str(folder), "no such folder")
    if not folder.is_dir():
        raise InputError(str(folder), "is not a folder (give replay folders, written by "
                         "gonioflow replay REF.csv -o DIR)")
    path = folder / "scores.json"
    if not path.exists():
        raise InputError(str(path), "no such file: not a replay folder (gonioflow replay "
                         "REF.csv -o DIR writes DIR/scores.json)")
    try:
        scores = json.loads(read_input_text(path))
    except json.JSONDecodeError as exc:
        raise InputError(str(path), f"is not JSON ({exc.msg})", f"line {exc.lineno}") from None
    problem = scores_problem(scores)
    if problem is not None:
        raise InputError(str(path), *problem)
    reference = (scores.get("inputs") or {}).get("reference")
    if not isinstance(reference, dict):
        raise InputError(str(path), "has no inputs.reference (what was replayed)",
                         "key inputs.reference")
    backrest = reference.get("backrest_deg")
    if isinstance(backrest, bool) or not isinstance(backrest, int | float) or not (
            0.0 <= backrest <= 180.0):
        raise InputError(str(path), f"inputs.reference.backrest_deg must be the backrest "
                         f"angle, 0 to 180 deg, got {backrest!r}",
                         "key inputs.reference.backrest_deg")
    name = folder.resolve().name
    names = [("the folder name", name)]
    for what, value in (("the reference", reference.get("file")),
                        ("the reference's input", (reference.get("provenance") or {}).get(
                            "input") if isinstance(reference.get("provenance"), dict)
                         else None)):
        if isinstance(value, str):
            names.append((what, Path(value).name))
    if name == "replay":
        names.append(("the parent folder name", folder.resolve().parent.name))
    found = [(what, value, exercise_from_name(value)) for what, value in names]
    found = [f for f in found if f[2] is not None]
    if len({number for _, _, number in found}) > 1:
        said = ", ".join(f"{what} {value} says {number}" for what, value, number in found)
        raise InputError(str(folder), f"which Table 6 exercise is it? {said}")
    number = found[0][2] if found else None
    return ReplayedExercise(name, number, float(backrest), scores)


def refuse_overwriting_other_than_table6(path: Path) -> None:
    """Refuse to replace an existing file that is not a Table 6 table (a reference, say)."""
    if not path.is_file():
        return
    try:
        with open(path, encoding="utf-8") as fh:
            first = fh.readline()
    except (OSError, UnicodeDecodeError):
        first = ""
    ours = first.startswith(("exercise,label,", "Table 6 layout: "))
    if not ours:
        raise InputError(str(path), "exists and is not a Table 6 table: refusing to overwrite "
                         "it (choose another -o)")


def demo_table6(output: Path, outcomes: dict[str, dict[str, tuple[str, str]]]) -> str:
    """The demo's table: ``table6.csv`` and ``table6.md`` in ``output``; returns the HTML.

    A row per exercise of the demo: its replay's figures, or, for an exercise whose reference
    (or replay) was refused, a row saying so with the paper's figures only.
    """
    from gonioflow.atomic import write_text_atomic
    from gonioflow.replay.table6 import table6_frame, table6_html, table6_markdown
    from gonioflow.synth import exercise

    items = []
    for stem, stages in outcomes.items():
        status = stages.get("replay", ("not run", ""))[0]
        if status in ("written", "stopped"):
            items.append(read_replay_dir(output / f"{stem}_replay"))
            continue
        ex = exercise(stem.split("_", 1)[1])
        refused = [(s, stages[s][1]) for s in ("angles", "reference", "replay")
                   if stages.get(s, ("",))[0] == "refused"]
        note = (f"the {refused[0][0]} was refused ({refused[0][1]})" if refused
                else f"the replay did not run ({status})")
        items.append(ReplayedExercise(f"{stem}_replay", ex.number, ex.backrest_deg, None,
                                      note=note))
    frame = table6_frame(items)
    write_text_atomic(output / "table6.md", table6_markdown(frame))
    write_text_atomic(output / "table6.csv", frame.to_csv(index=False))
    return table6_html(frame)
