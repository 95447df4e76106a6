"""The ``gonioflow`` command line: the group, its lazy command table and the entry point.

Every command exits 0 on success and 2 on bad input, printing one line
``error: <file>: <what>[, <where>]`` and writing no output file. Each command is a module of
this package (``gonioflow.cli.replay``, ...), imported only when it runs or its help is shown,
so ``gonioflow --help`` starts fast. Commands share :mod:`gonioflow.cli.files` (inputs),
:mod:`gonioflow.cli.outputs` (a stage's files and lines), :mod:`gonioflow.cli.types` (click
types) and :mod:`gonioflow.cli.replay_options` (the replay option set), and run the pipeline
through :mod:`gonioflow.pipeline`: a command never runs another command.
"""

from __future__ import annotations

import importlib
import logging
import os
import re
import sys
import warnings

import click

from gonioflow import __version__
from gonioflow.errors import InputError

log = logging.getLogger("gonioflow")

# command name -> "module:attribute" of a click command, imported on first use
LAZY_COMMANDS = {
    "ingest": "gonioflow.cli.ingest:ingest",
    "synth": "gonioflow.cli.synth:synth",
    "calibrate": "gonioflow.cli.calibrate:calibrate",
    "angles": "gonioflow.cli.angles:angles",
    "fivebar": "gonioflow.cli.fivebar:fivebar",
    "reference": "gonioflow.cli.reference:reference",
    "validate-model": "gonioflow.cli.validate:validate_model",
    "replay": "gonioflow.cli.replay:replay",
    "plant": "gonioflow.cli.plant:plant",
    "run": "gonioflow.cli.run:run",
    "demo": "gonioflow.cli.demo:demo",
    "table6": "gonioflow.cli.table6:table6",
    "sweep": "gonioflow.cli.sweep:sweep",
    "tune": "gonioflow.cli.tune:tune",
}


class _Group(click.Group):
    """A click group whose sub-commands are imported lazily."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(LAZY_COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in LAZY_COMMANDS:
            return None
        module, attr = LAZY_COMMANDS[name].split(":")
        return getattr(importlib.import_module(module), attr)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="gonioflow")
@click.option("-v", "--verbose", count=True, help="More log output (-v info, -vv debug).")
@click.option("-q", "--quiet", is_flag=True, help="Only errors.")
def cli(verbose: int, quiet: bool) -> None:
    """gonioflow: goniometer recordings to safe, validated rehabilitation-robot references."""
    if quiet:
        level = logging.ERROR
    else:
        level = {0: logging.WARNING, 1: logging.INFO}.get(verbose, logging.DEBUG)
    for handler in list(log.handlers):
        log.removeHandler(handler)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(levelname)s: %(message)s"))
    log.addHandler(handler)
    log.setLevel(level)
    log.propagate = False


#: A number written with 16 or more digits (a 300-digit integer, 1e-320 spelt out...), not
#: part of a name: rounded to 6 significant digits in a message.
_LONG_NUMBER = re.compile(r"(?<![\w./-])-?(?:\d{16,}(?:\.\d*)?|\d+\.\d{16,})(?:[eE][-+]?\d+)?"
                          r"(?![\w.])")


def rounded(message: str) -> str:
    """``message`` with its over-long numbers rounded (6 significant digits).

    Examples
    --------
    >>> rounded("a.csv: gain " + "9" * 300 + " counts/deg, line 3")
    'a.csv: gain 1e+300 counts/deg, line 3'
    >>> rounded("run-20260101/x.csv: value 0.12345678901234567890")
    'run-20260101/x.csv: value 0.123457'
    >>> rounded("--seed: must be between 0 and 9223372036854775807, got -1")  # exact
    '--seed: must be between 0 and 9223372036854775807, got -1'
    """
    def shorter(match: re.Match[str]) -> str:
        text = match.group(0)
        if text.lstrip("-").isdigit() and len(text.lstrip("-")) <= 20:  # an int64 bound: exact
            return text
        try:
            return f"{float(text):.6g}"
        except (ValueError, OverflowError):
            return match.group(0)[:12] + "..."

    return _LONG_NUMBER.sub(shorter, message)


def main(argv: list[str] | None = None) -> None:
    """Console entry point: run the CLI, turning refusals into ``error: ...`` and exit code 2.

    numpy's floating-point RuntimeWarnings never reach the terminal (a refusal says what is
    wrong in one line; worker processes inherit the filter through ``PYTHONWARNINGS``).
    """
    os.environ.setdefault("PYTHONWARNINGS", "ignore::RuntimeWarning")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        _main(argv)


def _main(argv: list[str] | None) -> None:
    try:
        cli.main(args=argv, prog_name="gonioflow", standalone_mode=False)
    except InputError as exc:
        click.echo(f"error: {rounded(str(exc))}", err=True)
        sys.exit(2)
    except click.exceptions.Abort:
        click.echo("error: aborted", err=True)
        sys.exit(130)
    except click.UsageError as exc:  # a wrong option or argument: one line too
        where = exc.ctx.command_path if exc.ctx else "gonioflow"
        click.echo(f"error: {where}: {rounded(exc.format_message())} (see --help)", err=True)
        sys.exit(2)
    except click.ClickException as exc:
        click.echo(f"error: {exc.format_message()}", err=True)
        sys.exit(exc.exit_code)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except BrokenPipeError:  # `gonioflow ingest x --json | head`
        sys.exit(0)
    except Exception as exc:  # a bug, not bad input: say so in one line unless debugging
        if log.isEnabledFor(logging.DEBUG):
            raise
        click.echo(f"error: internal error: {type(exc).__name__}: {exc} "
                   "(a bug in gonioflow; run with -vv for the traceback)", err=True)
        sys.exit(1)
    sys.exit(0)

