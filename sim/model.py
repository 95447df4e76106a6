"""The Nukawa plant: a planar RRR leg with a point mass at the distal end of each link.

Paper 000 (the Nukawa HIL paper), equations 2-19 and Table 1. Joints are the robot's relative
angles, counter-clockwise positive, gravity along -y: ``q1`` the thigh from the horizontal,
``q2`` the shank relative to the thigh, ``q3`` the foot relative to the shank (radians). Link
``i`` has length ``L_i`` and carries the point mass ``m_i = m_ip + m_ie`` (subject segment plus
robot link) at its distal end: the knee, the ankle and the foot's end. The plant is::

    M(q) qdd + V(q, qd) + G(q) = tau + tau_f,     tau_f = -kfr * qd   (viscous friction)

``M`` is equations 3-11 and ``G`` equations 16-19, as printed. ``V`` is equations 12-15 with the
erratum of equation 13 fixed: its last term lost the factor ``m3*L1`` and a bracket when typeset
and must read ``- m3*L1*(L2*sin(q2)*(q1p+q2p)^2 + L3*sin(q2+q3)*(q1p+q2p+q3p)^2)``; with that,
``V`` is the Coriolis/centripetal vector of ``M`` (Christoffel symbols), which the tests check
against an independent Lagrangian formulation (:mod:`gonioflow.sim.lagrange`).

Parameters come from Table 1 as printed (:meth:`NukawaModel.table1`, a subject of 1.85 m and
83 kg) or from a subject's height and mass through the segment tables (Table 2, De Leva: mass in
percent of body mass; Table 3, Plagenhoef: length in percent of height) plus the robot's link
masses (:meth:`NukawaModel.from_subject`, whose foot link is the robot's, Table 1's
``L3 = 0.3278 m``, for every subject). Table 1 does not follow from one column of Tables 2
and 3 (its thigh and shank are the female values, its foot mass the male one, and its
``L3 = 0.3278 m`` is not 4.25 % of 1.85 m), so it is a preset of its own.

Every method takes numpy arrays in SI units (``q`` in rad, ``qd`` in rad/s, ``tau`` in N m),
one state of shape ``(3,)`` or a batch of shape ``(..., 3)``, and returns numpy arrays. The
arithmetic is :mod:`gonioflow.sim.kernel`'s, compiled (:mod:`gonioflow.sim.jit`). One state
as a float64 array ``(3,)`` (any strides) costs under a microsecond a call (three attribute
checks, then the compiled code, which checks finiteness); :meth:`NukawaModel.dynamics_terms`
gives ``M``, ``V`` and ``G`` in one call. Any other input (lists, other dtypes, a batch) gives
the same numbers through the compiled batch, whose checks run in the same pass.

Examples
--------
>>> import numpy as np
>>> m = NukawaModel.table1()
>>> q = np.radians([0.0, 0.0, 90.0])            # supine: leg straight and horizontal
>>> np.round(m.gravity(q), 3)                     # N m held by hip, knee, ankle
array([371.724, 117.1  ,   0.   ])
>>> bool(np.abs(m.forward_dynamics(q, np.zeros(3), m.gravity(q))).max() < 1e-12)
True
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from gonioflow.sim import kernel
from gonioflow.sim.errors import DesignRangeWarning, SimInputError

# Table 1 of paper 000 (subject 1.85 m, 83 kg), exactly as printed
TABLE1_LENGTHS_M = (0.4607, 0.4755, 0.3278)
TABLE1_SUBJECT_MASSES_KG = (12.2674, 3.9923, 1.1371)
ROBOT_LINK_MASSES_KG = (19.0, 9.0, 11.0)  # m1e, m2e, m3e: the robot's own links
#: The robot's foot link, m: Table 1's ``L3``, every subject's (only the hip and knee links are
#: telescopic; the robot's 11 kg foot link sits at its end). See ``NukawaModel.from_subject``.
ROBOT_FOOT_LINK_M = TABLE1_LENGTHS_M[2]
#: ``foot_link_m`` that names Table 3's foot instead: 4.25 % of the subject's height.
FOOT_LINK_TABLE3 = "table3"
TABLE1_G = 9.8
TABLE1_FRICTION = (40.0, 40.0, 40.0)  # kfr1..3, used as viscous: N m s/rad
TABLE1_TORQUE_LIMITS_NM = (768.458, 371.377, 102.689)  # motor saturation
TABLE1_KP = 150.0
TABLE1_TD_S = 0.1

# Table 2 (De Leva 1996): segment mass, percent of body mass (thigh, shank, foot)
SEGMENT_MASS_PCT = {
    "male": (14.16, 4.33, 1.37),
    "female": (14.78, 4.81, 1.29),
    "average": (14.47, 4.57, 1.33),
}
# Table 3 (Plagenhoef 1983): segment length, percent of height (thigh, shank, foot)
SEGMENT_LENGTH_PCT = {
    "male": (23.2, 24.7, 4.25),
    "female": (24.9, 25.7, 4.25),
    "average": (24.05, 25.2, 4.25),
}
DESIGN_HEIGHT_RANGE_M = (1.44, 1.85)
DESIGN_MAX_MASS_KG = 85.0
#: The largest controller model mass error, a fraction (9: the masses taken 10 times too large).
MAX_MODEL_MASS_ERROR = 9.0
# beyond these the number is not a person in metres and kilograms (a unit slip, say 170 cm)
PLAUSIBLE_MIN_HEIGHT_M = 0.5  # below: not a person (millimetres or a typo)
PLAUSIBLE_MIN_MASS_KG = 10.0
PLAUSIBLE_MAX_HEIGHT_M = 3.0
PLAUSIBLE_MAX_MASS_KG = 500.0


def subject_problem(*, height_m: float | None = None,
                    mass_kg: float | None = None) -> tuple[str, str] | None:
    """What makes a height (m) or a body mass (kg) not a person's, or None.

    Returns ``(parameter, words)``: ``"height_m"`` or ``"mass_kg"``, and the value and why
    (outside :data:`PLAUSIBLE_MIN_HEIGHT_M`-:data:`PLAUSIBLE_MAX_HEIGHT_M` m or
    :data:`PLAUSIBLE_MIN_MASS_KG`-:data:`PLAUSIBLE_MAX_MASS_KG` kg: a unit slip, say cm).

    Examples
    --------
    >>> subject_problem(height_m=1.7, mass_kg=70.0) is None
    True
    >>> subject_problem(height_m=170.0)
    ('height_m', "170 is not a person's height in metres (0.5 to 3 m; centimetres? 1.70 m is 1.7)")
    >>> subject_problem(mass_kg=5.0)[1]
    "5 is not a person's mass in kilograms (10 to 500 kg)"
    """
    if height_m is not None and not PLAUSIBLE_MIN_HEIGHT_M <= height_m < PLAUSIBLE_MAX_HEIGHT_M:
        return "height_m", (f"{height_m:g} is not a person's height in metres "
                            f"({PLAUSIBLE_MIN_HEIGHT_M:g} to {PLAUSIBLE_MAX_HEIGHT_M:g} m; "
                            "centimetres? 1.70 m is 1.7)")
    if mass_kg is not None and not PLAUSIBLE_MIN_MASS_KG <= mass_kg < PLAUSIBLE_MAX_MASS_KG:
        return "mass_kg", (f"{mass_kg:g} is not a person's mass in kilograms "
                           f"({PLAUSIBLE_MIN_MASS_KG:g} to {PLAUSIBLE_MAX_MASS_KG:g} kg)")
    return None


def _triple(value, name: str) -> tuple[float, float, float]:
    """Three finite-or-infinite floats, or a refusal naming the parameter."""
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (3,))
    except (TypeError, ValueError):
        raise SimInputError(f"{name} must be three numbers (hip, knee, ankle), got {value!r}"
                            ) from None
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _array3(x, name: str) -> np.ndarray:
    """``x`` as a float array whose last axis has the three joints (shape only)."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise SimInputError(f"{name} must be numbers, got {x!r}") from None
    if arr.ndim == 0 or arr.shape[-1] != 3:
        raise SimInputError(f"{name} must have shape (3,) or (..., 3), got {arr.shape}")
    return arr


