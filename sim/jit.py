"""The compiled kernels: plant step, control law, replay loop (one case or many) and model API.

numba (``@njit(cache=True)``) compiles the functions of :mod:`gonioflow.sim.kernel`, the one
source of the arithmetic (the plant's accelerations and its Runge-Kutta step, the
computed-torque terms, the control law of :func:`gonioflow.sim.controller.control_law`, the
model's equations of :class:`~gonioflow.sim.model.NukawaModel`), to machine code: the same
functions, not copies (:func:`accel`, :func:`advance`, :func:`ctc` and :func:`control` are
``kernel``'s, compiled), so the compiled results are the pure-Python ones bit for bit (the same
operations in the same order, the same C library ``cos`` and ``sin``, no floating-point
contraction; the tests run both and compare them). This module adds what only compiled code
does: the replay loop of :mod:`gonioflow.replay.loop` (one case, :func:`run_case`, or many,
:func:`run_many`) with its clock, and the model's loops over states (one state,
``*_one``, or a batch) with their finiteness checks. The model's functions agree with the
numpy transcription of the paper to rounding (numpy's own ``cos``) and with
:func:`numpy.linalg.solve` (forward dynamics: :func:`gonioflow.sim.kernel.solve3`).

numba's cache is invalidated when the source file of a function changes, not when a function
it calls in another file does (this module's loops call ``kernel``'s code); so this module
records the digest of ``kernel.py`` it was written against (:data:`KERNEL_SHA256`, checked by
the tests). If ``kernel.py`` differs, this module's own functions are compiled without a cache
(a warning says so) until the digest is updated, which invalidates their cache.

Compilation: about 6 s the first time for every entry point on the 2-core machine (10-15 s
when other work loads it; ``python bench/speed.py`` measures it), written to ``__pycache__`` next
to the source files (or to ``NUMBA_CACHE_DIR``); later processes load it in about 0.7 s (numba's
own start-up, once per process). If no cache directory is writable the functions are compiled
in every process, without a cache. This module is imported lazily, by the calls that need it,
so that commands that never step a plant do not load numba.

Examples
--------
>>> import numpy as np
>>> from gonioflow.sim import kernel
>>> from gonioflow.sim.model import NukawaModel
>>> k = NukawaModel.table1().kernel_constants
>>> s = (0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
>>> advance(np.array(k), *s, 1.0, 2.0, 3.0, 0.005, 4) == kernel.advance(k, *s, 1.0, 2.0, 3.0,
...                                                                     0.005, 4)
True
"""

from __future__ import annotations

import hashlib
import math
import time
import warnings
from pathlib import Path

import numpy as np
from numba import njit, typeof, types
from numba.extending import intrinsic, register_jitable
from numba.np.unsafe.ndarray import to_fixed_tuple

from gonioflow.sim import kernel

__all__ = ["BAD_STATE", "BAD_TORQUE", "DONE", "KERNEL_SHA256", "M_CODES", "ROM", "SATURATION",
           "TRACKING", "VECTOR", "accel", "advance", "control", "coriolis", "coriolis_one",
           "ctc", "forward_dynamics", "forward_one", "gravity", "gravity_one", "kernel_digest",
           "mass_matrix", "mass_one", "one_state", "plan_vector", "run_case", "run_many",
           "terms_one"]

#: SHA-256 of the ``kernel.py`` this module's compiled code was last checked against.
KERNEL_SHA256 = "bea5cff37f97d235a7448a043341750d146011eadca753187b0edd16315c9ec1"


def kernel_digest() -> str:
    """SHA-256 of :mod:`gonioflow.sim.kernel`'s source (line ends as ``\\n``), or ``""``.

    Examples
    --------
    >>> kernel_digest() == KERNEL_SHA256      # else this module compiles without a cache
    True
    """
    try:
        return hashlib.sha256(Path(kernel.__file__).read_bytes().replace(b"\r\n", b"\n")
                              ).hexdigest()
    except OSError:
        return ""


_KERNEL_AS_CHECKED = kernel_digest() == KERNEL_SHA256
if not _KERNEL_AS_CHECKED:
    warnings.warn("gonioflow.sim.kernel differs from the source gonioflow.sim.jit was checked "
                  "against: its loops are compiled without numba's cache (set jit.KERNEL_SHA256 "
                  f"to {kernel_digest()!r})", RuntimeWarning, stacklevel=1)


