"""The replay option set: one decorator for every command that replays (run, demo, sweep...).

The commands: replay, run, demo, sweep, tune.

The subject (``--subject-height-m``, ``--subject-mass-kg``, ``--sex``, ``--foot-link-m``), the
controller (``--kp``, ``--td-s``, ``--model-mass-error``, ``--friction-compensation``) and the
supervisor (``--path-tolerance-deg``, ``--rom-margin-deg``, ``--max-saturated-s``,
``--stop-on-violation``), checked and
handed to the command as one :class:`~gonioflow.replay.setup.ReplaySettings` argument,
``replay_settings``. The defaults are the library's (:class:`ReplaySettings`'s fields). A sweep
has its subjects and gains as axes: it takes the set without them (``subject=False,
gains=False``). A new replay option goes here, once.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import fields

import click

from gonioflow.cli.types import FootLink
from gonioflow.errors import InputError
from gonioflow.replay.setup import ReplaySettings
from gonioflow.sim.model import MAX_MODEL_MASS_ERROR

DEFAULTS = {f.name: f.default for f in fields(ReplaySettings)}
FOOT_HELP = ("foot link length, m, or 'table3' for Table 3's 4.25 % of height [default: the "
             "robot's foot link, Table 1's 0.3278 m, for every subject]")


def finite(name: str, value: float, *, low: float, strict: bool = True) -> None:
    """Refuse a value that is not a finite number above ``low`` (or at least it)."""
    ok = math.isfinite(value) and (value > low if strict else value >= low)
    if not ok:
        raise InputError(name, f"must be a finite number {'>' if strict else '>='} {low:g}, "
                         f"got {value:g}")


def replay_options(*, subject: bool = True, gains: bool = True, max_saturated: bool = True,
                   friction: bool = True, stop: bool = True,
                   path_tolerance_help: str | None = None) -> Callable:
    """The replay options on a command, collected into its ``replay_settings`` argument.

    ``subject=False``: only ``--foot-link-m`` of the subject options (a sweep's subjects are
    axes; the foot link is every subject's). ``gains=False``: no ``--kp``, ``--td-s``,
    ``--model-mass-error`` (a sweep's axes). ``max_saturated=False``: no
    ``--max-saturated-s`` (the supervisor's default). ``friction=False``: no
    ``--friction-compensation`` (the demo replays both ways). ``stop=False``: no
    ``--stop-on-violation`` (a study scores whole references). ``path_tolerance_help``:
    another help text for ``--path-tolerance-deg``.
    """
    d = DEFAULTS
    options = []
    if subject:
        options += [
            click.option("--subject-height-m", type=float,
                         help="Plant for this subject (Tables 2, 3), with --subject-mass-kg; "
                              "default the paper's Table 1 (1.85 m, 83 kg)."),
            click.option("--subject-mass-kg", type=float, help="The subject's body mass, kg."),
            click.option("--foot-link-m", type=FootLink(), default=None,
                         help="The subject plant's " + FOOT_HELP + "."),
            click.option("--sex", type=click.Choice(["male", "female", "average"]),
                         default=None, help="Segment tables' column (default average); needs "
                                            "the subject's height."),
        ]
    else:
        options.append(click.option("--foot-link-m", type=FootLink(), default=None,
                                    help="Every subject's " + FOOT_HELP + "."))
    if gains:
        options += [
            click.option("--model-mass-error", type=float, default=d["model_mass_error"],
                         show_default=True,
                         help="The controller's model has every mass off by this fraction "
                              "(0.2: 20 % too heavy; -0.2: too light)."),
            click.option("--kp", type=float, default=d["kp"], show_default=True,
                         help="Proportional gain, 1/s^2."),
            click.option("--td-s", type=float, default=d["td_s"], show_default=True,
                         help="Derivative time, s (Kd = Kp * Td)."),
        ]
    if friction:
        options.append(click.option(
            "--friction-compensation", is_flag=True,
            help="Add the model's viscous friction kfr * qd to the law (not the paper's: "
                 "without it the robot trails a moving reference by about 0.1 s)."))
    options += [
        click.option("--path-tolerance-deg", type=float, default=d["path_tolerance_deg"],
                     show_default=True,
                     help=path_tolerance_help or "A violation when a joint's tracking error "
                                                 "exceeds this, deg."),
        click.option("--rom-margin-deg", type=float, default=d["rom_margin_deg"],
                     show_default=True,
                     help="A violation when a joint leaves the sidecar's range of motion by "
                          "more, deg."),
    ]
    if max_saturated:
        options.append(click.option(
            "--max-saturated-s", type=float, default=d["max_saturated_s"], show_default=True,
            help="A violation when a motor stays saturated longer than this, s."))
    if stop:
        options.append(click.option(
            "--stop-on-violation", is_flag=True,
            help="Halt the replay at the first violation, as a robot's safety layer would "
                 "(the trace and scores then end there); default: replay the whole "
                 "reference and record every violation."))

    names = []  # the parameters the options add (the command does not see them)
    for option in options:
        probe = option(lambda: None)
        names.append(probe.__click_params__[-1].name)

    def decorate(func: Callable) -> Callable:
        @functools.wraps(func)
        def command(*args, **kwargs):
            given = {name: kwargs.pop(name) for name in names}
            # the five-bar device's subject is its geometry's leg: the mass alone is enough
            mass_alone = kwargs.get("device") == "fivebar"
            return func(*args, replay_settings=_settings(given, subject=subject,
                                                         mass_alone=mass_alone), **kwargs)

        for option in reversed(options):
            command = option(command)
        return command

    return decorate


def _settings(given: dict, *, subject: bool, mass_alone: bool = False) -> ReplaySettings:
    """The options' values checked (one-line refusals naming the option) as settings.

    ``mass_alone``: a subject may be its mass alone (``--device fivebar``: the leg's lengths
    are the geometry's).
    """
    v = DEFAULTS | given
    if "kp" in given:
        finite("--kp", v["kp"], low=0.0)
        finite("--td-s", v["td_s"], low=0.0)
    finite("--path-tolerance-deg", v["path_tolerance_deg"], low=0.0)
    finite("--rom-margin-deg", v["rom_margin_deg"], low=0.0, strict=False)
    finite("--max-saturated-s", v["max_saturated_s"], low=0.0, strict=False)
    if "model_mass_error" in given:
        finite("--model-mass-error", v["model_mass_error"], low=-1.0)
        if v["model_mass_error"] > MAX_MODEL_MASS_ERROR:
            raise InputError("--model-mass-error", f"must be a fraction (0.2 for 20 %), at most "
                             f"{MAX_MODEL_MASS_ERROR:g}, got {v['model_mass_error']:g}")
    height, mass = given.get("subject_height_m"), given.get("subject_mass_kg")
    if subject:
        if mass_alone and height is not None and mass is None:
            raise InputError("--subject-height-m", "is not used by the five-bar device (the "
                             "geometry's [subject] sets the thigh and leg): give "
                             "--subject-mass-kg alone")
        if (height is None) != (mass is None) and not (mass_alone and height is None):
            raise InputError("--subject-height-m", "give both --subject-height-m and "
                             "--subject-mass-kg, or neither (Table 1's subject)")
        if given.get("sex") is not None and height is None and not (
                mass_alone and mass is not None):
            raise InputError("--sex", "applies to a subject: give --subject-height-m and "
                             "--subject-mass-kg too")
        if v["foot_link_m"] is not None:
            if height is None:
                raise InputError("--foot-link-m", "applies to a subject: give "
                                 "--subject-height-m and --subject-mass-kg too (Table 1's "
                                 "foot is 0.3278 m)")
    return ReplaySettings(height_m=height, mass_kg=mass, sex=given.get("sex") or "average",
                          foot_link_m=v["foot_link_m"], kp=v["kp"], td_s=v["td_s"],
                          model_mass_error=v["model_mass_error"],
                          friction_compensation=v["friction_compensation"],
                          path_tolerance_deg=v["path_tolerance_deg"],
                          rom_margin_deg=v["rom_margin_deg"],
                          max_saturated_s=v["max_saturated_s"],
                          stop_on_violation=v["stop_on_violation"])
