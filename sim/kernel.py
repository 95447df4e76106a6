"""The plant and controller arithmetic on plain floats (3x3 algebra is faster without numpy).

The same equations as :class:`gonioflow.sim.model.NukawaModel` (which transcribes the paper's
equations 3-19 literally, on numpy arrays), regrouped by hand. With
``A1 = (m1+m2+m3) L1^2, A2 = (m2+m3) L2^2, A3 = m3 L3^2, B12 = (m2+m3) L1 L2, B23 = m3 L2 L3,
B13 = m3 L1 L3`` and ``b12 = B12 cos q2, b23 = B23 cos q3, b13 = B13 cos(q2+q3)``::

    M33 = A3            M23 = A3 + b23          M13 = A3 + b23 + b13
    M22 = A2 + A3 + 2 b23                       M12 = A2 + A3 + b12 + 2 b23 + b13
    M11 = A1 + A2 + A3 + 2 b12 + 2 b23 + 2 b13

    V3 = B13 sin(q2+q3) w1^2 + B23 sin q3 w2^2          (w1 = q1p, w2 = q1p+q2p,
    V2 = V3 + B12 sin q2 w1^2 - B23 sin q3 w3^2          w3 = q1p+q2p+q3p)
    V1 = V2 - B12 sin q2 w2^2 - B13 sin(q2+q3) w3^2

    G3 = g m3 L3 cos(q1+q2+q3),   G2 = G3 + g (m2+m3) L2 cos(q1+q2),
    G1 = G2 + g (m1+m2+m3) L1 cos q1

The tests check these against the model's transcription and against the Lagrangian formulation.
``M`` is symmetric positive definite, so ``M a = r`` is solved by an ``L D L^T`` factorization.

Besides the plant (:func:`accel`, :func:`advance`) and the computed-torque terms (:func:`ctc`),
the module holds the control law (:func:`control`) and the model's equations as printed
(:func:`model_mass`, :func:`model_coriolis`, :func:`model_gravity`,
:func:`model_forward_dynamics`: :class:`~gonioflow.sim.model.NukawaModel`'s arithmetic).

One source: every function here is plain Python on floats, and it is also what
:mod:`gonioflow.sim.jit` compiles (numba), so the pure-Python and compiled paths run the same
operations in the same order; the compiled code calls the same C library ``cos`` and ``sin``
with no floating-point contraction, and the tests run both and compare them bit for bit.
Squares are written as products (``x * x``): numba compiles ``x ** 2`` as one, Python as a
call of ``pow``. The module imports no numba.

Examples
--------
>>> k = constants((0.4607, 0.4755, 0.3278), (31.2674, 12.9923, 12.1371), 9.8, (40, 40, 40))
>>> t = ctc(k, 0.0, 0.0, 1.5707963267948966, 0, 0, 0, 0, 0, 0, False, False, True)
>>> [round(v, 3) + 0.0 for v in t]
[371.724, 117.1, 0.0]
>>> [abs(a) < 1e-12 for a in accel(k, 0.0, 0.0, 1.5707963267948966, 0, 0, 0, *t)]
[True, True, True]
"""

from __future__ import annotations

import math
import types
from math import copysign, cos, sin

__all__ = ["M_CODES", "M_FF", "M_NONE", "M_U", "accel", "advance", "build", "constants",
           "control", "ctc", "model_coriolis", "model_forward_dynamics", "model_gravity",
           "model_mass", "model_parameters", "saturate", "solve3"]


def constants(lengths, masses, g, kfr) -> tuple:
    """The grouped constants ``(A1, A2, A3, B12, B23, B13, G1, G2, G3, k1, k2, k3)``.

    From the link lengths (m), point masses (kg), gravity (m/s^2) and viscous friction
    (N m s/rad); a :class:`~gonioflow.sim.model.NukawaModel` keeps its own as
    :attr:`~gonioflow.sim.model.NukawaModel.kernel_constants`.

    Examples
    --------
    >>> k = constants((1.0, 1.0, 1.0), (3.0, 2.0, 1.0), 10.0, (0, 0, 0))
    >>> k[:6], k[6:9]
    ((6.0, 3.0, 1.0, 3.0, 1.0, 1.0), (60.0, 30.0, 10.0))
    """
    L1, L2, L3 = (float(v) for v in lengths)
    m1, m2, m3 = (float(v) for v in masses)
    return ((m1 + m2 + m3) * L1 * L1, (m2 + m3) * L2 * L2, m3 * L3 * L3,
            (m2 + m3) * L1 * L2, m3 * L2 * L3, m3 * L1 * L3,
            g * (m1 + m2 + m3) * L1, g * (m2 + m3) * L2, g * m3 * L3,
            float(kfr[0]), float(kfr[1]), float(kfr[2]))