def _jit(fn):
    """``njit(cache=True)``, or without a cache where no cache directory is writable.

    This module's own functions are cached only if ``kernel.py`` is the checked one.
    """
    try:
        return njit(cache=fn.__module__ == kernel.__name__ or _KERNEL_AS_CHECKED)(fn)
    except RuntimeError:  # numba: "cannot cache function ...: no locator available"
        return njit(fn)


# the kernel's functions, callable from compiled code (each other's calls included) ...
for _fn in (kernel.accel, kernel.advance, kernel.ctc, kernel.saturate, kernel.control,
            kernel.model_mass, kernel.model_coriolis, kernel.model_gravity, kernel.solve3,
            kernel.model_forward_dynamics):
    register_jitable(_fn)
# ... and, compiled, from Python
accel = _jit(kernel.accel)
advance = _jit(kernel.advance)
ctc = _jit(kernel.ctc)
control = _jit(kernel.control)


# ------------------------------------------------------------------ clock (time.perf_counter)

_CLOCK_ID = time.CLOCK_MONOTONIC  # time.perf_counter's clock on Linux
_clock_gettime = types.ExternalFunction("clock_gettime", types.intc(types.intc, types.voidptr))


@intrinsic
def _address(typingctx, arr):
    """The data pointer of an array, as ``void *`` (for the C call)."""
    sig = types.voidptr(arr)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        return builder.bitcast(ary.data, context.get_value_type(types.voidptr))

    return sig, codegen


@_jit
def _now(buf):
    """Seconds on the monotonic clock (``buf``: two int64, a ``struct timespec``)."""
    _clock_gettime(_CLOCK_ID, _address(buf))
    return buf[0] + buf[1] * 1e-9


# ------------------------------------------------------------------ the control law's plan

M_CODES = kernel.M_CODES  # ``m_term`` as the compiled law's ``m_code``


def plan_vector(plan) -> tuple[np.ndarray, int, bool, bool]:
    """A :class:`~gonioflow.sim.controller.ControllerPlan` for the compiled law.

    ``(p, m_code, use_v, use_g)``: ``p`` the 24 floats ``k (12), kp, kd, limits, kf (3 each)``.

    Examples
    --------
    >>> from gonioflow.sim import ComputedTorqueController, NukawaModel
    >>> p, m, v, g = plan_vector(ComputedTorqueController(NukawaModel.table1()).plan)
    >>> p.shape, m, v, g
    ((24,), 1, True, True)
    """
    k, m_term, use_v, use_g, kp, kd, lim, kf = plan
    return (np.array((*k, *kp, *kd, *lim, *kf), dtype=np.float64), M_CODES[m_term],
            bool(use_v), bool(use_g))


# ------------------------------------------------------------------ the replay loop

#: why :func:`run_case` ended: the reference's end, a supervisor stop, or a refusal
DONE, ROM, TRACKING, SATURATION, BAD_STATE, BAD_TORQUE = 0, 1, 2, 3, 4, 5


@_jit
def _finite(a, b, c):
    return math.isfinite(a) and math.isfinite(b) and math.isfinite(c)