def _state(x, name: str) -> np.ndarray:
    """A float array whose last axis has the three joints, all finite."""
    arr = _array3(x, name)
    if not np.isfinite(arr).all():
        raise SimInputError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _c_rows(arr: np.ndarray) -> np.ndarray:
    """``arr`` as rows ``(N, 3)``, C-contiguous, aligned and writable (a copy if need be).

    The compiled batch functions then see one array type (a read-only or misaligned input
    would be another, compiled once more).
    """
    return np.require(arr.reshape(-1, 3), requirements="CAW")


def _rows3(x, name: str) -> tuple[np.ndarray, tuple]:
    """``x`` as a C-contiguous float array ``(N, 3)`` and its own shape ``(..., 3)``.

    Shape only: the compiled functions (:mod:`gonioflow.sim.jit`) check finiteness in the
    same pass as their arithmetic, and :func:`_state` words the refusal.
    """
    arr = _array3(x, name)
    return _c_rows(arr), arr.shape


_JIT = None  # the compiled kernels' module, once imported
_ONE = None  # the compiled one-state functions' machine code, once resolved (_one_state)
_F64 = np.dtype(np.float64)
_ndarray, _empty = np.ndarray, np.empty  # module names: a lookup less per call


def _jit():
    """The compiled kernels, imported on first use (numba loads in about 0.5 s)."""
    global _JIT
    if _JIT is None:
        from gonioflow.sim import jit

        _JIT = jit
    return _JIT


