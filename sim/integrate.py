"""Stepping the plant: a torque held constant over each controller period, fixed internal steps.

The controller samples at ``Ts`` (0.02 s by default) and its torque is held until the next
sample (a zero-order hold, as on the robot). Inside a period the plant is integrated with
``substeps`` classical fourth-order Runge-Kutta steps of ``h = Ts / substeps``.

How many: viscous friction makes the plant stiff. A friction mode decays at a rate up to
``rate = max over postures of the largest eigenvalue of M(q)^-1 kfr`` (:func:`friction_rate`;
138 1/s for Table 1's plant, 150-230 1/s for the plants of
:meth:`~gonioflow.sim.model.NukawaModel.from_subject` with the robot's foot link, but about
1,300-2,400 1/s with Table 3's foot, 4.25 % of height with the robot's 11 kg at its end). By
default (:func:`substeps_for`) ``h <= 5 ms`` and ``h * rate <= 0.75``, well inside RK4's
stability interval (2.78) and accurate on the fast modes; Table 1's plant gets 4 steps per
0.02 s period, a subject's plant 5-7 (33-64 with Table 3's foot). An
explicit ``substeps`` with ``h * rate > 2.5`` is refused as numerically unstable.

Accuracy, as the tests measure it (Table 1 plant, 4 steps per period):

- friction on, against ``scipy.integrate.solve_ivp`` (DOP853, rtol = atol = 1e-12): the leg
  dropped from supine agrees within 1.1e-7 rad over 5 s, a hanging leg swung by torques that
  change every period within 2.4e-6 rad (each jump excites the fast friction modes); at 32
  steps per period both agree within 4e-10 rad, and the error falls as ``h^4``;
- friction and torque off (a conservative triple pendulum, chaotic): total energy stays within
  1e-4 of the largest kinetic energy reached over 10 s (4.6e-5 measured, from supine), and the
  drift falls at least as ``h^4``.

Examples
--------
>>> import numpy as np
>>> from gonioflow.sim.model import NukawaModel
>>> m = NukawaModel.table1()
>>> q0 = np.radians([0.0, 0.0, 90.0])
>>> q, dq = advance(m, q0, np.zeros(3), m.gravity(q0))      # held by exactly G(q0)
>>> float(np.abs(q - q0).max()) < 1e-12
True
"""

from __future__ import annotations

import functools
import math
import threading

import numpy as np

from gonioflow.robot import ROBOT_TS_S as DEFAULT_TS_S  # the robot's period, defined once
from gonioflow.sim import kernel
from gonioflow.sim.errors import SimInputError
from gonioflow.sim.model import NukawaModel, _state, as_floats3

MAX_STEP_S = 0.005  # the longest internal step by default
STIFF_STEP = 0.75  # default bound on h * friction_rate
UNSTABLE_STEP = 2.5  # h * friction_rate beyond which an explicit substeps is refused
_GRID = np.linspace(-math.pi, math.pi, 181)  # q2, q3 every 2 degrees (M does not depend on q1)
_RATE_MARGIN = 1.05  # the grid's maximum, with room for the maximum between grid points
_Q2, _Q3 = (a.ravel() for a in np.meshgrid(_GRID, _GRID))
_COS2, _COS3, _COS23 = np.cos(_Q2), np.cos(_Q3), np.cos(_Q2 + _Q3)
_TOP = 8  # postures of largest trace whose eigenvalues bound the maximum from below