@_jit
def run_case(kplant, h, nsub, p, m_code, use_v, use_g, qd, vd, ad, supervise, refuse,
             rom, tol, sat_ts, sat_limit, states, taus, sats, demands, compute, clock,
             start=None):
    """The replay loop of one case; fills the output rows; returns ``(tick, why, joint, n)``.

    ``kplant`` the plant's twelve constants, ``h``, ``nsub`` its Runge-Kutta step and count per
    period; ``p, m_code, use_v, use_g`` the law (:func:`plan_vector`); ``qd, vd, ad`` the
    reference ``(N, 3)``; the plant starts at ``qd[0]`` at rest, or at the six floats
    ``start`` (``(*q, *dq)``) if given. With ``supervise`` the
    supervisor's three checks run as :class:`gonioflow.replay.supervisor.Supervisor` makes
    them (``rom`` the range of motion widened by the margin, ``(3, 2)``, or ``(0, 2)`` for
    none; ``tol`` the path tolerance, rad; a saturated tick counts ``sat_ts`` s, a stop when
    over ``sat_limit``) and the case stops at the first. With ``refuse`` a state or a torque
    that is not finite ends the loop (``BAD_STATE``, ``BAD_TORQUE``) at its tick, where the
    float loop would refuse it. ``why`` is one of ``DONE, ROM, TRACKING, SATURATION,
    BAD_STATE, BAD_TORQUE``; ``joint`` and ``n`` (saturated ticks) say more of a stop.
    """
    n = qd.shape[0]
    if start is None:
        s0, s1, s2 = qd[0, 0], qd[0, 1], qd[0, 2]
        s3 = s4 = s5 = 0.0
    else:
        s0, s1, s2, s3, s4, s5 = start[0], start[1], start[2], start[3], start[4], start[5]
    c1 = c2 = c3 = 0
    has_rom = rom.shape[0] == 3
    # tuples: the kernel unpacks them with no length check (an array's costs 1-2 % here)
    kt, pt = to_fixed_tuple(kplant, 12), to_fixed_tuple(p, 24)
    for k in range(n):
        states[k, 0] = s0
        states[k, 1] = s1
        states[k, 2] = s2
        states[k, 3] = s3
        states[k, 4] = s4
        states[k, 5] = s5
        why = DONE
        joint = -1
        if supervise:
            if has_rom:
                for j in range(3):
                    v = states[k, j]
                    if v < rom[j, 0] or v > rom[j, 1]:
                        why = ROM
                        joint = j
                        break
            if why == DONE:
                worst = -1.0
                for j in range(3):
                    e = abs(qd[k, j] - states[k, j])
                    if e > worst:
                        worst = e
                        joint = j
                if worst > tol:
                    why = TRACKING
                else:
                    joint = -1
        if refuse and not (_finite(s0, s1, s2) and _finite(s3, s4, s5)):
            return k, BAD_STATE, joint, 0
        began = _now(clock)
        t1, t2, t3, f1, f2, f3, w1, w2, w3 = control(
            pt, m_code, use_v, use_g, s0, s1, s2, s3, s4, s5, qd[k, 0], qd[k, 1], qd[k, 2],
            vd[k, 0], vd[k, 1], vd[k, 2], ad[k, 0], ad[k, 1], ad[k, 2])
        compute[k] = _now(clock) - began
        taus[k, 0] = t1
        taus[k, 1] = t2
        taus[k, 2] = t3
        sats[k, 0] = f1
        sats[k, 1] = f2
        sats[k, 2] = f3
        demands[k, 0] = w1
        demands[k, 1] = w2
        demands[k, 2] = w3
        if why != DONE:
            return k, why, joint, 0
        if supervise:
            if not (f1 or f2 or f3):
                c1 = c2 = c3 = 0
            else:
                c1 = c1 + 1 if f1 else 0
                c2 = c2 + 1 if f2 else 0
                c3 = c3 + 1 if f3 else 0
                best = -1.0
                for j, c in enumerate((c1, c2, c3)):
                    held = c * sat_ts
                    if held > sat_limit and held > best:
                        best = held
                        joint = j
                if joint >= 0:
                    return k, SATURATION, joint, (c1, c2, c3)[joint]
        if k == n - 1:
            return k, DONE, -1, 0
        if refuse and not _finite(t1, t2, t3):
            return k, BAD_TORQUE, -1, 0
        s0, s1, s2, s3, s4, s5 = advance(kt, s0, s1, s2, s3, s4, s5, t1, t2, t3, h, nsub)
    return n - 1, DONE, -1, 0


@_jit
def run_many(kplants, hs, nsubs, ps, m_code, use_v, use_g, qd, vd, ad, rom, tol, sat_ts,
             sat_limit, states, taus, sats, demands, compute, ends):
    """:func:`run_case` supervised for each case ``i`` (row ``i`` of every array).

    ``ends`` ``(cases, 4)`` gets each case's ``(tick, why, joint, n)``.
    """
    clock = np.zeros(2, dtype=np.int64)
    for i in range(kplants.shape[0]):
        k, why, joint, cnt = run_case(
            kplants[i], hs[i], nsubs[i], ps[i], m_code, use_v, use_g, qd, vd, ad, True, False,
            rom, tol, sat_ts, sat_limit, states[i], taus[i], sats[i], demands[i], compute[i],
            clock)
        ends[i, 0] = k
        ends[i, 1] = why
        ends[i, 2] = joint
        ends[i, 3] = cnt


