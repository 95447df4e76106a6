"""The five-bar knee device's model for the commands (fivebar --dynamics, replay, plant).

Shared by ``gonioflow fivebar``, ``gonioflow replay --device fivebar`` and ``gonioflow plant
serve --device fivebar`` (a command never imports another): the geometry TOML with its
``[dynamics]`` table as one :class:`~gonioflow.sim.fivebar_model.FiveBarModel`, and a leg's
motion (the paper's rho angles) as the device's actuated joints, every refusal one line.

The subject's mass is not in the geometry: the paper gives none, ``70 kg`` is the default
(:data:`DEFAULT_SUBJECT_MASS_KG`, BMI 24 for the paper's 1.70 m subject), stated in every
output that uses it.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gonioflow.errors import InputError

if TYPE_CHECKING:
    from gonioflow.sim.fivebar_model import FiveBarModel

#: The subject's body mass when none is given, kg (paper 001 gives none; BMI 24 at 1.70 m).
DEFAULT_SUBJECT_MASS_KG = 70.0
#: The two devices a replay or a plant server can run.
DEVICES = ("nukawa", "fivebar")


def _geometry_source(path: Path | None) -> str:
    from gonioflow.cli.files import DEFAULT_GEOMETRY

    return f"gonioflow.trajectories/{DEFAULT_GEOMETRY}" if path is None else str(path)


def _geometry_data(path: Path | None) -> dict:
    """The geometry TOML as a dict (its validity already checked by ``load_geometry``)."""
    import tomllib

    from gonioflow.cli.files import DEFAULT_GEOMETRY, read_input_text

    if path is None:
        from importlib.resources import files

        text = (files("gonioflow.trajectories") / DEFAULT_GEOMETRY).read_text(encoding="utf-8")
    else:
        text = read_input_text(path)
    return tomllib.loads(text)


def load_device(path: Path | None, *, thigh_m: float | None = None, leg_m: float | None = None,
                subject_mass_kg: float | None = None, sex: str = "average") -> FiveBarModel:
    """The device's model: the geometry TOML (default the shipped one), its ``[dynamics]``.

    ``thigh_m``, ``leg_m`` replace the file's ``[subject]``; ``subject_mass_kg`` defaults to
    :data:`DEFAULT_SUBJECT_MASS_KG`. Refusals name the file or the option (InputError).

    Examples
    --------
    >>> m = load_device(None)
    >>> m.geometry.l5_m, [round(v, 2) for v in m.segment_masses_kg], m.friction_nms_rad
    (1.125, [10.13, 3.2], (0.0, 0.0))
    """
    from gonioflow.cli.files import load_geometry
    from gonioflow.sim.errors import SimInputError
    from gonioflow.sim.fivebar_model import FiveBarModel, dynamics_from_dict
    from gonioflow.sim.model import subject_problem

    for option, value in (("--thigh-m", thigh_m), ("--leg-m", leg_m),
                          ("--subject-mass-kg", subject_mass_kg)):
        if value is not None and not (math.isfinite(value) and value > 0):
            unit = "kg" if option == "--subject-mass-kg" else "m"
            raise InputError(option, f"must be finite and above 0 {unit}, not {value}")
    problem = subject_problem(mass_kg=subject_mass_kg)
    if problem is not None:  # the Nukawa plant's bounds
        raise InputError("--subject-mass-kg", problem[1])
    geometry = load_geometry(path).with_subject(thigh_m=thigh_m, leg_m=leg_m)
    source = _geometry_source(path)
    mass = DEFAULT_SUBJECT_MASS_KG if subject_mass_kg is None else subject_mass_kg
    try:
        dyn = dynamics_from_dict(_geometry_data(path))
    except SimInputError as exc:
        raise InputError(source, f"[dynamics]: {exc}") from None
    dyn.setdefault("sex", sex)
    try:
        return FiveBarModel.table2(geometry.thigh_m, geometry.leg_m, mass, geometry, **dyn)
    except SimInputError as exc:
        raise InputError(source, str(exc)) from None


_SAMPLE = re.compile(r"^(?:sample|state) (\d+): ")


def refusal(exc: Exception, source: str, time_s: np.ndarray | None = None,
            hint: str = "") -> InputError:
    """A model's SimInputError as a one-line InputError, its ``sample k`` as ``t = ... s``."""
    text = str(exc)
    where = None
    found = _SAMPLE.match(text)
    if found and time_s is not None and int(found.group(1)) < len(time_s):
        text = text[found.end():]
        where = f"t = {float(time_s[int(found.group(1))]):.3f} s"
    return InputError(source, text + hint, where)


def leg_from_robot(q_rad: np.ndarray, dq_rad_s: np.ndarray, ddq_rad_s2: np.ndarray) -> tuple:
    """The leg's rho1, rho2 and their rates from a Reference's robot joints (rad).

    ``rho1 = pi - q1`` (the thigh's direction in the device frame), ``rho2 = -q2`` (knee
    flexion), whatever the backrest (the device's frame is the bed's, as q1's).

    Examples
    --------
    >>> q = np.array([[np.pi / 2, -0.5, 0.0]])
    >>> [round(float(v[0]), 6) for v in leg_from_robot(q, q, q)]
    [1.570796, 0.5, -1.570796, 0.5, -1.570796, 0.5]
    """
    q, dq, ddq = (np.asarray(a, dtype=float) for a in (q_rad, dq_rad_s, ddq_rad_s2))
    return np.pi - q[:, 0], -q[:, 1], -dq[:, 0], -dq[:, 1], -ddq[:, 0], -ddq[:, 1]


def actuated_from_leg(model: FiveBarModel, leg: tuple, *, time_s: np.ndarray, source: str,
                      hint: str = "") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Q1, Q2, their rates and accelerations (n, 2) for the leg's (rho1, rho2, rates...).

    A heel the device cannot take (out of reach, at a chain's workspace boundary, on the
    other branch) is refused with its time.

    Examples
    --------
    >>> m = load_device(None)
    >>> t = np.array([0.0, 0.02])
    >>> leg = (np.full(2, 2.7), np.full(2, 1.0), *np.zeros((4, 2)))
    >>> q, dq, ddq = actuated_from_leg(m, leg, time_s=t, source="x")
    >>> q.shape, float(np.abs(dq).max())
    ((2, 2), 0.0)
    """
    from gonioflow.sim.errors import SimInputError
    from gonioflow.sim.fivebar_model import heel_from_leg

    heel = heel_from_leg(*leg, model.geometry)
    try:
        return model.actuated_from_heel(*heel)
    except SimInputError as exc:
        raise refusal(exc, source, time_s, hint) from None