# ------------------------------------------------------------------ the plant

def accel(k, q1: float, q2: float, q3: float, d1: float, d2: float, d3: float, t1: float,
          t2: float, t3: float) -> tuple[float, float, float]:
    """Plant accelerations under torques ``t`` (viscous friction included), rad/s^2.

    ``k`` the constants of :func:`constants`; ``q`` angles (rad), ``d`` velocities
    (rad/s), ``t`` torques (N m).

    Examples
    --------
    >>> k = constants((0.4607, 0.4755, 0.3278), (31.2674, 12.9923, 12.1371), 9.8,
    ...               (40, 40, 40))
    >>> a1, a2, a3 = accel(k, 0.0, 0.0, 1.5707963267948966, 0, 0, 0, 0, 0, 0)
    >>> a1 < 0                                 # unheld, the horizontal leg falls
    True
    """
    A1, A2, A3, B12, B23, B13, G1, G2, G3, k1, k2, k3 = k
    q23 = q2 + q3
    q12 = q1 + q2
    b12 = B12 * cos(q2)
    b23 = B23 * cos(q3)
    b13 = B13 * cos(q23)
    p12 = B12 * sin(q2)
    p23 = B23 * sin(q3)
    p13 = B13 * sin(q23)
    m23 = A3 + b23
    m13 = m23 + b13
    m22 = m23 + A2 + b23
    m12 = m22 + b12 + b13
    m11 = m12 + A1 + b12 + b13
    w2 = d1 + d2
    w3 = w2 + d3
    ww1 = d1 * d1
    ww2 = w2 * w2
    ww3 = w3 * w3
    g3 = G3 * cos(q12 + q3)
    g2 = g3 + G2 * cos(q12)
    v3 = p13 * ww1 + p23 * ww2
    v2 = v3 + p12 * ww1 - p23 * ww3
    r3 = t3 - v3 - g3 - k3 * d3
    r2 = t2 - v2 - g2 - k2 * d2
    r1 = t1 - v2 + p12 * ww2 + p13 * ww3 - g2 - G1 * cos(q1) - k1 * d1
    # M = L D L^T
    l21 = m12 / m11
    l31 = m13 / m11
    e2 = m22 - l21 * m12
    e23 = m23 - l31 * m12
    l32 = e23 / e2
    y2 = r2 - l21 * r1
    a3 = (r3 - l31 * r1 - l32 * y2) / (A3 - l31 * m13 - l32 * e23)
    a2 = y2 / e2 - l32 * a3
    return r1 / m11 - l21 * a2 - l31 * a3, a2, a3


