"""What ``gonioflow sweep`` and ``gonioflow tune`` share: options, references, execution.

The axes' options (their defaults the library's: :mod:`gonioflow.studies.sweep`), the replay
option set without subjects and gains (:mod:`gonioflow.cli.replay_options`), the executors'
options, and the exercises' references: the files given, or the bundled session's built with
:mod:`gonioflow.pipeline` as ``gonioflow reference`` builds them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import click

from gonioflow.cli.replay_options import replay_options
from gonioflow.cli.types import ROM_POLICY, FiniteFloat
from gonioflow.errors import InputError
from gonioflow.studies.executors import DASK_CONNECT_TIMEOUT_S

if TYPE_CHECKING:
    from gonioflow.replay.setup import ReplaySettings
    from gonioflow.studies.sweep import SweepSettings
    from gonioflow.trajectories.reference import Reference

REFERENCES_DIR = "references"
#: The sweep's defaults (:mod:`gonioflow.studies.sweep`), as the options show them.
SWEEP_HEIGHTS = "1.44:1.85:0.01"
SWEEP_MASSES = "50:100:2"
SWEEP_CHUNK_SIZE = 384
SWEEP_CHUNK_HELP = ("Cases replayed together (one task). The table does not depend on it where "
                    "numpy's and math's cos and sin agree to the last bit (as on x86-64 here).")


def axis_options(*, heights: str = SWEEP_HEIGHTS, masses: str = SWEEP_MASSES,
                 chunk_size: int = SWEEP_CHUNK_SIZE, chunk_help: str = SWEEP_CHUNK_HELP,
                 heights_help: str | None = None, max_saturated: bool = True,
                 path_tolerance_help: str | None = None) -> Callable:
    """The options of the subjects' axes, the supervision and the execution (sweep, tune)."""
    options = [
        click.option("--heights", default=heights, show_default=True,
                     help=heights_help or "Subject heights, m: start:stop:step (stop "
                                          "included), a,b,c or one."),
        click.option("--masses", default=masses, show_default=True,
                     help="Body masses, kg (the robot was designed for up to 85 kg)."),
        click.option("--sex", "sexes", default="average", show_default=True,
                     help="Segment tables' column(s): average, male, female (comma list)."),
        replay_options(subject=False, gains=False, max_saturated=max_saturated, stop=False,
                       path_tolerance_help=path_tolerance_help),
        click.option("--fivebar", "fivebar_geometry", is_flag=False, flag_value="default",
                     default=None, metavar="[G.toml]",
                     help="Check first that the five-bar knee device (the shipped geometry, "
                          "or G.toml) can follow each exercise with each subject's leg; a "
                          "case it cannot is recorded as failed."),
        click.option("--on-rom-violation", type=ROM_POLICY, default="refuse",
                     show_default=True,
                     help="For the bundled session's references only: what `gonioflow "
                          "reference` does with a range-of-motion violation."),
        click.option("--executor", type=click.Choice(["serial", "process", "dask"]),
                     default=None, help="serial, process (the default: a local pool) or dask "
                     "(with --scheduler or --dask-local)."),
        click.option("--workers", type=int, default=None,
                     help="Processes of the local pool [default: all cores]."),
        click.option("--scheduler", default=None,
                     help="An existing Dask scheduler, tcp://HOST:8786."),
        click.option("--dask-local", type=int, default=None,
                     help="Start a Dask LocalCluster with this many workers."),
        click.option("--connect-timeout-s", type=FiniteFloat(min=0.0, min_open=True),
                     default=DASK_CONNECT_TIMEOUT_S, show_default=True,
                     help="With --scheduler: how long the scheduler has to answer and then "
                          "to have a worker, s (a refusal naming it, not a hang)."),
        click.option("--chunk-size", type=int, default=chunk_size, show_default=True,
                     help=chunk_help),
    ]

    def decorate(func: Callable) -> Callable:
        for option in reversed(options):
            func = option(func)
        return func

    return decorate


def execution_from_options(executor: str | None, workers: int | None, scheduler: str | None,
                           dask_local: int | None, chunk_size: int,
                           connect_timeout_s: float = DASK_CONNECT_TIMEOUT_S) -> dict:
    """How to run the tasks, from the command's options, or a one-line refusal.

    The keys ``executor``, ``workers``, ``scheduler``, ``dask_local`` and
    ``connect_timeout_s`` are :func:`~gonioflow.studies.executors.run_tasks`' keywords
    (:func:`run_tasks_options`); ``chunk_size`` is the planner's.
    """
    if chunk_size < 1:
        raise InputError("--chunk-size", f"must be >= 1, got {chunk_size}")
    if workers is not None and workers < 1:
        raise InputError("--workers", f"must be >= 1, got {workers}")
    if dask_local is not None and dask_local < 1:
        raise InputError("--dask-local", f"must be >= 1, got {dask_local}")
    if scheduler is not None and dask_local is not None:
        raise InputError("--scheduler", "give --scheduler or --dask-local, not both")
    dask = scheduler is not None or dask_local is not None
    if executor is None:
        executor = "dask" if dask else "process"
    if executor == "dask" and not dask:
        raise InputError("--executor", "dask needs --scheduler tcp://HOST:8786 or "
                         "--dask-local N")
    if executor != "dask" and dask:
        raise InputError("--executor", f"--scheduler and --dask-local are for dask, not "
                         f"{executor}")
    if executor != "process" and workers is not None:
        raise InputError("--workers", f"is for the process pool, not {executor} (Dask: "
                         "--dask-local N)")
    from gonioflow.studies.executors import ExecutorError, run_tasks

    try:  # the executor's own checks (a scheduler address, Dask installed), nothing started
        run_tasks(len, [], executor=executor, workers=workers, scheduler=scheduler,
                  dask_local=dask_local).close()
    except (ValueError, ExecutorError) as exc:
        raise InputError("--" + ("scheduler" if scheduler else "executor"), str(exc)) from None
    return {"executor": executor, "workers": workers, "scheduler": scheduler,
            "dask_local": dask_local, "connect_timeout_s": float(connect_timeout_s),
            "chunk_size": chunk_size}


