"""The plant's TCP protocol (version 2): fixed-layout, length-prefixed, little-endian frames.

A controller (the client) drives a plant (the server) over one TCP connection:

1. client -> server ``HELLO`` (the protocol version, the device kind, ``Ts``, the Runge-Kutta
   steps per tick, the initial state ``q0, dq0``, and the whole plant: for the Nukawa robot
   its link lengths, subject and robot masses, friction, motor limits and ``g``; for the
   five-bar knee device its geometry, links, subject's thigh and leg, friction, torque limits,
   ``g``, assembly branch and knee; :data:`FIVEBAR_FIELDS`);
2. server -> client ``HELLO_OK`` (the steps per tick it uses and the state it starts from) or
   ``ERROR`` (a code and a short reason), after which it closes the connection;
3. per tick ``k = 1, 2, ...``: client -> server ``TORQUE`` (tick ``k``, ``tau1..3`` in N m,
   held for ``dt`` s); server -> client ``STATE`` (tick ``k``, the plant's time, ``q1..3``
   in rad, ``dq1..3`` in rad/s), or ``ERROR``; the five-bar device has two joints: its
   TORQUE is ``(tau1, tau2, 0)``, its STATE ``(Q1, Q2, 0)``, ``(Q1', Q2', 0)``;
4. client -> server ``BYE``; the server answers ``BYE`` and closes.

Every frame is ``u32 length`` (the bytes that follow it) then a 12-byte header ``u8 type,
u8 version, u16 reserved (0), u64 tick`` then the type's payload, whose size is fixed (the
HELLO's by its device kind). The byte layouts and the bounds a HELLO must keep
(:func:`check_hello`) are in ``docs/replay.md`` ("TCP protocol"). The functions here are
pure: they pack frames to bytes (or into a buffer the caller keeps: the per-tick
:func:`pack_torque_into`, :func:`pack_state_into`) and unpack bytes to frames (or take a
tick's numbers straight from a buffer: :func:`tick_values`), refusing
(:class:`ProtocolError`) a wrong version, type, length, reserved field, tick, a non-finite
number or a HELLO out of bounds.

Examples
--------
>>> data = pack_torque(7, (1.0, -2.0, 0.5), 0.02)
>>> len(data), data[:4].hex()
(48, '2c000000')
>>> f = unpack_frame(data, expect=TORQUE, tick=7)
>>> f.tick, f.tau, f.dt_s
(7, (1.0, -2.0, 0.5), 0.02)
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

from gonioflow.errors import GonioflowError
from gonioflow.robot import ROBOT_TS_S

__all__ = ["BYE", "DEVICE_FIELDS", "DEVICE_FIVEBAR", "DEVICE_NAMES", "DEVICE_NUKAWA",
           "DEVICE_PARAMS", "ERROR", "ERROR_NAMES", "E_BUSY", "E_DEADLINE", "E_INTERNAL",
           "E_MALFORMED", "E_MODEL", "E_PLANT", "E_SEQUENCE", "E_TICK", "E_TORQUE",
           "E_VERSION", "FIVEBAR_FIELDS", "FIVEBAR_SIZES", "G_RANGE", "HEADER", "HELLO",
           "HELLO_COMMON", "HELLO_OK", "KNEE_FREE", "LENGTH", "LENGTH_RANGE_M",
           "MAX_ABS_DQ0_RAD_S", "MAX_ABS_Q0_RAD", "MAX_ABS_X_M", "MAX_CENTROID_M",
           "MAX_FRAME_BYTES", "MAX_INERTIA_KGM2", "MAX_KFR", "MAX_MASS_KG", "MAX_SUBSTEPS",
           "MAX_TORQUE_LIMIT_NM", "MIN_SINGULAR_RANGE_DEG", "NUKAWA_FIELDS", "PAYLOADS",
           "STATE", "STATE_FRAME", "TORQUE", "TORQUE_FRAME", "TS_RANGE_S", "TYPE_NAMES",
           "VERSION", "Frame", "Hello", "ProtocolError", "check_hello", "fivebar_params",
           "frame_length", "frame_length_from", "nukawa_params", "pack_bye", "pack_error",
           "pack_hello", "pack_hello_ok", "pack_state", "pack_state_into", "pack_torque",
           "pack_torque_into", "tick_values", "unpack_frame"]

#: Version 2: the HELLO carries the device kind and the whole plant (version 1 carried a
#: model kind and a subject's height, mass and sex).
VERSION = 2

HELLO, HELLO_OK, ERROR, TORQUE, STATE, BYE = 1, 2, 3, 4, 5, 6
TYPE_NAMES = {HELLO: "HELLO", HELLO_OK: "HELLO_OK", ERROR: "ERROR", TORQUE: "TORQUE",
              STATE: "STATE", BYE: "BYE"}

# the device a HELLO describes (its plant parameters follow the HELLO's common part)
DEVICE_NUKAWA, DEVICE_FIVEBAR = 0, 1
DEVICE_NAMES = {DEVICE_NUKAWA: "nukawa", DEVICE_FIVEBAR: "fivebar"}

# error codes an ERROR frame carries
(E_VERSION, E_MALFORMED, E_MODEL, E_TICK, E_BUSY, E_SEQUENCE, E_INTERNAL, E_TORQUE, E_PLANT,
 E_DEADLINE) = range(1, 11)
ERROR_NAMES = {E_VERSION: "version", E_MALFORMED: "malformed", E_MODEL: "model",
               E_TICK: "tick", E_BUSY: "busy", E_SEQUENCE: "sequence",
               E_INTERNAL: "internal", E_TORQUE: "torque", E_PLANT: "plant",
               E_DEADLINE: "deadline"}

# ---- the bounds a HELLO must keep (a server no client can hold: bounded work per TORQUE)
TS_RANGE_S = (1e-4, 0.1)  # the controller's period
MAX_SUBSTEPS = 1000  # Runge-Kutta steps per tick, given or the server's default
LENGTH_RANGE_M = (0.01, 2.0)  # each link
MAX_MASS_KG = 300.0  # each subject segment and each robot link (>= 0; each total > 0)
MAX_KFR = 1000.0  # viscous friction, N m s/rad (>= 0)
MAX_TORQUE_LIMIT_NM = 1e5  # each motor limit, finite and > 0; a TORQUE beyond it is refused
G_RANGE = (0.0, 20.0)  # m/s^2
MAX_ABS_Q0_RAD = 2 * math.pi
MAX_ABS_DQ0_RAD_S = 50.0
# the five-bar device's (lengths, masses, friction, torque limits and g as above)
MAX_ABS_X_M = 2.0  # the heel on the base line with the leg straight, and the heel's floor
MAX_CENTROID_M = 2.0  # each link's and segment's centroid from its proximal joint (>= 0)
MAX_INERTIA_KGM2 = 100.0  # each link's and segment's inertia about its centroid (>= 0)
MIN_SINGULAR_RANGE_DEG = (0.0, 45.0)  # the model's distance to a singularity, (0, 45]
KNEE_FREE = 0  # the only knee a five-bar plant serves (a passive subject's free pin)

LENGTH = struct.Struct("<I")
HEADER = struct.Struct("<BBHQ")
#: The HELLO's common part: device kind, reserved, substeps (0: the server's default),
#: reserved, Ts s, q0[3] rad, dq0[3] rad/s; the device's parameters follow.
HELLO_COMMON = struct.Struct("<BBHId3d3d")
#: Each device's plant parameters after :data:`HELLO_COMMON`, and their names (triples are
#: hip, knee, ankle).
DEVICE_PARAMS = {DEVICE_NUKAWA: struct.Struct("<3d3d3d3d3dd"),
                 DEVICE_FIVEBAR: struct.Struct("<5dd2d4d4d4d2d2d2dd2d2dddbbbBI")}
NUKAWA_FIELDS = ("lengths_m", "subject_masses_kg", "robot_masses_kg", "kfr",
                 "torque_limits_nm", "g")
#: The five-bar device's parameters and how many numbers each is (in the HELLO's order):
#: L1..L5, x, the subject's thigh and leg lengths, L1..L4's masses, centroids and inertias,
#: the thigh's and leg's likewise, g, friction and torque limits on Q1, Q2, the model's least
#: distance to a singularity, the heel's floor; then the integers: each chain's assembly
#: mode, the heel's branch (+1 or -1), the knee (:data:`KNEE_FREE`), and 4 reserved bytes.
FIVEBAR_SIZES = {"lengths_m": 5, "x_m": 1, "subject_lengths_m": 2, "link_masses_kg": 4,
                 "link_centroids_m": 4, "link_inertias_kgm2": 4, "segment_masses_kg": 2,
                 "segment_centroids_m": 2, "segment_inertias_kgm2": 2, "g": 1,
                 "friction_nms_rad": 2, "torque_limits_nm": 2, "min_singular_deg": 1,
                 "min_heel_y_m": 1, "mode_chain1": 1, "mode_chain2": 1, "branch": 1,
                 "knee": 1}
FIVEBAR_FIELDS = tuple(FIVEBAR_SIZES)
DEVICE_FIELDS = {DEVICE_NUKAWA: NUKAWA_FIELDS, DEVICE_FIVEBAR: FIVEBAR_FIELDS}
_FIVEBAR_INTS = ("mode_chain1", "mode_chain2", "branch", "knee")
PAYLOADS = {
    HELLO: None,  # HELLO_COMMON + DEVICE_PARAMS[device]
    # substeps used, reserved, time s, q[3], dq[3]
    HELLO_OK: struct.Struct("<II7d"),
    # error code, reason (UTF-8, NUL-padded)
    ERROR: struct.Struct("<H126s"),
    # tau[3] N m, dt s
    TORQUE: struct.Struct("<4d"),
    # time s, q[3] rad, dq[3] rad/s
    STATE: struct.Struct("<7d"),
    BYE: struct.Struct("<"),
}
_SIZES = [HELLO_COMMON.size + d.size for d in DEVICE_PARAMS.values()] + [
    v.size for v in PAYLOADS.values() if v is not None]
MAX_FRAME_BYTES = LENGTH.size + HEADER.size + max(_SIZES)  # anything longer is refused


def _whole(ftype: int) -> struct.Struct:
    """One layout for a whole frame of ``ftype``: length prefix, header, payload."""
    return struct.Struct(LENGTH.format + HEADER.format[1:] + PAYLOADS[ftype].format[1:])


#: The per-tick frames whole, each in one layout (length prefix, header, payload: the same
#: bytes as :func:`pack_torque` and :func:`pack_state`): what :func:`pack_torque_into` and
#: :func:`pack_state_into` write into a buffer the caller keeps, and :func:`tick_values`
#: reads in one call. 48 and 72 bytes.
TORQUE_FRAME = _whole(TORQUE)
STATE_FRAME = _whole(STATE)
_TICK_FRAMES = {TORQUE: TORQUE_FRAME, STATE: STATE_FRAME}
_TICK_END = 2**64  # ticks are u64


class ProtocolError(GonioflowError, ValueError):
    """A frame that breaks the protocol; :attr:`code` is the ERROR code to answer with."""

    def __init__(self, message: str, code: int = E_MALFORMED) -> None:
        super().__init__(message)
        self.code = code


def nukawa_params(model=None) -> dict:
    """A Nukawa plant's HELLO parameters (:data:`NUKAWA_FIELDS`) from a ``NukawaModel``.

    Default Table 1's plant.

    Examples
    --------
    >>> p = nukawa_params()
    >>> p["lengths_m"], p["g"]
    ((0.4607, 0.4755, 0.3278), 9.8)
    """
    if model is None:
        from gonioflow.sim.model import NukawaModel

        model = NukawaModel.table1()
    return {name: getattr(model, name) for name in NUKAWA_FIELDS}


def fivebar_params(model) -> dict:
    """A five-bar plant's HELLO parameters (:data:`FIVEBAR_FIELDS`) from a ``FiveBarModel``.

    Everything the plant is built from; a torque limit of ``inf`` (none) is sent as
    :data:`MAX_TORQUE_LIMIT_NM`, the most a TORQUE may carry (the limits only bound the
    TORQUEs the server takes: the controller saturates on the client's side).

    Examples
    --------
    >>> from gonioflow.sim.fivebar_model import FiveBarModel
    >>> p = fivebar_params(FiveBarModel.table2(0.458, 0.386, 70.0))
    >>> p["lengths_m"][4], p["subject_lengths_m"], p["torque_limits_nm"], p["knee"]
    (1.125, (0.458, 0.386), (100000.0, 100000.0), 0)
    """
    geo = model.geometry
    return {"lengths_m": (geo.l1_m, geo.l2_m, geo.l3_m, geo.l4_m, geo.l5_m),
            "x_m": geo.x_m, "subject_lengths_m": (geo.thigh_m, geo.leg_m),
            "link_masses_kg": tuple(model.link_masses_kg),
            "link_centroids_m": tuple(model.link_centroids_m),
            "link_inertias_kgm2": tuple(model.link_inertias_kgm2),
            "segment_masses_kg": tuple(model.segment_masses_kg),
            "segment_centroids_m": tuple(model.segment_centroids_m),
            "segment_inertias_kgm2": tuple(model.segment_inertias_kgm2),
            "g": model.g, "friction_nms_rad": tuple(model.friction_nms_rad),
            "torque_limits_nm": tuple(min(v, MAX_TORQUE_LIMIT_NM)
                                      for v in model.torque_limits_nm),
            "min_singular_deg": model.min_singular_deg, "min_heel_y_m": geo.min_heel_y_m,
            "mode_chain1": geo.mode_chain1, "mode_chain2": geo.mode_chain2,
            "branch": model.branch, "knee": KNEE_FREE}


def _flat_params(device: int, params: dict) -> list:
    """The device's parameters in the HELLO's order (checked: numbers, counts, integers)."""
    fields = DEVICE_FIELDS[device]
    missing = [k for k in fields if k not in params]
    if missing:
        raise ProtocolError(f"params lack {missing}", E_MODEL)
    if device == DEVICE_NUKAWA:
        sizes = {k: 3 for k in NUKAWA_FIELDS[:-1]} | {"g": 1}
    else:
        sizes = FIVEBAR_SIZES
    out: list = []
    for k in fields:
        v = params[k]
        if device == DEVICE_FIVEBAR and k in _FIVEBAR_INTS:
            if not isinstance(v, int) or isinstance(v, bool) or not -128 <= v <= 127:
                raise ProtocolError(f"HELLO: {k} must be a small integer, got {v!r}",
                                    E_MODEL)
            out.append(v)
            continue
        vals = (v,) if sizes[k] == 1 and not isinstance(v, tuple | list) else v
        try:
            vals = tuple(float(a) for a in vals)
        except (TypeError, ValueError):
            raise ProtocolError(f"HELLO: {k} must be {sizes[k]} number(s), got {v!r}",
                                E_MODEL) from None
        if len(vals) != sizes[k]:
            raise ProtocolError(f"HELLO: {k} must be {sizes[k]} number(s), got {len(vals)}",
                                E_MODEL)
        out.extend(vals)
    return out


def _params_from_flat(device: int, values) -> dict:
    """The device's parameter dict from the HELLO's numbers (scalars as floats or ints)."""
    sizes = ({k: 3 for k in NUKAWA_FIELDS[:-1]} | {"g": 1} if device == DEVICE_NUKAWA
             else FIVEBAR_SIZES)
    out, i = {}, 0
    for k in DEVICE_FIELDS[device]:
        n = sizes[k]
        out[k] = values[i] if n == 1 else tuple(values[i:i + n])
        i += n
    return out


@dataclass(frozen=True)
class Hello:
    """A client's HELLO: the device, ``Ts``, steps per tick, initial state, and the plant."""

    device: str  # "nukawa" or "fivebar"
    ts_s: float
    substeps: int  # 0: the plant's default for ts_s
    q0: tuple[float, float, float]
    dq0: tuple[float, float, float]
    params: dict = field(default_factory=dict)  # the device's: DEVICE_FIELDS
    version: int = VERSION
    tick: int = 0


@dataclass(frozen=True)
class Frame:
    """Any unpacked frame: its type, tick and the fields its type has (others are None)."""

    type: int
    tick: int
    hello: Hello | None = None
    substeps: int | None = None
    time_s: float | None = None
    q: tuple[float, float, float] | None = None
    dq: tuple[float, float, float] | None = None
    tau: tuple[float, float, float] | None = None
    dt_s: float | None = None
    code: int | None = None
    reason: str | None = None

    @property
    def name(self) -> str:
        """The frame type's name (``"TORQUE"``...)."""
        return TYPE_NAMES[self.type]


def _frame(ftype: int, tick: int, payload: bytes) -> bytes:
    body = HEADER.pack(ftype, VERSION, 0, tick) + payload
    return LENGTH.pack(len(body)) + body


def _tick(tick: int) -> int:
    if not isinstance(tick, int) or isinstance(tick, bool) or not 0 <= tick < _TICK_END:
        raise ProtocolError(f"tick must be a whole number in [0, 2**64), got {tick!r}")
    return tick


def _f3(x, name: str) -> tuple[float, float, float]:
    try:
        v = tuple(float(a) for a in x)
    except (TypeError, ValueError):
        raise ProtocolError(f"{name} must be three numbers, got {x!r}") from None
    if len(v) != 3:
        raise ProtocolError(f"{name} must be three numbers, got {len(v)}")
    if not all(math.isfinite(a) for a in v):
        raise ProtocolError(f"{name} must be finite, got {list(v)}")
    return v


def _finite(x, name: str) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ProtocolError(f"{name} must be a number, got {x!r}") from None
    if not math.isfinite(v):
        raise ProtocolError(f"{name} must be finite, got {v}")
    return v


def _within(name: str, values, lo: float, hi: float, unit: str, *, low_open=False) -> None:
    for v in values:
        if not (math.isfinite(v) and (v > lo if low_open else v >= lo) and v <= hi):
            raise ProtocolError(f"HELLO: {name} {v:g} {unit} outside "
                                f"{'(' if low_open else '['}{lo:g}, {hi:g}] {unit}", E_MODEL)


def check_hello(hello: Hello) -> Hello:
    """Refuse a HELLO outside the protocol's bounds (:class:`ProtocolError`, code ``model``).

    ``Ts`` in :data:`TS_RANGE_S`; ``substeps`` 0 (the server's default) to
    :data:`MAX_SUBSTEPS`; ``|q0| <=`` :data:`MAX_ABS_Q0_RAD`, ``|dq0| <=``
    :data:`MAX_ABS_DQ0_RAD_S`; for the Nukawa robot each length in :data:`LENGTH_RANGE_M`,
    each mass in ``[0,`` :data:`MAX_MASS_KG` ``]``, each friction in ``[0,``
    :data:`MAX_KFR` ``]``, each motor limit in ``(0,`` :data:`MAX_TORQUE_LIMIT_NM` ``]``,
    ``g`` in :data:`G_RANGE`. For the five-bar device: ``q0[2] = dq0[2] = 0`` (two joints),
    L1..L5 and the subject's thigh and leg in :data:`LENGTH_RANGE_M`, ``|x|`` and ``|floor|``
    ``<=`` :data:`MAX_ABS_X_M`, masses in ``[0,`` :data:`MAX_MASS_KG` ``]``, centroids in
    ``[0,`` :data:`MAX_CENTROID_M` ``]``, inertias in ``[0,`` :data:`MAX_INERTIA_KGM2` ``]``,
    ``g``, friction and torque limits as the Nukawa's, ``min_singular_deg`` in
    :data:`MIN_SINGULAR_RANGE_DEG` (open below), modes and branch +1 or -1, the knee
    :data:`KNEE_FREE`. What the plant's own model refuses (a link without mass, an unstable
    step count, a geometry that does not close, an initial state it cannot take) the server
    refuses when it builds it.

    Examples
    --------
    >>> h = unpack_frame(pack_hello(), expect=HELLO).hello
    >>> check_hello(h).device
    'nukawa'
    >>> from dataclasses import replace
    >>> check_hello(replace(h, ts_s=1e6))
    Traceback (most recent call last):
    ...
    gonioflow.replay.protocol.ProtocolError: HELLO: Ts 1e+06 s outside [0.0001, 0.1] s
    """
    if hello.device not in DEVICE_NAMES.values():
        raise ProtocolError(f"HELLO: device {hello.device!r} is not one of "
                            f"{sorted(DEVICE_NAMES.values())}", E_MODEL)
    _within("Ts", [hello.ts_s], *TS_RANGE_S, "s")
    n = hello.substeps
    if not isinstance(n, int) or isinstance(n, bool) or not 0 <= n <= MAX_SUBSTEPS:
        raise ProtocolError(f"HELLO: substeps {n!r} outside [0, {MAX_SUBSTEPS}] (0: the "
                            "server's default)", E_MODEL)
    _within("q0", hello.q0, -MAX_ABS_Q0_RAD, MAX_ABS_Q0_RAD, "rad")
    _within("dq0", hello.dq0, -MAX_ABS_DQ0_RAD_S, MAX_ABS_DQ0_RAD_S, "rad/s")
    p = hello.params
    if hello.device == "fivebar":
        _check_fivebar(hello)
        return hello
    if set(p) != set(NUKAWA_FIELDS):
        raise ProtocolError(f"HELLO: the nukawa plant needs {list(NUKAWA_FIELDS)}", E_MODEL)
    _within("link length", p["lengths_m"], *LENGTH_RANGE_M, "m")
    _within("subject mass", p["subject_masses_kg"], 0.0, MAX_MASS_KG, "kg")
    _within("robot link mass", p["robot_masses_kg"], 0.0, MAX_MASS_KG, "kg")
    _within("friction kfr", p["kfr"], 0.0, MAX_KFR, "N m s/rad")
    _within("motor limit", p["torque_limits_nm"], 0.0, MAX_TORQUE_LIMIT_NM, "N m",
            low_open=True)
    _within("g", [p["g"]], *G_RANGE, "m/s^2")
    return hello


def _check_fivebar(hello: Hello) -> None:
    """The five-bar device's bounds (:func:`check_hello`)."""
    p = hello.params
    if set(p) != set(FIVEBAR_FIELDS):
        raise ProtocolError(f"HELLO: the fivebar plant needs {list(FIVEBAR_FIELDS)}", E_MODEL)
    if hello.q0[2] != 0.0 or hello.dq0[2] != 0.0:
        raise ProtocolError("HELLO: the five-bar device has two joints: q0[2] and dq0[2] "
                            "must be 0", E_MODEL)
    _within("link length", p["lengths_m"], *LENGTH_RANGE_M, "m")
    _within("x", [p["x_m"]], -MAX_ABS_X_M, MAX_ABS_X_M, "m")
    _within("subject's thigh or leg", p["subject_lengths_m"], *LENGTH_RANGE_M, "m")
    for who in ("link", "segment"):
        _within(f"{who} mass", p[f"{who}_masses_kg"], 0.0, MAX_MASS_KG, "kg")
        _within(f"{who} centroid", p[f"{who}_centroids_m"], 0.0, MAX_CENTROID_M, "m")
        _within(f"{who} inertia", p[f"{who}_inertias_kgm2"], 0.0, MAX_INERTIA_KGM2, "kg m^2")
    _within("g", [p["g"]], *G_RANGE, "m/s^2")
    _within("friction", p["friction_nms_rad"], 0.0, MAX_KFR, "N m s/rad")
    _within("torque limit", p["torque_limits_nm"], 0.0, MAX_TORQUE_LIMIT_NM, "N m",
            low_open=True)
    _within("min_singular", [p["min_singular_deg"]], *MIN_SINGULAR_RANGE_DEG, "deg",
            low_open=True)
    _within("min_heel_y", [p["min_heel_y_m"]], -MAX_ABS_X_M, MAX_ABS_X_M, "m")
    for k in ("mode_chain1", "mode_chain2", "branch"):
        if p[k] not in (1, -1):
            raise ProtocolError(f"HELLO: {k} {p[k]!r} must be +1 or -1", E_MODEL)
    if p["knee"] != KNEE_FREE:
        raise ProtocolError(f"HELLO: knee {p['knee']!r}: the plant serves the free knee "
                            f"({KNEE_FREE}) only", E_MODEL)


def pack_hello(*, device: str = "nukawa", params: dict | None = None,
               ts_s: float = ROBOT_TS_S, substeps: int = 0, q0=(0.0, 0.0, 0.0),
               dq0=(0.0, 0.0, 0.0)) -> bytes:
    """A HELLO frame (tick 0): the device and its plant, ``Ts``, steps per tick, initial state.

    ``params``: the plant (:func:`nukawa_params` of a ``NukawaModel``; default Table 1's);
    ``substeps`` 0 lets the server choose (as :class:`~gonioflow.replay.plant.SimPlant`).
    Refused (:class:`ProtocolError`) if outside the bounds of :func:`check_hello`.

    Examples
    --------
    >>> data = pack_hello(q0=(0.0, 0.0, 1.5))
    >>> len(data), unpack_frame(data, expect=HELLO).hello.q0
    (208, (0.0, 0.0, 1.5))
    """
    kinds = {v: k for k, v in DEVICE_NAMES.items()}
    if device not in kinds:
        raise ProtocolError(f"device must be one of {sorted(kinds)}, got {device!r}", E_MODEL)
    kind = kinds[device]
    if params is None:
        if kind != DEVICE_NUKAWA:
            raise ProtocolError(f"a {device} HELLO needs its params", E_MODEL)
        params = nukawa_params()
    flat = _flat_params(kind, dict(params))
    hello = Hello(device, _finite(ts_s, "ts_s"), substeps, _f3(q0, "q0"), _f3(dq0, "dq0"),
                  _params_from_flat(kind, flat))
    if not all(math.isfinite(v) for v in flat):
        raise ProtocolError(f"HELLO: the {device} plant's parameters must be finite", E_MODEL)
    check_hello(hello)
    payload = HELLO_COMMON.pack(kind, 0, substeps, 0, hello.ts_s, *hello.q0,
                                *hello.dq0) + DEVICE_PARAMS[kind].pack(
                                    *flat, *((0,) if kind == DEVICE_FIVEBAR else ()))
    return _frame(HELLO, 0, payload)


def pack_hello_ok(substeps: int, q, dq, time_s: float = 0.0) -> bytes:
    """The server's HELLO_OK (tick 0): steps per tick it uses and the state it starts from.

    Examples
    --------
    >>> f = unpack_frame(pack_hello_ok(4, (0, 0, 1), (0, 0, 0)), expect=HELLO_OK)
    >>> f.substeps, f.q
    (4, (0.0, 0.0, 1.0))
    """
    return _frame(HELLO_OK, 0, PAYLOADS[HELLO_OK].pack(int(substeps), 0, float(time_s),
                                                       *_f3(q, "q"), *_f3(dq, "dq")))


def pack_error(code: int, reason: str, tick: int = 0) -> bytes:
    """An ERROR frame: a code (:data:`ERROR_NAMES`) and a reason (cut to 126 UTF-8 bytes).

    Examples
    --------
    >>> f = unpack_frame(pack_error(E_BUSY, "another client is running"))
    >>> f.name, ERROR_NAMES[f.code], f.reason
    ('ERROR', 'busy', 'another client is running')
    """
    raw = reason.encode("utf-8")[:126].decode("utf-8", "ignore").encode("utf-8")
    return _frame(ERROR, _tick(tick), PAYLOADS[ERROR].pack(int(code), raw))


def pack_torque(tick: int, tau, dt_s: float) -> bytes:
    """A TORQUE frame: tick ``k`` (from 1), ``tau1..3`` N m held for ``dt_s`` s.

    Examples
    --------
    >>> len(pack_torque(1, (0.0, 0.0, 0.0), 0.02))
    48
    """
    return _frame(TORQUE, _tick(tick), PAYLOADS[TORQUE].pack(*_f3(tau, "tau"),
                                                             _finite(dt_s, "dt_s")))


def pack_state(tick: int, time_s: float, q, dq) -> bytes:
    """A STATE frame: the plant at the end of tick ``k``: time s, ``q1..3``, ``dq1..3``.

    Examples
    --------
    >>> f = unpack_frame(pack_state(3, 0.06, (1, 2, 3), (4, 5, 6)), expect=STATE, tick=3)
    >>> f.time_s, f.q, f.dq
    (0.06, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0))
    """
    return _frame(STATE, _tick(tick), PAYLOADS[STATE].pack(_finite(time_s, "time_s"),
                                                           *_f3(q, "q"), *_f3(dq, "dq")))


def pack_bye(tick: int = 0) -> bytes:
    """A BYE frame (either side): the session ends.

    Examples
    --------
    >>> pack_bye().hex()
    '0c000000060200000000000000000000'
    """
    return _frame(BYE, _tick(tick), b"")


def pack_torque_into(buf: bytearray | memoryview, tick: int, tau, dt_s: float) -> int:
    """:func:`pack_torque` written at the start of ``buf``; the frame's size in bytes (48).

    The same bytes and the same refusals as :func:`pack_torque`: three Python floats in a
    list or tuple, a float ``dt_s`` and an int tick, all finite, are packed straight into
    ``buf`` (:data:`TORQUE_FRAME`, one call, no bytes object: the client's per-tick path);
    anything else goes through :func:`pack_torque` and is copied in.

    Examples
    --------
    >>> buf = bytearray(TORQUE_FRAME.size)
    >>> pack_torque_into(buf, 7, [1.0, -2.0, 0.5], 0.02)
    48
    >>> bytes(buf) == pack_torque(7, (1.0, -2.0, 0.5), 0.02)
    True
    >>> pack_torque_into(buf, 8, [float("nan"), 0.0, 0.0], 0.02)
    Traceback (most recent call last):
    ...
    gonioflow.replay.protocol.ProtocolError: tau must be finite, got [nan, 0.0, 0.0]
    """
    if (type(tau) is list or type(tau) is tuple) and len(tau) == 3:
        t1, t2, t3 = tau
        if (type(t1) is float and type(t2) is float and type(t3) is float
                and type(dt_s) is float and type(tick) is int and 0 <= tick < _TICK_END):
            x = t1 + t2 + t3 + dt_s
            if x - x == 0.0:  # all finite (with an inf or a NaN, or if the sum overflows: not)
                TORQUE_FRAME.pack_into(buf, 0, TORQUE_FRAME.size - LENGTH.size, TORQUE,
                                       VERSION, 0, tick, t1, t2, t3, dt_s)
                return TORQUE_FRAME.size
    data = pack_torque(tick, tau, dt_s)
    buf[:len(data)] = data
    return len(data)


def pack_state_into(buf: bytearray | memoryview, tick: int, time_s: float, q,
                    dq) -> int:
    """:func:`pack_state` written at the start of ``buf``; the frame's size in bytes (72).

    The same bytes and the same refusals as :func:`pack_state`; Python floats (``q`` and
    ``dq`` lists or tuples of three) are packed straight into ``buf`` (:data:`STATE_FRAME`:
    the server's per-tick path), anything else through :func:`pack_state`.

    Examples
    --------
    >>> buf = bytearray(STATE_FRAME.size)
    >>> pack_state_into(buf, 3, 0.06, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0))
    72
    >>> bytes(buf) == pack_state(3, 0.06, (1, 2, 3), (4, 5, 6))
    True
    """
    if ((type(q) is tuple or type(q) is list) and (type(dq) is tuple or type(dq) is list)
            and len(q) == 3 and len(dq) == 3 and type(time_s) is float
            and type(tick) is int and 0 <= tick < _TICK_END):
        q1, q2, q3 = q
        d1, d2, d3 = dq
        if (type(q1) is float and type(q2) is float and type(q3) is float
                and type(d1) is float and type(d2) is float and type(d3) is float):
            x = time_s + q1 + q2 + q3 + d1 + d2 + d3
            if x - x == 0.0:  # all finite
                STATE_FRAME.pack_into(buf, 0, STATE_FRAME.size - LENGTH.size, STATE, VERSION,
                                      0, tick, time_s, q1, q2, q3, d1, d2, d3)
                return STATE_FRAME.size
    data = pack_state(tick, time_s, q, dq)
    buf[:len(data)] = data
    return len(data)


def frame_length(prefix: bytes) -> int:
    """The body length a 4-byte prefix announces; refused if no frame can be that long.

    Examples
    --------
    >>> frame_length(bytes.fromhex("2c000000"))
    44
    >>> frame_length(bytes.fromhex("ffffff7f"))
    Traceback (most recent call last):
    ...
    gonioflow.replay.protocol.ProtocolError: frame of 2147483647 bytes: ... 12 to 348 ...
    """
    if len(prefix) != LENGTH.size:
        raise ProtocolError(f"a length prefix is 4 bytes, got {len(prefix)}")
    (n,) = LENGTH.unpack(prefix)
    if not HEADER.size <= n <= MAX_FRAME_BYTES - LENGTH.size:
        raise ProtocolError(f"frame of {n} bytes: frames are {HEADER.size} to "
                            f"{MAX_FRAME_BYTES - LENGTH.size} bytes after the length prefix")
    return n


def frame_length_from(data: bytes | bytearray | memoryview, offset: int = 0) -> int:
    """:func:`frame_length` of the 4-byte prefix at ``data[offset:]`` (a buffer), not copied.

    Examples
    --------
    >>> frame_length_from(b"xx" + pack_bye(), 2)
    12
    """
    (n,) = LENGTH.unpack_from(data, offset)
    if HEADER.size <= n <= MAX_FRAME_BYTES - LENGTH.size:
        return n
    return frame_length(bytes(data[offset:offset + LENGTH.size]))  # refused, with its reason


def tick_values(data: bytes | bytearray | memoryview, offset: int, n: int, ftype: int,
                tick: int | None = None) -> tuple | None:
    """A valid TORQUE or STATE frame's fields straight from a buffer, or None.

    ``data[offset:]`` holds a whole frame whose prefix announces ``n`` bytes
    (:func:`frame_length_from`). If it is a frame :func:`unpack_frame` takes with
    ``expect=ftype`` (and ``tick``, when given), its fields in :data:`TORQUE_FRAME` or
    :data:`STATE_FRAME` order: ``(length, type, version, 0, tick, *numbers)``, from one
    ``unpack_from`` (both sides' per-tick path: no copy, no :class:`Frame`). Otherwise
    None: an ERROR, a BYE, a frame that breaks the protocol, or one whose finite numbers sum
    past the largest float; the caller then gives the frame to :func:`unpack_frame`, which
    returns it or says why it is refused.

    Examples
    --------
    >>> data = pack_state(3, 0.06, (1, 2, 3), (4, 5, 6))
    >>> tick_values(data, 0, frame_length_from(data), STATE, tick=3)[4:]
    (3, 0.06, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    >>> tick_values(data, 0, frame_length_from(data), STATE, tick=4) is None
    True
    """
    layout = _TICK_FRAMES[ftype]
    if n != layout.size - LENGTH.size:
        return None
    v = layout.unpack_from(data, offset)
    if v[1] != ftype or v[2] != VERSION or v[3] != 0 or (tick is not None and v[4] != tick):
        return None
    x = sum(v)  # the header's integers are finite: finite if the numbers are
    return v if x - x == 0.0 else None


def unpack_frame(data: bytes, *, expect: int | tuple[int, ...] | None = None,
                 tick: int | None = None) -> Frame:
    """One whole frame (length prefix included) to a :class:`Frame`, checked.

    Refused (:class:`ProtocolError`): a length prefix that does not match the bytes, a
    version other than :data:`VERSION`, an unknown type or one not in ``expect``, a payload
    of the wrong size, a non-zero reserved field, a tick other than ``tick`` (when given),
    non-finite numbers. An ERROR frame is returned whatever ``expect`` says, so that the
    caller can show the peer's reason.

    Examples
    --------
    >>> unpack_frame(pack_bye(), expect=BYE).name
    'BYE'
    >>> unpack_frame(pack_torque(2, (0, 0, 0), 0.02), expect=TORQUE, tick=3)
    Traceback (most recent call last):
    ...
    gonioflow.replay.protocol.ProtocolError: TORQUE for tick 2, expected tick 3
    >>> bad = bytearray(pack_bye()); bad[5] = 9
    >>> unpack_frame(bytes(bad))
    Traceback (most recent call last):
    ...
    gonioflow.replay.protocol.ProtocolError: protocol version 9, this side speaks version 2: ...
    """
    n = frame_length(bytes(data[:4]))
    if len(data) != LENGTH.size + n:
        raise ProtocolError(f"length prefix says {n} bytes, the frame has "
                            f"{len(data) - LENGTH.size}")
    ftype, version, reserved, ftick = HEADER.unpack_from(data, LENGTH.size)
    if version != VERSION:
        raise ProtocolError(f"protocol version {version}, this side speaks version "
                            f"{VERSION}: run the same gonioflow on both sides", E_VERSION)
    if ftype not in PAYLOADS:
        raise ProtocolError(f"unknown frame type {ftype}")
    name = TYPE_NAMES[ftype]
    want = (expect,) if isinstance(expect, int) else expect
    if want is not None and ftype not in want and ftype != ERROR:
        raise ProtocolError(f"got {name}, expected "
                            + " or ".join(TYPE_NAMES[w] for w in want), E_SEQUENCE)
    if reserved != 0:
        raise ProtocolError(f"{name}: reserved header field is {reserved}, must be 0")
    payload = bytes(data[LENGTH.size + HEADER.size:])
    if ftype == HELLO:
        return _unpack_hello(payload, ftick, version, tick)
    layout = PAYLOADS[ftype]
    if len(payload) != layout.size:
        raise ProtocolError(f"{name} payload of {len(payload)} bytes, must be {layout.size}")
    if ftype == ERROR:
        code, raw = layout.unpack(payload)
        return Frame(ERROR, ftick, code=code,
                     reason=raw.rstrip(b"\0").decode("utf-8", "replace"))
    if tick is not None and ftick != tick:
        raise ProtocolError(f"{name} for tick {ftick}, expected tick {tick}", E_TICK)
    values = layout.unpack(payload)
    floats = [v for v in values if isinstance(v, float)]
    if not all(math.isfinite(v) for v in floats):
        raise ProtocolError(f"{name} has a non-finite number")
    if ftype == HELLO_OK:
        return Frame(HELLO_OK, ftick, substeps=values[0], time_s=values[2],
                     q=tuple(values[3:6]), dq=tuple(values[6:9]))
    if ftype == TORQUE:
        return Frame(TORQUE, ftick, tau=tuple(values[:3]), dt_s=values[3])
    if ftype == STATE:
        return Frame(STATE, ftick, time_s=values[0], q=tuple(values[1:4]),
                     dq=tuple(values[4:7]))
    return Frame(BYE, ftick)


def _unpack_hello(payload: bytes, ftick: int, version: int, tick: int | None) -> Frame:
    """A HELLO's payload: the common part, then its device's parameters; checked."""
    if len(payload) < HELLO_COMMON.size:
        raise ProtocolError(f"HELLO payload of {len(payload)} bytes, must be at least "
                            f"{HELLO_COMMON.size}")
    device = payload[0]
    if device not in DEVICE_PARAMS:
        raise ProtocolError(f"HELLO: unknown device kind {device} (this server knows "
                            f"{DEVICE_NAMES})", E_MODEL)
    params = DEVICE_PARAMS[device]
    if len(payload) != HELLO_COMMON.size + params.size:
        raise ProtocolError(f"HELLO payload of {len(payload)} bytes, must be "
                            f"{HELLO_COMMON.size + params.size} for a {DEVICE_NAMES[device]}")
    if tick is not None and ftick != tick:
        raise ProtocolError(f"HELLO for tick {ftick}, expected tick {tick}", E_TICK)
    _, res8, substeps, res32, ts, *state = HELLO_COMMON.unpack_from(payload)
    values = params.unpack_from(payload, HELLO_COMMON.size)
    if res8 != 0 or res32 != 0:
        raise ProtocolError(f"HELLO: reserved fields {res8}, {res32}, must be 0")
    if not all(math.isfinite(v) for v in (ts, *state, *values)):
        raise ProtocolError("HELLO has a non-finite number")
    if device == DEVICE_FIVEBAR:
        values, reserved = values[:-1], values[-1]
        if reserved != 0:
            raise ProtocolError(f"HELLO: reserved fields {reserved}, must be 0")
    hello = Hello(DEVICE_NAMES[device], ts, substeps, tuple(state[:3]), tuple(state[3:]),
                  _params_from_flat(device, values), version, ftick)
    return Frame(HELLO, ftick, hello=check_hello(hello))