def advance(k, q1: float, q2: float, q3: float, d1: float, d2: float, d3: float, t1: float,
            t2: float, t3: float, h: float, n: int) -> tuple:
    """``n`` classical Runge-Kutta steps of ``h`` s under the held torques ``t``.

    Returns the state at the end as six floats ``(q1, q2, q3, d1, d2, d3)``.

    Examples
    --------
    >>> k = constants((0.4607, 0.4755, 0.3278), (31.2674, 12.9923, 12.1371), 9.8,
    ...               (40, 40, 40))
    >>> s = advance(k, -1.5707963267948966, 0.0, 0.0, 0, 0, 0, 0, 0, 0, 0.005, 4)
    >>> max(abs(v) for v in s[3:]) < 1e-12     # hanging straight down: at rest
    True
    """
    h2 = 0.5 * h
    h6 = h / 6.0
    for _ in range(n):
        a1, a2, a3 = accel(k, q1, q2, q3, d1, d2, d3, t1, t2, t3)
        e1, e2, e3 = d1 + h2 * a1, d2 + h2 * a2, d3 + h2 * a3
        b1, b2, b3 = accel(k, q1 + h2 * d1, q2 + h2 * d2, q3 + h2 * d3, e1, e2, e3, t1, t2, t3)
        f1, f2, f3 = d1 + h2 * b1, d2 + h2 * b2, d3 + h2 * b3
        c1, c2, c3 = accel(k, q1 + h2 * e1, q2 + h2 * e2, q3 + h2 * e3, f1, f2, f3, t1, t2, t3)
        g1, g2, g3 = d1 + h * c1, d2 + h * c2, d3 + h * c3
        p1, p2, p3 = accel(k, q1 + h * f1, q2 + h * f2, q3 + h * f3, g1, g2, g3, t1, t2, t3)
        q1 += h6 * (d1 + 2.0 * (e1 + f1) + g1)
        q2 += h6 * (d2 + 2.0 * (e2 + f2) + g2)
        q3 += h6 * (d3 + 2.0 * (e3 + f3) + g3)
        d1 += h6 * (a1 + 2.0 * (b1 + c1) + p1)
        d2 += h6 * (a2 + 2.0 * (b2 + c2) + p2)
        d3 += h6 * (a3 + 2.0 * (b3 + c3) + p3)
    return q1, q2, q3, d1, d2, d3


def ctc(k, q1: float, q2: float, q3: float, d1: float, d2: float, d3: float, u1: float,
        u2: float, u3: float, use_m: bool, use_v: bool, use_g: bool) -> tuple:
    """``M(q) u`` (if ``use_m``) ``+ V(q, qd)`` (if ``use_v``) ``+ G(q)`` (if ``use_g``).

    ``k`` the constants of :func:`constants` (its first nine are read).

    Examples
    --------
    >>> k = constants((0.4607, 0.4755, 0.3278), (31.2674, 12.9923, 12.1371), 9.8,
    ...               (40, 40, 40))
    >>> ctc(k, 0.0, 0.0, 0.0, 0, 0, 0, 1.0, 0, 0, True, False, False)[2]   # m3 L3 (L1+L2+L3)
    5.02887...
    """
    A1, A2, A3, B12, B23, B13, G1, G2, G3 = k[:9]
    t1 = t2 = t3 = 0.0
    if use_m:
        b12 = B12 * cos(q2)
        b23 = B23 * cos(q3)
        b13 = B13 * cos(q2 + q3)
        m23 = A3 + b23
        m13 = m23 + b13
        m22 = A2 + m23 + b23
        m12 = m22 + b12 + b13
        m11 = A1 + m12 + b12 + b13
        t1 = m11 * u1 + m12 * u2 + m13 * u3
        t2 = m12 * u1 + m22 * u2 + m23 * u3
        t3 = m13 * u1 + m23 * u2 + A3 * u3
    if use_v:
        s2 = sin(q2)
        s3 = sin(q3)
        s23 = sin(q2 + q3)
        w2 = d1 + d2
        w3 = w2 + d3
        ww1 = d1 * d1
        ww2 = w2 * w2
        ww3 = w3 * w3
        v3 = B13 * s23 * ww1 + B23 * s3 * ww2
        v2 = v3 + B12 * s2 * ww1 - B23 * s3 * ww3
        t1 += v2 - B12 * s2 * ww2 - B13 * s23 * ww3
        t2 += v2
        t3 += v3
    if use_g:
        q12 = q1 + q2
        g3 = G3 * cos(q12 + q3)
        g2 = g3 + G2 * cos(q12)
        t1 += g2 + G1 * cos(q1)
        t2 += g2
        t3 += g3
    return t1, t2, t3