# ------------------------------------------------------------------ the model (equations 3-19)

#: The one-state functions' type of a joint vector: any float64 array ``(3,)``, whatever its
#: strides, alignment or writability (``*_one`` only read it), so that :func:`one_state`'s
#: machine code takes every float64 ``(3,)`` ndarray as it is.
VECTOR = types.Array(types.float64, 1, "A", readonly=True, aligned=False)


@_jit
def _put_mass(out, m):
    out[0, 0], out[0, 1], out[0, 2] = m[0], m[1], m[2]
    out[1, 0], out[1, 1], out[1, 2] = m[3], m[4], m[5]
    out[2, 0], out[2, 1], out[2, 2] = m[6], m[7], m[8]


@_jit
def _put3(out, v):
    out[0], out[1], out[2] = v[0], v[1], v[2]


# one state: the joint vectors (3,) as they are (VECTOR: any strides)

@_jit
def mass_one(par, q, out):
    """``M(q)`` of one state ``q`` ``(3,)`` into ``out`` ``(3, 3)``; False if ``q`` is not finite.

    ``par`` the model's ``(L1, L2, L3, m1, m2, m3, g, kfr1, kfr2, kfr3)``
    (:func:`gonioflow.sim.kernel.model_parameters`). Nothing is written if False.
    """
    q1, q2, q3 = q[0], q[1], q[2]
    if not _finite(q1, q2, q3):
        return False
    _put_mass(out, kernel.model_mass(par, q2, q3))
    return True


@_jit
def coriolis_one(par, q, dq, out):
    """``V(q, qd)`` of one state into ``out`` ``(3,)``; False if ``q`` or ``dq`` is not finite."""
    q1, q2, q3, d1, d2, d3 = q[0], q[1], q[2], dq[0], dq[1], dq[2]
    if not (_finite(q1, q2, q3) and _finite(d1, d2, d3)):
        return False
    _put3(out, kernel.model_coriolis(par, q2, q3, d1, d2, d3))
    return True


@_jit
def gravity_one(par, q, out):
    """``G(q)`` of one state into ``out`` ``(3,)``; False if ``q`` is not finite."""
    q1, q2, q3 = q[0], q[1], q[2]
    if not _finite(q1, q2, q3):
        return False
    _put3(out, kernel.model_gravity(par, q1, q2, q3))
    return True


@_jit
def terms_one(par, q, dq, m_out, v_out, g_out):
    """``M(q), V(q, qd), G(q)`` of one state into ``m_out, v_out, g_out``; False if not finite."""
    q1, q2, q3, d1, d2, d3 = q[0], q[1], q[2], dq[0], dq[1], dq[2]
    if not (_finite(q1, q2, q3) and _finite(d1, d2, d3)):
        return False
    _put_mass(m_out, kernel.model_mass(par, q2, q3))
    _put3(v_out, kernel.model_coriolis(par, q2, q3, d1, d2, d3))
    _put3(g_out, kernel.model_gravity(par, q1, q2, q3))
    return True


@_jit
def forward_one(par, q, dq, tau, out):
    """Forward dynamics of one state into ``out`` ``(3,)``; False if an input is not finite."""
    q1, q2, q3, d1, d2, d3 = q[0], q[1], q[2], dq[0], dq[1], dq[2]
    t1, t2, t3 = tau[0], tau[1], tau[2]
    if not (_finite(q1, q2, q3) and _finite(d1, d2, d3) and _finite(t1, t2, t3)):
        return False
    _put3(out, kernel.model_forward_dynamics(par, q1, q2, q3, d1, d2, d3, t1, t2, t3))
    return True


# a batch: rows (N, 3), C-contiguous; False at the first row that is not finite (the rows
# before it written). Each row indexed in place (a call of the one-state function per row,
# on row views, takes about 1.7 times as long).