# One state per call: a call costs what Python does around the arithmetic (checks, the
# compiled call, the output arrays), so the fast path checks only that each joint vector is an
# ndarray of dtype float64 and shape (3,) (``type(x) is _ndarray and x.dtype is _F64 and
# x.shape == (3,)``, written out in each method: a helper's call adds about 20 ns each) and
# hands the arrays as they are to the compiled one-state functions' machine code
# (jit.one_state: no dispatcher; any strides), which check finiteness and return False, for
# _refuse to word the refusal. Anything else (lists, other dtypes or shapes, subclasses) goes
# the general path (_rows3 and the compiled batch), which gives the same numbers bit for bit
# (the same compiled arithmetic) or words the refusal.

def _one_state(p: np.ndarray) -> tuple:
    """The machine code of the fast path: :func:`gonioflow.sim.jit.one_state`.

    ``(mass, coriolis, gravity, terms, forward)``; ``p`` a model's parameter array (any
    model's: it only fixes the type).
    """
    global _ONE
    if _ONE is None:
        _ONE = _jit().one_state(p)
    return _ONE


def _refuse(*named) -> None:
    """The refusal of the first ``(array, name)`` that is not finite (as :func:`_state`)."""
    for x, name in named:
        _state(x, name)


def as_floats3(x, name: str) -> tuple[float, float, float]:
    """One joint vector (hip, knee, ankle) as three finite floats, or a refusal naming ``x``.

    The fast path, for one sample, of the checks every method of :class:`NukawaModel` makes
    on its arrays; the float-level loops (:mod:`gonioflow.sim.controller`,
    :mod:`gonioflow.replay.loop`) validate their inputs with it.

    Raises
    ------
    SimInputError
        Not three numbers, or not finite.

    Examples
    --------
    >>> import numpy as np
    >>> as_floats3(np.array([0.0, 1.0, 2.0]), "q")
    (0.0, 1.0, 2.0)
    >>> as_floats3([0.0, float("nan"), 2.0], "q")
    Traceback (most recent call last):
    ...
    gonioflow.sim.errors.SimInputError: q must be finite, got [0.0, nan, 2.0]
    """
    try:
        a, b, c = x.tolist() if isinstance(x, np.ndarray) else x
        a, b, c = float(a), float(b), float(c)
    except (TypeError, ValueError):  # the slow path says what is wrong
        arr = _state(x, name)
        if arr.size != 3:
            raise SimInputError(f"{name} must be three numbers (hip, knee, ankle), got "
                                f"shape {arr.shape}") from None
        a, b, c = arr.reshape(3).tolist()
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        raise SimInputError(f"{name} must be finite, got {[a, b, c]}")
    return a, b, c