def build(cos, sin) -> tuple:
    """The kernel ``(accel, advance, ctc)`` over the given ``cos`` and ``sin``.

    The same code as the module's :func:`accel`, :func:`advance` and :func:`ctc` (those
    themselves for :func:`math.cos`, :func:`math.sin`: they take floats), bound to other
    ``cos`` and ``sin``: with :func:`numpy.cos`, :func:`numpy.sin` the same arithmetic, in the
    same order, takes arrays, one element per plant (:mod:`gonioflow.sim.batch`).

    Examples
    --------
    >>> import numpy as np
    >>> acc, _, _ = build(np.cos, np.sin)
    >>> k = constants((0.4607, 0.4755, 0.3278), (31.2674, 12.9923, 12.1371), 9.8, (40, 40, 40))
    >>> z = np.zeros(2)
    >>> bool(np.allclose(acc(k, z, z, z + 1.0, z, z, z, z, z, z)[0],
    ...                  accel(k, 0.0, 0.0, 1.0, 0, 0, 0, 0, 0, 0)[0], rtol=1e-15))
    True
    """
    if cos is math.cos and sin is math.sin:
        return accel, advance, ctc
    names = {**globals(), "cos": cos, "sin": sin}  # advance's accel: the rebuilt one
    for fn in (accel, advance, ctc):
        new = types.FunctionType(fn.__code__, names, fn.__name__, fn.__defaults__)
        new.__doc__, new.__qualname__ = fn.__doc__, fn.__qualname__
        names[fn.__name__] = new
    return names["accel"], names["advance"], names["ctc"]


# ------------------------------------------------------------------ the control law

#: ``m_term`` of a :class:`~gonioflow.sim.controller.ControllerPlan` as :func:`control`'s
#: ``m_code``: no ``M`` term, ``M u`` (``u`` the PD law) or ``M ddq_d`` (feed-forward)
M_NONE, M_U, M_FF = 0, 1, 2
M_CODES = {None: M_NONE, "u": M_U, "ff": M_FF}


def saturate(lim: float, t: float) -> tuple[float, bool]:
    """``(t, False)`` within ``-lim <= t <= lim``, else ``(copysign(lim, t), True)`` (and NaN).

    Examples
    --------
    >>> saturate(10.0, 3.0), saturate(10.0, -12.0)
    ((3.0, False), (-10.0, True))
    """
    if not (-lim <= t <= lim):
        return copysign(lim, t), True
    return t, False


def control(p, m_code: int, use_v: bool, use_g: bool, q1: float, q2: float, q3: float,
            d1: float, d2: float, d3: float, r1: float, r2: float, r3: float, v1: float,
            v2: float, v3: float, a1: float, a2: float, a3: float) -> tuple:
    """The computed-torque law on floats: saturated torques, their flags, the demand.

    :func:`gonioflow.sim.controller.control_law`'s arithmetic: ``p`` the 24 floats ``k (12),
    kp, kd, limits, kf (3 each)`` (:func:`gonioflow.sim.jit.plan_vector`), ``m_code`` one of
    :data:`M_CODES`; ``q``, ``d`` measured angles and velocities, ``r``, ``v``, ``a`` the
    desired angles, velocities and accelerations. Returns ``(t1, t2, t3, s1, s2, s3, w1, w2,
    w3)``: torques clipped to the limits, the clipped flags, the torques before clipping.

    Examples
    --------
    >>> k = constants((0.4607, 0.4755, 0.3278), (31.2674, 12.9923, 12.1371), 9.8, (40, 40, 40))
    >>> p = (*k, 150.0, 150.0, 150.0, 30.0, 30.0, 30.0, 768.458, 371.377, 102.689, 0, 0, 0)
    >>> out = control(p, M_U, True, True, 0.0, 0.0, 1.5707963267948966, 0, 0, 0,
    ...               0.0, 0.0, 1.5707963267948966, 0, 0, 0, 0, 0, 0)    # hold: G(q)
    >>> [round(v, 3) + 0.0 for v in out[:3]], out[3:6]
    ([371.724, 117.1, 0.0], (False, False, False))
    """
    if m_code == M_U:
        u1 = a1 + p[12] * (r1 - q1) + p[15] * (v1 - d1)
        u2 = a2 + p[13] * (r2 - q2) + p[16] * (v2 - d2)
        u3 = a3 + p[14] * (r3 - q3) + p[17] * (v3 - d3)
    else:
        u1, u2, u3 = a1, a2, a3
    t1, t2, t3 = ctc(p, q1, q2, q3, d1, d2, d3, u1, u2, u3, m_code != M_NONE, use_v, use_g)
    w1 = t1 + p[21] * d1
    w2 = t2 + p[22] * d2
    w3 = t3 + p[23] * d3
    c1, s1 = saturate(p[18], w1)
    c2, s2 = saturate(p[19], w2)
    c3, s3 = saturate(p[20], w3)
    return c1, c2, c3, s1, s2, s3, w1, w2, w3