@functools.lru_cache(maxsize=4096)
def _friction_rate(model: NukawaModel) -> float:
    kfr = np.sqrt(np.asarray(model.kfr))
    if not kfr.any():
        return 0.0
    # S = K^1/2 M(q)^-1 K^1/2 on the grid (upper triangle), M from the kernel's constants (as
    # kernel.accel builds it) inverted by the adjugate; written into this thread's buffers (a
    # fresh temporary per operation costs more in page faults than the arithmetic)
    A1, A2, A3, B12, B23, B13 = model.kernel_constants[:6]
    k1, k2, k3 = (float(v) for v in kfr)
    b12, b23, b13, m11, m12, m13, m22, m23, c11, c12, c13, c33, det, s11, s22, s33, tmp = \
        _buffers()
    mul, add, sub, div = np.multiply, np.add, np.subtract, np.divide
    mul(B12, _COS2, out=b12)
    mul(B23, _COS3, out=b23)
    mul(B13, _COS23, out=b13)
    add(A3, b23, out=m23)                                     # m33 = A3
    add(m23, b13, out=m13)
    add(add(m23, A2, out=m22), b23, out=m22)
    add(add(m22, b12, out=m12), b13, out=m12)
    add(add(add(m12, A1, out=m11), b12, out=m11), b13, out=m11)
    sub(mul(m22, A3, out=c11), mul(m23, m23, out=tmp), out=c11)
    sub(mul(m13, m23, out=c12), mul(m12, A3, out=tmp), out=c12)
    sub(mul(m12, m23, out=c13), mul(m13, m22, out=tmp), out=c13)
    sub(mul(m11, m22, out=c33), mul(m12, m12, out=tmp), out=c33)
    add(add(mul(m11, c11, out=det), mul(m12, c12, out=tmp), out=det), mul(m13, c13, out=tmp),
        out=det)
    div(mul(k1 * k1, c11, out=s11), det, out=s11)
    div(mul(k2 * k2, sub(mul(m11, A3, out=s22), mul(m13, m13, out=tmp), out=s22), out=s22), det,
        out=s22)
    div(mul(k3 * k3, c33, out=s33), det, out=s33)

    def eigenvalues(at=slice(None)):  # the largest eigenvalue of S at the postures ``at``
        m_11, m_12, m_13, m_23, d = (v[at] for v in (m11, m12, m13, m23, det))
        return _largest_eigenvalue_sym3(s11[at], s22[at], s33[at], k1 * k2 * c12[at] / d,
                                        k1 * k3 * c13[at] / d,
                                        k2 * k3 * (m_12 * m_13 - m_11 * m_23) / d)

    if not ((m11 > 0).all() and (c33 > 0).all() and (det > 0).all()):
        return float(eigenvalues().max()) * _RATE_MARGIN  # M(q) not positive definite somewhere
    # M positive definite, S semi-definite: its largest eigenvalue is at most its trace. The
    # largest eigenvalue at the postures of largest trace bounds the maximum from below, so only
    # the postures whose trace reaches it can hold the maximum (a few per cent of the grid); the
    # eigenvalues there are the whole grid's, element for element (the same operations).
    trace = add(add(s11, s22, out=tmp), s33, out=tmp)
    low = float(eigenvalues(np.argpartition(trace, -_TOP)[-_TOP:]).max())
    return float(eigenvalues(np.flatnonzero(trace >= low - 1e-9 * abs(low))).max()) * _RATE_MARGIN


_WORKSPACE = threading.local()


def _buffers() -> np.ndarray:
    """The calling thread's 17 arrays of one value per grid posture (:func:`_friction_rate`)."""
    buffers = getattr(_WORKSPACE, "buffers", None)
    if buffers is None:
        buffers = _WORKSPACE.buffers = np.empty((17, _COS2.size))
    return buffers


def _largest_eigenvalue_sym3(a, b, c, x, y, z) -> np.ndarray:
    """The largest eigenvalue of symmetric 3x3 matrices ``[[a, x, y], [x, b, z], [y, z, c]]``.

    The trigonometric closed form: :func:`numpy.linalg.eigvalsh`'s last value to rounding
    (the tests compare them), and much faster on many small matrices.
    """
    q = (a + b + c) / 3.0
    p1 = x * x + y * y + z * z
    p2 = (a - q) ** 2 + (b - q) ** 2 + (c - q) ** 2 + 2.0 * p1
    p = np.sqrt(p2 / 6.0)
    safe = np.where(p > 0, p, 1.0)
    ba, bb, bc = (a - q) / safe, (b - q) / safe, (c - q) / safe
    bx, by, bz = x / safe, y / safe, z / safe
    r = 0.5 * (ba * (bb * bc - bz * bz) - bx * (bx * bc - bz * by) + by * (bx * bz - bb * by))
    phi = np.arccos(np.clip(r, -1.0, 1.0)) / 3.0
    return np.where(p > 0, q + 2.0 * p * np.cos(phi), q)


def friction_rate(model: NukawaModel) -> float:
    """The fastest decay rate viscous friction gives the plant, 1/s (over all postures).

    The largest eigenvalue of ``M(q)^-1 diag(kfr)`` over ``q2, q3`` on a 2-degree grid, plus 5 %.

    Examples
    --------
    >>> from gonioflow.sim.model import NukawaModel
    >>> round(friction_rate(NukawaModel.table1()))
    146
    """
    return _friction_rate(model)


def substeps_for(model: NukawaModel, ts_s: float = DEFAULT_TS_S) -> int:
    """Runge-Kutta steps per period: ``h <= 5 ms`` and ``h * friction_rate(model) <= 0.75``.

    Examples
    --------
    >>> from gonioflow.sim.model import NukawaModel
    >>> substeps_for(NukawaModel.table1()), substeps_for(NukawaModel.table1(), 0.002)
    (4, 1)
    """
    ts, _ = check_period(ts_s, 1)
    return max(1, math.ceil(ts / MAX_STEP_S - 1e-9),
               math.ceil(ts * friction_rate(model) / STIFF_STEP - 1e-9))