@dataclass(frozen=True, eq=True)
class NukawaModel:
    """Parameters of the Nukawa plant, and its dynamics (equations 2-19, erratum fixed).

    Parameters
    ----------
    lengths_m : three floats
        ``L1, L2, L3``: thigh, shank and foot link lengths, m (each > 0).
    subject_masses_kg : three floats
        ``m1p, m2p, m3p``: the subject's thigh, shank and foot, kg (each >= 0).
    robot_masses_kg : three floats
        ``m1e, m2e, m3e``: the robot's links, kg (each >= 0). Each total mass must be > 0.
    g : float
        Gravity, m/s^2 (>= 0; Table 1: 9.8).
    kfr : three floats
        Viscous friction coefficient per joint, N m s/rad (>= 0; Table 1: 40).
    torque_limits_nm : three floats
        Motor saturation per joint, N m (> 0, ``inf`` for none); used by the controller.
    source : str
        Where the parameters came from (shown in reports).

    Raises
    ------
    SimInputError
        A parameter that is not three numbers, not finite, zero or negative where it cannot be.

    Examples
    --------
    >>> m = NukawaModel((0.45, 0.45, 0.3), (12.0, 4.0, 1.0), (19.0, 9.0, 11.0))
    >>> m.masses_kg
    (31.0, 13.0, 12.0)
    >>> NukawaModel((0.45, 0.0, 0.3), (12.0, 4.0, 1.0), (19.0, 9.0, 11.0))
    Traceback (most recent call last):
    ...
    gonioflow.sim.errors.SimInputError: lengths_m must be finite and > 0 m, got (0.45, 0.0, 0.3)
    """

    lengths_m: tuple[float, float, float]
    subject_masses_kg: tuple[float, float, float]
    robot_masses_kg: tuple[float, float, float] = ROBOT_LINK_MASSES_KG
    g: float = TABLE1_G
    kfr: tuple[float, float, float] = TABLE1_FRICTION
    torque_limits_nm: tuple[float, float, float] = TABLE1_TORQUE_LIMITS_NM
    source: str = "custom"
    _k: tuple = field(init=False, repr=False, compare=False)
    _p: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        lengths = _triple(self.lengths_m, "lengths_m")
        subject = _triple(self.subject_masses_kg, "subject_masses_kg")
        robot = _triple(self.robot_masses_kg, "robot_masses_kg")
        kfr = _triple(self.kfr, "kfr")
        limits = _triple(self.torque_limits_nm, "torque_limits_nm")
        if not all(math.isfinite(v) and v > 0 for v in lengths):
            raise SimInputError(f"lengths_m must be finite and > 0 m, got {lengths}")
        for name, vals in (("subject_masses_kg", subject), ("robot_masses_kg", robot)):
            if not all(math.isfinite(v) and v >= 0 for v in vals):
                raise SimInputError(f"{name} must be finite and >= 0 kg, got {vals}")
        if not all(a + b > 0 for a, b in zip(subject, robot, strict=True)):
            raise SimInputError("each link needs a mass > 0 (subject plus robot), got "
                                f"{subject} + {robot}")
        if not all(math.isfinite(v) and v >= 0 for v in kfr):
            raise SimInputError(f"kfr must be finite and >= 0 N m s/rad, got {kfr}")
        if not all(v > 0 and not math.isnan(v) for v in limits):
            raise SimInputError(f"torque_limits_nm must be > 0 N m (inf for none), got {limits}")
        try:
            g = float(self.g)
        except (TypeError, ValueError):
            raise SimInputError(f"g must be a number, got {self.g!r}") from None
        if not (math.isfinite(g) and g >= 0):
            raise SimInputError(f"g must be finite and >= 0 m/s^2, got {g}")
        for name, value in (("lengths_m", lengths), ("subject_masses_kg", subject),
                            ("robot_masses_kg", robot), ("kfr", kfr),
                            ("torque_limits_nm", limits), ("g", g),
                            ("source", str(self.source))):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_k", _constants(self))
        # the compiled functions' parameters; never written, but left writable: numba's fast
        # argument typing skips read-only arrays, which costs every call about 70 ns more
        object.__setattr__(self, "_p", np.array(kernel.model_parameters(
            lengths, self.masses_kg, g, kfr)))

    # ---------------------------------------------------------------- construction

    @classmethod
    def table1(cls) -> NukawaModel:
        """The paper's Table 1 exactly as printed (a subject of 1.85 m and 83 kg).

        Examples
        --------
        >>> m = NukawaModel.table1()
        >>> m.lengths_m, m.subject_masses_kg, m.robot_masses_kg
        ((0.4607, 0.4755, 0.3278), (12.2674, 3.9923, 1.1371), (19.0, 9.0, 11.0))
        >>> m.g, m.kfr, m.torque_limits_nm
        (9.8, (40.0, 40.0, 40.0), (768.458, 371.377, 102.689))
        """
        return cls(TABLE1_LENGTHS_M, TABLE1_SUBJECT_MASSES_KG, ROBOT_LINK_MASSES_KG,
                   TABLE1_G, TABLE1_FRICTION, TABLE1_TORQUE_LIMITS_NM,
                   source="Table 1 (subject 1.85 m, 83 kg)")

    @classmethod
    def from_subject(cls, *, height_m: float, mass_kg: float, sex: str = "average",
                     robot_masses_kg=ROBOT_LINK_MASSES_KG, g: float = TABLE1_G,
                     kfr=TABLE1_FRICTION,
                     torque_limits_nm=TABLE1_TORQUE_LIMITS_NM,
                     foot_link_m: float | str | None = None) -> NukawaModel:
        """Parameters for a subject: thigh and shank (Table 3), masses (Table 2), the robot's foot.

        ``L1, L2 = height_m * length% / 100`` for thigh and shank and ``m_ip = mass_kg * mass% /
        100`` for thigh, shank and foot, from the ``sex`` column (``"male"``, ``"female"`` or
        ``"average"``). The foot link ``L3`` is the robot's, Table 1's 0.3278 m
        (:data:`ROBOT_FOOT_LINK_M`), for every subject: only the robot's hip and knee links are
        telescopic, its 11 kg foot link carries the subject's foot at its end, and Table 1's
        ``L3`` is not Table 3's 4.25 % of its 1.85 m (0.079 m). ``foot_link_m`` sets another
        length (m), or ``"table3"`` (:data:`FOOT_LINK_TABLE3`) Table 3's 4.25 % of height:
        with that short foot and the robot's 11 kg at its end the ankle's time constant
        ``I / kfr`` is about 2 ms against the 20 ms period, which no 50 Hz controller tracks.

        Warns
        -----
        DesignRangeWarning
            Height outside 1.44-1.85 m or mass over 85 kg: the robot was not designed for it.

        Raises
        ------
        SimInputError
            Height or mass zero, negative, not finite or not a person in m and kg (height
            3 m or more, mass 500 kg or more); an unknown ``sex``; a foot link that is not a
            length > 0 m or ``"table3"``.

        Examples
        --------
        >>> m = NukawaModel.from_subject(height_m=1.7, mass_kg=70, sex="female")
        >>> [round(v, 6) for v in m.lengths_m]
        [0.4233, 0.4369, 0.3278]
        >>> [round(v, 6) for v in m.subject_masses_kg]
        [10.346, 3.367, 0.903]
        >>> round(NukawaModel.from_subject(height_m=1.7, mass_kg=70, foot_link_m="table3"
        ...                                ).lengths_m[2], 6)
        0.07225
        >>> import warnings
        >>> with warnings.catch_warnings(record=True) as caught:
        ...     warnings.simplefilter("always")
        ...     _ = NukawaModel.from_subject(height_m=1.9, mass_kg=90)
        >>> [w.category.__name__ for w in caught]
        ['DesignRangeWarning', 'DesignRangeWarning']
        """
        key = str(sex).lower()
        if key not in SEGMENT_MASS_PCT:
            raise SimInputError(f"sex must be one of male, female, average, got {sex!r}")
        height = _positive(height_m, "height_m", "m")
        mass = _positive(mass_kg, "mass_kg", "kg")
        problem = subject_problem(height_m=height, mass_kg=mass)
        if problem is not None:
            raise SimInputError(f"{problem[0]} = {problem[1]}")
        lo, hi = DESIGN_HEIGHT_RANGE_M
        if not lo <= height <= hi:
            warnings.warn(f"height {height:g} m is outside 1.44-1.85 m, the range the Nukawa "
                          "robot was designed for", DesignRangeWarning, stacklevel=2)
        if mass > DESIGN_MAX_MASS_KG:
            warnings.warn(f"body mass {mass:g} kg is over 85 kg, the most the Nukawa robot was "
                          "designed for", DesignRangeWarning, stacklevel=2)
        lengths = tuple(height * p / 100.0 for p in SEGMENT_LENGTH_PCT[key])
        if foot_link_m is None:
            foot, why = ROBOT_FOOT_LINK_M, "the robot's, Table 1"
        elif isinstance(foot_link_m, str):
            if foot_link_m.strip().lower() != FOOT_LINK_TABLE3:
                raise SimInputError(f"foot_link_m must be a length in m or "
                                    f"{FOOT_LINK_TABLE3!r}, got {foot_link_m!r}")
            foot, why = lengths[2], "Table 3, 4.25 % of height"
        else:
            foot, why = _positive(foot_link_m, "foot_link_m", "m"), "given"
        lengths = (*lengths[:2], foot)
        masses = tuple(mass * p / 100.0 for p in SEGMENT_MASS_PCT[key])
        return cls(lengths, masses, robot_masses_kg, g, kfr, torque_limits_nm,
                   source=f"subject {height:g} m, {mass:g} kg, {key} (Tables 2 and 3), "
                          f"foot link {foot:g} m ({why})")

    def scaled(self, *, mass: float = 1.0, length: float = 1.0) -> NukawaModel:
        """A copy with every mass (subject and robot) and/or every length scaled.

        For a controller whose model is off, e.g. ``mass=1.2`` for masses 20 % too large.

        Examples
        --------
        >>> m = NukawaModel.table1().scaled(mass=1.2)
        >>> [round(v, 4) for v in m.masses_kg]
        [37.5209, 15.5908, 14.5645]
        """
        fm = _positive(mass, "mass", "(factor)")
        fl = _positive(length, "length", "(factor)")
        return NukawaModel(tuple(v * fl for v in self.lengths_m),
                           tuple(v * fm for v in self.subject_masses_kg),
                           tuple(v * fm for v in self.robot_masses_kg), self.g, self.kfr,
                           self.torque_limits_nm,
                           source=f"{self.source}, masses x{fm:g}, lengths x{fl:g}")

    @property
    def kernel_constants(self) -> tuple:
        """The twelve grouped constants of the float kernel (:mod:`gonioflow.sim.kernel`).

        ``(A1, A2, A3, B12, B23, B13, G1, G2, G3, k1, k2, k3)``, computed once per model: the
        first argument of :func:`gonioflow.sim.kernel.advance`, ``accel`` and ``ctc``.

        Examples
        --------
        >>> from gonioflow.sim import kernel
        >>> m = NukawaModel.table1()
        >>> m.kernel_constants == kernel.constants(m.lengths_m, m.masses_kg, m.g, m.kfr)
        True
        """
        return self._k

    @property
    def masses_kg(self) -> tuple[float, float, float]:
        """Total point masses ``m_i = m_ip + m_ie`` at the knee, the ankle and the foot's end."""
        a, b = self.subject_masses_kg, self.robot_masses_kg
        return (a[0] + b[0], a[1] + b[1], a[2] + b[2])

    def to_dict(self) -> dict:
        """JSON-ready parameters.

        Examples
        --------
        >>> sorted(NukawaModel.table1().to_dict())[:3]
        ['g_m_s2', 'kfr_nms_per_rad', 'lengths_m']
        """
        return {"source": self.source, "lengths_m": list(self.lengths_m),
                "subject_masses_kg": list(self.subject_masses_kg),
                "robot_masses_kg": list(self.robot_masses_kg), "g_m_s2": self.g,
                "kfr_nms_per_rad": list(self.kfr),
                "torque_limits_nm": [v if math.isfinite(v) else None
                                     for v in self.torque_limits_nm]}

    # ---------------------------------------------------------------- dynamics (eqs 2-19)

    def mass_matrix(self, q) -> np.ndarray:
        """The mass matrix ``M(q)``, equations 3-11, shape ``(..., 3, 3)``, kg m^2.

        Examples
        --------
        >>> import numpy as np
        >>> M = NukawaModel.table1().mass_matrix([0.0, 0.0, 0.0])
        >>> round(float(M[2, 2]), 6), bool(np.allclose(M, M.T, rtol=1e-15))
        (1.304166, True)
        """
        if type(q) is _ndarray and q.dtype is _F64 and q.shape == (3,):
            out = _empty((3, 3))
            if (_ONE or _one_state(self._p))[0](self._p, q, out):
                return out
            _refuse((q, "q"))
        rows, shape = _rows3(q, "q")
        out = np.empty((rows.shape[0], 3, 3))
        if not _jit().mass_matrix(self._p, rows, out):
            _refuse((q, "q"))
        return out.reshape(shape + (3,))

    def coriolis(self, q, dq) -> np.ndarray:
        """The Coriolis and centripetal vector ``V(q, qd)``, equations 12-15, N m.

        Equation 13 with its erratum fixed (see the module docstring).

        Examples
        --------
        >>> import numpy as np
        >>> m = NukawaModel.table1()
        >>> np.round(m.coriolis([0.0, np.pi / 2, 0.0], [1.0, 0.0, 0.0]), 4)  # knee bent 90
        array([0.    , 7.3378, 1.8329])
        """
        if (type(q) is _ndarray and q.dtype is _F64 and q.shape == (3,)
                and type(dq) is _ndarray and dq.dtype is _F64 and dq.shape == (3,)):
            out = _empty(3)
            if (_ONE or _one_state(self._p))[1](self._p, q, dq, out):
                return out
            _refuse((q, "q"), (dq, "dq"))
        rows, shape = _rows3(q, "q")
        drows, dshape = _rows3(dq, "dq")
        if dshape != shape:
            rows, drows, shape = _broadcast3(q, dq)
        out = np.empty((rows.shape[0], 3))
        if not _jit().coriolis(self._p, rows, drows, out):
            _refuse((q, "q"), (dq, "dq"))
        return out.reshape(shape)

    def gravity(self, q) -> np.ndarray:
        """The gravity vector ``G(q)``, equations 16-19, N m.

        Examples
        --------
        >>> import numpy as np
        >>> np.round(NukawaModel.table1().gravity(np.radians([-90.0, 0.0, 90.0])), 3) + 0.0
        array([38.99, 38.99, 38.99])
        """
        if type(q) is _ndarray and q.dtype is _F64 and q.shape == (3,):
            out = _empty(3)
            if (_ONE or _one_state(self._p))[2](self._p, q, out):
                return out
            _refuse((q, "q"))
        rows, shape = _rows3(q, "q")
        out = np.empty((rows.shape[0], 3))
        if not _jit().gravity(self._p, rows, out):
            _refuse((q, "q"))
        return out.reshape(shape)

    def dynamics_terms(self, q, dq) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(M(q), V(q, qd), G(q))`` in one call, as :meth:`mass_matrix`, :meth:`coriolis`, ...

        The three terms of the plant's equation, for a caller that needs them all (a
        computed-torque law): on one state, one check of ``q`` and ``dq`` and one Python call
        instead of three. The same numbers, shapes and refusals as the three methods.

        Examples
        --------
        >>> import numpy as np
        >>> m = NukawaModel.table1()
        >>> q, dq = np.array([0.3, -1.0, 1.2]), np.array([1.0, -2.0, 0.5])
        >>> M, V, G = m.dynamics_terms(q, dq)
        >>> M.shape, V.shape, G.shape
        ((3, 3), (3,), (3,))
        >>> bool(np.array_equal(M, m.mass_matrix(q)) and np.array_equal(V, m.coriolis(q, dq)))
        True
        """
        if (type(q) is _ndarray and q.dtype is _F64 and q.shape == (3,)
                and type(dq) is _ndarray and dq.dtype is _F64 and dq.shape == (3,)):
            M, V, G = _empty((3, 3)), _empty(3), _empty(3)
            if (_ONE or _one_state(self._p))[3](self._p, q, dq, M, V, G):
                return M, V, G
            _refuse((q, "q"), (dq, "dq"))
        return self.mass_matrix(q), self.coriolis(q, dq), self.gravity(q)

    def friction(self, dq) -> np.ndarray:
        """The viscous friction torque on the joints, ``tau_f = -kfr * qd``, N m.

        Examples
        --------
        >>> NukawaModel.table1().friction([1.0, 0.0, -0.5]).tolist()
        [-40.0, -0.0, 20.0]
        """
        return -np.asarray(self.kfr) * _state(dq, "dq")

    def forward_dynamics(self, q, dq, tau) -> np.ndarray:
        """Joint accelerations of the plant under the motor torques ``tau``, friction included.

        ``qdd = M(q)^-1 (tau - kfr*qd - V(q, qd) - G(q))``, rad/s^2. ``tau`` is applied as given
        (saturation is the controller's: :mod:`gonioflow.sim.controller`).

        Examples
        --------
        >>> import numpy as np
        >>> m = NukawaModel.table1()
        >>> qdd = m.forward_dynamics(np.radians([0.0, 0.0, 90.0]), np.zeros(3), np.zeros(3))
        >>> bool(qdd[0] < 0)          # unheld, the horizontal leg falls
        True
        """
        if (type(q) is _ndarray and q.dtype is _F64 and q.shape == (3,)
                and type(dq) is _ndarray and dq.dtype is _F64 and dq.shape == (3,)
                and type(tau) is _ndarray and tau.dtype is _F64 and tau.shape == (3,)):
            out = _empty(3)
            if (_ONE or _one_state(self._p))[4](self._p, q, dq, tau, out):
                return out
            _refuse((q, "q"), (dq, "dq"), (tau, "tau"))
        rows, shape = _rows3(q, "q")
        drows, dshape = _rows3(dq, "dq")
        trows, tshape = _rows3(tau, "tau")
        if not shape == dshape == tshape:
            rows, drows, trows, shape = _broadcast3(q, dq, tau)
        out = np.empty((rows.shape[0], 3))
        if not _jit().forward_dynamics(self._p, rows, drows, trows, out):
            _refuse((q, "q"), (dq, "dq"), (tau, "tau"))
        return out.reshape(shape)

    def inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        """Motor torques that give the accelerations ``ddq``: ``M ddq + V + G + kfr*qd``, N m.

        Examples
        --------
        >>> import numpy as np
        >>> m = NukawaModel.table1()
        >>> q, dq, tau = np.array([0.3, -1.0, 1.2]), np.array([1.0, -2.0, 0.5]), np.ones(3)
        >>> bool(np.allclose(m.inverse_dynamics(q, dq, m.forward_dynamics(q, dq, tau)), tau))
        True
        """
        q, dq, ddq = _state(q, "q"), _state(dq, "dq"), _state(ddq, "ddq")
        return ((self.mass_matrix(q) @ ddq[..., None])[..., 0] + self.coriolis(q, dq)
                + self.gravity(q) - self.friction(dq))

    def kinetic_energy(self, q, dq) -> np.ndarray:
        """Kinetic energy ``qd^T M(q) qd / 2``, J.

        Examples
        --------
        >>> float(NukawaModel.table1().kinetic_energy([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]))
        0.652082...
        """
        q, dq = _state(q, "q"), _state(dq, "dq")
        return 0.5 * np.einsum("...i,...ij,...j->...", dq, self.mass_matrix(q), dq)

    def potential_energy(self, q) -> np.ndarray:
        """Potential energy ``g * sum(m_i * y_i)`` of the point masses, J (0 at hip height).

        Examples
        --------
        >>> import math
        >>> round(float(NukawaModel.table1().potential_energy([math.pi / 2, 0.0, 0.0])), 3)
        410.714
        """
        q = _state(q, "q")
        L1, L2, L3 = self.lengths_m
        m1, m2, m3 = self.masses_kg
        a1 = q[..., 0]
        a2 = a1 + q[..., 1]
        a3 = a2 + q[..., 2]
        y1 = L1 * np.sin(a1)
        y2 = y1 + L2 * np.sin(a2)
        y3 = y2 + L3 * np.sin(a3)
        return self.g * (m1 * y1 + m2 * y2 + m3 * y3)


def _broadcast3(*arrays) -> tuple:
    """Joint arrays of different shapes broadcast together: ``(*rows (N, 3), shape)``."""
    try:
        full = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in arrays))
    except ValueError:
        raise SimInputError("the joint arrays must broadcast together, got shapes "
                            f"{[np.shape(a) for a in arrays]}") from None
    return (*(_c_rows(a) for a in full), full[0].shape)


def _positive(value, name: str, unit: str) -> float:
    if isinstance(value, bool):
        raise SimInputError(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SimInputError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise SimInputError(f"{name} must be finite and > 0 {unit}, got {v:g}")
    return v


def _constants(model: NukawaModel) -> tuple:
    """The constants of the fast float kernel (:mod:`gonioflow.sim.kernel`)."""
    return kernel.constants(model.lengths_m, model.masses_kg, model.g, model.kfr)