# ------------------------------------------------------------------ the model (equations 3-19)

def model_parameters(lengths, masses, g, kfr) -> tuple:
    """The model functions' ``par``: ``(L1, L2, L3, m1, m2, m3, g, kfr1, kfr2, kfr3)``.

    Link lengths (m), total point masses (kg), gravity (m/s^2), viscous friction (N m s/rad).

    Examples
    --------
    >>> model_parameters((1, 2, 3), (4, 5, 6), 9.8, (40, 40, 40))
    (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 9.8, 40.0, 40.0, 40.0)
    """
    return (*(float(v) for v in lengths), *(float(v) for v in masses), float(g),
            *(float(v) for v in kfr))


def model_mass(par, q2: float, q3: float) -> tuple:
    """``M(q)``, equations 3-11 as printed, row by row: ``(M11, M12, M13, M21, ..., M33)``.

    ``par`` from :func:`model_parameters`; ``M`` does not depend on ``q1``.

    Examples
    --------
    >>> M = model_mass(model_parameters((1, 1, 1), (1, 1, 1), 9.8, (0, 0, 0)), 0.0, 0.0)
    >>> M[0], M[4], M[8]          # straight leg, unit links and masses: 1+4+9, 1+4, 1
    (14.0, 5.0, 1.0)
    """
    L1, L2, L3, m1, m2, m3 = par[0], par[1], par[2], par[3], par[4], par[5]
    L11, L22, L33 = L1 * L1, L2 * L2, L3 * L3
    c2, c3, c23 = cos(q2), cos(q3), cos(q2 + q3)
    return ((m3 * L3 * (L1 * c23 + L2 * c3 + L3) + m2 * L2 * (L1 * c2 + L2)
             + m3 * L2 * (L1 * c2 + L2 + L3 * c3) + m1 * L11 + m2 * L1 * (L1 + L2 * c2)
             + m3 * L1 * (L1 + L2 * c2 + L3 * c23)),
            (m3 * L3 * (L2 * c3 + L3) + m2 * L22 + m3 * L2 * (L2 + L3 * c3)
             + m2 * L1 * L2 * c2 + m3 * L1 * (L2 * c2 + L3 * c23)),
            m3 * L33 + m3 * L2 * L3 * c3 + m3 * L1 * L3 * c23,
            (m3 * L3 * (L1 * c23 + L2 * c3 + L3) + m2 * L2 * (L1 * c2 + L2)
             + m3 * L2 * (L1 * c2 + L2 + L3 * c3)),
            m3 * L3 * (L2 * c3 + L3) + m2 * L22 + m3 * L2 * (L2 + L3 * c3),
            m3 * L33 + m3 * L2 * L3 * c3,
            m3 * L3 * (L1 * c23 + L2 * c3 + L3),
            m3 * L3 * (L2 * c3 + L3),
            m3 * L33)


def model_coriolis(par, q2: float, q3: float, q1p: float, q2p: float, q3p: float) -> tuple:
    """``V(q, qd)``, equations 12-15 (13 with its erratum fixed): ``(V11, V21, V31)``, N m.

    Examples
    --------
    >>> par = model_parameters((1, 1, 1), (1, 1, 1), 9.8, (0, 0, 0))
    >>> [round(v, 12) + 0.0 for v in model_coriolis(par, 1.5707963267948966, 0.0, 1.0, 0, 0)]
    [0.0, 3.0, 1.0]
    """
    L1, L2, L3, m2, m3 = par[0], par[1], par[2], par[4], par[5]
    s2, s3, s23 = sin(q2), sin(q3), sin(q2 + q3)
    w1 = q1p * q1p
    w12 = q1p + q2p
    w2 = w12 * w12
    w123 = w12 + q3p
    w3 = w123 * w123
    V31 = m3 * L3 * (L1 * s23 * w1 + L2 * s3 * w2)
    V21 = V31 + m2 * L1 * L2 * s2 * w1 + m3 * L2 * (L1 * s2 * w1 - L3 * s3 * w3)
    V11 = V21 - m2 * L1 * L2 * s2 * w2 - m3 * L1 * (L2 * s2 * w2 + L3 * s23 * w3)
    return V11, V21, V31