@_jit
def mass_matrix(par, q, out):
    """``M(q)`` of each row of ``q`` ``(N, 3)`` into ``out`` ``(N, 3, 3)``; False if not finite."""
    for i in range(q.shape[0]):
        q1, q2, q3 = q[i, 0], q[i, 1], q[i, 2]
        if not _finite(q1, q2, q3):
            return False
        _put_mass(out[i], kernel.model_mass(par, q2, q3))
    return True


@_jit
def coriolis(par, q, dq, out):
    """``V(q, qd)`` of each row into ``out`` ``(N, 3)``; False if not finite."""
    for i in range(q.shape[0]):
        q1, q2, q3, d1, d2, d3 = q[i, 0], q[i, 1], q[i, 2], dq[i, 0], dq[i, 1], dq[i, 2]
        if not (_finite(q1, q2, q3) and _finite(d1, d2, d3)):
            return False
        _put3(out[i], kernel.model_coriolis(par, q2, q3, d1, d2, d3))
    return True


@_jit
def gravity(par, q, out):
    """``G(q)`` of each row into ``out`` ``(N, 3)``; False if not finite."""
    for i in range(q.shape[0]):
        q1, q2, q3 = q[i, 0], q[i, 1], q[i, 2]
        if not _finite(q1, q2, q3):
            return False
        _put3(out[i], kernel.model_gravity(par, q1, q2, q3))
    return True


@_jit
def forward_dynamics(par, q, dq, tau, out):
    """``M^-1 (tau - kfr qd - V - G)`` of each row into ``out`` ``(N, 3)``; False if not finite.

    The 3x3 system is solved by Gaussian elimination with partial pivoting (as LAPACK's
    ``gesv`` behind :func:`numpy.linalg.solve`): :func:`gonioflow.sim.kernel.solve3`.
    """
    for i in range(q.shape[0]):
        q1, q2, q3, d1, d2, d3 = q[i, 0], q[i, 1], q[i, 2], dq[i, 0], dq[i, 1], dq[i, 2]
        t1, t2, t3 = tau[i, 0], tau[i, 1], tau[i, 2]
        if not (_finite(q1, q2, q3) and _finite(d1, d2, d3) and _finite(t1, t2, t3)):
            return False
        _put3(out[i], kernel.model_forward_dynamics(par, q1, q2, q3, d1, d2, d3, t1, t2, t3))
    return True


def one_state(par: np.ndarray) -> tuple:
    """The machine code of ``(mass_one, coriolis_one, gravity_one, terms_one, forward_one)``.

    For ``par``'s type (a model's parameter array), joint vectors of type :data:`VECTOR` and
    fresh outputs (``numpy.empty``, float64, C-contiguous): called directly, without numba's
    dispatcher, which types every argument of every call to choose the compiled version (about
    150 ns of a one-state call). The caller passes exactly these types: ndarrays of dtype
    float64 and shape ``(3,)`` as the joint vectors (any other object there is undefined
    behaviour). If this numba does not give the machine code, the dispatchers themselves.

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.sim.model import NukawaModel
    >>> m = NukawaModel.table1()
    >>> mass, _, gravity, _, _ = one_state(m._p)
    >>> out = np.empty(3)
    >>> gravity(m._p, np.radians([0.0, 0.0, 90.0]), out), np.round(out, 3).tolist()
    (True, [371.724, 117.1, 0.0])
    >>> gravity(m._p, np.array([0.0, np.nan, 0.0]), out)
    False
    """
    p, mat, vec = typeof(par), types.float64[:, ::1], types.float64[::1]
    return tuple(_machine_code(fn, sig) for fn, sig in (
        (mass_one, (p, VECTOR, mat)), (coriolis_one, (p, VECTOR, VECTOR, vec)),
        (gravity_one, (p, VECTOR, vec)), (terms_one, (p, VECTOR, VECTOR, mat, vec, vec)),
        (forward_one, (p, VECTOR, VECTOR, VECTOR, vec))))


def _machine_code(fn, sig: tuple):
    """``fn`` compiled (or loaded from the cache) for ``sig``, and its machine code's entry."""
    fn.compile(sig)
    try:
        return fn.get_overload(sig)
    except (AttributeError, KeyError, TypeError):
        return fn