def resolve_substeps(model: NukawaModel, ts_s: float, substeps: int | None) -> int:
    """``substeps``, or :func:`substeps_for` if None; refused if numerically unstable.

    Examples
    --------
    >>> from gonioflow.sim.model import NukawaModel
    >>> resolve_substeps(NukawaModel.table1(), 0.02, 1)
    Traceback (most recent call last):
    ...
    gonioflow.sim.errors.SimInputError: 1 Runge-Kutta steps per 0.02 s period ... at least 2 ...
    """
    if substeps is None:
        return substeps_for(model, ts_s)
    ts, n = check_period(ts_s, substeps)
    z = ts / n * friction_rate(model)
    if z > UNSTABLE_STEP:
        need = math.ceil(ts * friction_rate(model) / UNSTABLE_STEP - 1e-9)
        raise SimInputError(f"{n} Runge-Kutta steps per {ts:g} s period are numerically "
                            f"unstable for this plant (h * friction rate = {z:.2g} > "
                            f"{UNSTABLE_STEP:g}); use at least {need} (default "
                            f"{substeps_for(model, ts)})")
    return n


def check_period(ts_s: float, substeps: int) -> tuple[float, int]:
    """``(ts_s, substeps)`` validated: a finite period > 0 s and a whole number of steps >= 1.

    Examples
    --------
    >>> check_period(0.02, 4)
    (0.02, 4)
    >>> check_period(0.02, 0)
    Traceback (most recent call last):
    ...
    gonioflow.sim.errors.SimInputError: substeps must be a whole number >= 1, got 0
    """
    try:
        ts = float(ts_s)
    except (TypeError, ValueError):
        raise SimInputError(f"the period must be a number of seconds, got {ts_s!r}") from None
    if not (math.isfinite(ts) and ts > 0):
        raise SimInputError(f"the period must be finite and > 0 s, got {ts:g}")
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise SimInputError(f"substeps must be a whole number >= 1, got {substeps!r}")
    return ts, int(substeps)


def advance(model: NukawaModel, q, dq, tau, *, dt_s: float = DEFAULT_TS_S,
            substeps: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The plant's state after ``dt_s`` under the torque ``tau`` held constant.

    Parameters
    ----------
    model : NukawaModel
        The plant.
    q, dq : array-like (3,)
        Joint angles (rad) and velocities (rad/s) at the start.
    tau : array-like (3,)
        Motor torques (N m), applied as given for the whole interval.
    dt_s : float
        Length of the interval (the controller period), s.
    substeps : int, optional
        Runge-Kutta steps inside the interval; default :func:`substeps_for` the plant.

    Returns
    -------
    (q, dq) : two ndarrays (3,)

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.sim.model import NukawaModel
    >>> q, dq = advance(NukawaModel.table1(), np.radians([0.0, 0.0, 90.0]), np.zeros(3),
    ...                 np.zeros(3))
    >>> bool(dq[0] < 0)           # unheld, the hip starts to fall
    True
    """
    dt, _ = check_period(dt_s, 1)
    n = resolve_substeps(model, dt, substeps)
    s = kernel.advance(model.kernel_constants, *as_floats3(q, "q"), *as_floats3(dq, "dq"),
                       *as_floats3(tau, "tau"), dt / n, n)
    return np.array(s[:3]), np.array(s[3:])


def run_open_loop(model: NukawaModel, q0, dq0, torques, *, ts_s: float = DEFAULT_TS_S,
                  substeps: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """States under a sequence of torques, each held for one period.

    Parameters
    ----------
    model : NukawaModel
        The plant.
    q0, dq0 : array-like (3,)
        Initial joint angles (rad) and velocities (rad/s).
    torques : array-like (N, 3)
        Row ``k`` is applied over ``[k Ts, (k+1) Ts)``, N m.
    ts_s, substeps : float, int
        Period, and Runge-Kutta steps per period (default :func:`substeps_for` the plant).

    Returns
    -------
    (q, dq) : two ndarrays (N + 1, 3)
        The states at ``t = 0, Ts, ..., N Ts``.

    Examples
    --------
    >>> import numpy as np
    >>> from gonioflow.sim.model import NukawaModel
    >>> m = NukawaModel.table1()
    >>> q, dq = run_open_loop(m, np.radians([-90.0, 0.0, 0.0]), np.zeros(3), np.zeros((50, 3)))
    >>> q.shape, bool(np.abs(q - q[0]).max() < 1e-12)   # hanging straight down: at rest
    ((51, 3), True)
    """
    ts, _ = check_period(ts_s, 1)
    n = resolve_substeps(model, ts, substeps)
    q0 = as_floats3(q0, "q0")
    dq0 = as_floats3(dq0, "dq0")
    torques = _state(torques, "torques")
    if torques.ndim != 2:
        raise SimInputError(f"torques must have shape (N, 3), got {torques.shape}")
    k = model.kernel_constants
    h = ts / n
    s = (*q0, *dq0)
    out = [s]
    append = out.append
    adv = kernel.advance
    for t1, t2, t3 in torques.tolist():
        s = adv(k, *s, t1, t2, t3, h, n)
        append(s)
    arr = np.array(out)
    return arr[:, :3], arr[:, 3:]