def model_gravity(par, q1: float, q2: float, q3: float) -> tuple:
    """``G(q)``, equations 16-19: ``(G11, G21, G31)``, N m.

    Examples
    --------
    >>> model_gravity(model_parameters((1, 1, 1), (1, 1, 1), 10.0, (0, 0, 0)), 0.0, 0.0, 0.0)
    (60.0, 30.0, 10.0)
    """
    L1, L2, L3, m1, m2, m3, g = par[0], par[1], par[2], par[3], par[4], par[5], par[6]
    c1, c12, c123 = cos(q1), cos(q1 + q2), cos(q1 + q2 + q3)
    G31 = m3 * L3 * c123
    G21 = m3 * L3 * c123 + m2 * L2 * c12 + m3 * L2 * c12
    G11 = (m3 * L3 * c123 + m2 * L2 * c12 + m3 * L2 * c12 + m1 * L1 * c1
           + m2 * L1 * c1 + m3 * L1 * c1)
    return g * G11, g * G21, g * G31


def solve3(a11: float, a12: float, a13: float, a21: float, a22: float, a23: float, a31: float,
           a32: float, a33: float, b1: float, b2: float, b3: float) -> tuple:
    """``x`` of ``A x = b`` (3x3), Gaussian elimination with partial pivoting.

    As LAPACK's ``gesv`` behind :func:`numpy.linalg.solve`: in each column the row with the
    largest magnitude (the first of equal ones) is the pivot.

    Examples
    --------
    >>> solve3(0.0, 1.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 4.0, 3.0, 2.0, 8.0)   # a pivot swap
    (1.0, 3.0, 2.0)
    """
    r1 = (a11, a12, a13, b1)
    r2 = (a21, a22, a23, b2)
    r3 = (a31, a32, a33, b3)
    if abs(r2[0]) > abs(r1[0]):
        if abs(r3[0]) > abs(r2[0]):
            r1, r3 = r3, r1
        else:
            r1, r2 = r2, r1
    elif abs(r3[0]) > abs(r1[0]):
        r1, r3 = r3, r1
    f = r2[0] / r1[0]
    e2 = (r2[1] - f * r1[1], r2[2] - f * r1[2], r2[3] - f * r1[3])
    f = r3[0] / r1[0]
    e3 = (r3[1] - f * r1[1], r3[2] - f * r1[2], r3[3] - f * r1[3])
    if abs(e3[0]) > abs(e2[0]):
        e2, e3 = e3, e2
    f = e3[0] / e2[0]
    x3 = (e3[2] - f * e2[2]) / (e3[1] - f * e2[1])
    x2 = (e2[2] - e2[1] * x3) / e2[0]
    return (r1[3] - r1[1] * x2 - r1[2] * x3) / r1[0], x2, x3


def model_forward_dynamics(par, q1: float, q2: float, q3: float, d1: float, d2: float,
                           d3: float, t1: float, t2: float, t3: float) -> tuple:
    """``M^-1 (tau - kfr qd - V - G)`` by :func:`solve3`: the accelerations, rad/s^2.

    Examples
    --------
    >>> par = model_parameters((1, 1, 1), (1, 1, 1), 10.0, (0, 0, 0))
    >>> model_forward_dynamics(par, 0.0, 0.0, 0.0, 0, 0, 0, 60.0, 30.0, 10.0)   # held: G
    (0.0, 0.0, 0.0)
    """
    m11, m12, m13, m21, m22, m23, m31, m32, m33 = model_mass(par, q2, q3)
    v1, v2, v3 = model_coriolis(par, q2, q3, d1, d2, d3)
    g1, g2, g3 = model_gravity(par, q1, q2, q3)
    return solve3(m11, m12, m13, m21, m22, m23, m31, m32, m33,
                  t1 + (-par[7] * d1) - v1 - g1, t2 + (-par[8] * d2) - v2 - g2,
                  t3 + (-par[9] * d3) - v3 - g3)