def run_tasks_options(execution: dict) -> dict:
    """The keywords of :func:`~gonioflow.studies.executors.run_tasks` in ``execution``."""
    return {k: execution[k] for k in ("executor", "workers", "scheduler", "dask_local",
                                      "connect_timeout_s")}


def settings_from_options(replay_settings: ReplaySettings,
                          fivebar_geometry: str | None = None) -> SweepSettings:
    """The sweep's settings from the command's options, or a one-line refusal."""
    from gonioflow.studies.sweep import SweepError, SweepSettings

    fivebar = None
    if fivebar_geometry is not None:
        from gonioflow.cli.files import load_geometry

        fivebar = load_geometry(None if fivebar_geometry == "default" else Path(fivebar_geometry))
    s = replay_settings
    try:
        return SweepSettings(friction_compensation=s.friction_compensation,
                             path_tolerance_deg=s.path_tolerance_deg,
                             rom_margin_deg=s.rom_margin_deg, max_saturated_s=s.max_saturated_s,
                             foot_link_m=s.foot_link_m, fivebar=fivebar, ts_s=s.ts_s)
    except SweepError as exc:
        raise InputError("the sweep's settings", str(exc)) from None


def load_references(paths: Sequence[Path], folder: Path, on_rom_violation: str, *,
                    dt_s: float) -> tuple[dict[str, Reference | str], list[dict]]:
    """The exercises' references and sources: the files given, or the session's in ``folder``.

    Each exercise's name (its file's stem without ``_ref``) to its Reference, or to why it has
    none (a refused reference of the bundled session). ``dt_s``: the controller's period.
    """
    from gonioflow.cli.files import read_reference

    if not paths:
        return session_references(folder, on_rom_violation, dt_s=dt_s)
    refs: dict[str, Reference | str] = {}
    sources = []
    for path in paths:
        if path.suffix.lower() != ".csv":
            raise InputError(str(path), "is not a Reference CSV (REF.csv, as written by "
                             "gonioflow reference)")
        ref, facts = read_reference(path, dt_s=dt_s)
        name = path.stem[:-4] if path.stem.endswith("_ref") else path.stem
        if name in refs:
            raise InputError(str(path), f"a second exercise named {name!r} (names come from "
                             "the file names)")
        refs[name] = ref
        sources.append(_source(name, ref, facts))
    return refs, sources


def _source(name: str, ref: Reference, facts: dict) -> dict:
    """A reference's entry in the sweep's definition: its files and their SHA-256."""
    return {"name": name, "file": facts["file"], "sha256": facts["sha256"],
            "sidecar": facts["sidecar"], "sidecar_sha256": facts["sidecar_sha256"],
            "position_limits_rad": [list(p) for p in ref.position_limits_rad]}


def session_references(folder: Path, on_rom_violation: str, *, dt_s: float
                       ) -> tuple[dict[str, Reference | str], list[dict]]:
    """The bundled session's exercises as references in ``folder`` (a refusal is kept)."""
    from gonioflow.atomic import write_text_atomic
    from gonioflow.cli.files import bundled_session, read_reference
    from gonioflow.cli.outputs import write_reference
    from gonioflow.ingest import read_recording
    from gonioflow.pipeline import angles_stage, reference_stage
    from gonioflow.synth import exercise

    _, cal, exercises = bundled_session()
    refs: dict[str, Reference | str] = {}
    sources = []
    for path in exercises:
        name = path.stem.split("_", 1)[1]
        ex = exercise(name)
        stage = angles_stage(read_recording(path), cal,
                             cal_source="the bundled session's calibration")
        angles = folder / f"{path.stem}_angles.csv"
        ref_csv = folder / f"{path.stem}_ref.csv"
        write_text_atomic(angles, stage.csv_text)  # a temporary folder's: not a set
        try:
            built = reference_stage(stage.csv_text, source=str(angles), input_name=angles.name,
                                    posture=ex.posture, rom_policy=on_rom_violation)
        except InputError as exc:
            reason = "reference refused: " + exc.what + (f" ({exc.where})" if exc.where
                                                         else "")
            click.echo(f"{path.stem}: {reason}", err=True)
            refs[name] = reason
            sources.append({"name": name, "file": None, "refused": reason,
                            "rom_policy": on_rom_violation})
            continue
        write_reference(built, ref_csv, quiet=True)
        ref, facts = read_reference(ref_csv, dt_s=dt_s)  # as the file holds it
        refs[name] = ref
        sources.append(_source(name, ref, facts) | {"rom_policy": on_rom_violation})
    return refs, sources


def portable_source(source: dict, built: Path) -> dict:
    """A source entry with the bundled session's temporary folder replaced by references/."""
    out = dict(source)
    for key in ("file", "sidecar"):
        if out.get(key) and Path(out[key]).parent == built:
            out[key] = f"{REFERENCES_DIR}/{Path(out[key]).name}"
    return out


def copy_references(built: Path, folder: Path, outs=None) -> None:
    """The references built for the sweep, into its folder as a set (or into ``outs``)."""
    from gonioflow.cli.outputs import output_set

    with output_set(outs, folder) as o:
        for path in sorted(built.iterdir()):
            o.write_bytes(folder / path.name, path.read_bytes())
