"""Formulation (a) of the five-bar device's dynamics on plain numbers (floats, arrays, numba).

One source, three builds: :data:`terms_float` (``math``, one state, plain Python floats),
:data:`terms_array` (``numpy``, elementwise over arrays of states) and, when numba is
installed, :func:`terms_numba` (compiled on first use). The derivation is in
``docs/fivebar.md``; in short, with ``u(a) = (cos a, sin a)``, ``n(a) = (-sin a, cos a)``,
``theta3 = Q1 + Q3``, ``theta4 = Q2 + Q4`` and the leg's ``phi = rho1 + rho2``:

- every body's centroid is ``base + sum_k l_k u(alpha_k)`` over the angles
  ``alpha = (Q1, Q2, theta3, theta4, rho1, phi)``;
- the angle rates are ``alpha' = A(q) q'`` (``A`` from the two loop closures, solved in closed
  form by dotting with ``u(theta4)``, ``u(theta3)``, ``u(phi)``, ``u(rho1)``) and the angle
  accelerations ``alpha'' = A q'' + beta(q, q')`` (the same solve with the centripetal terms);
- a centroid's velocity Jacobian is ``J = sum_k l_k n(alpha_k) A_k`` and its acceleration
  ``J q'' + sum_k l_k (n(alpha_k) beta_k - u(alpha_k) alpha_k'^2)``;
- ``M = sum m J^T J + I A_b^T A_b``, the Coriolis/centripetal vector
  ``h = sum m J^T (J' q') + I A_b^T beta_b`` and the gravity vector ``G = g sum m J_y^T``.

The parameter tuple ``P`` is :func:`pack`'s.

The replay plant of :mod:`gonioflow.sim.fivebar_plant` is here too, on top of the kernel:
the accelerations, the RK4 period under a held torque, the computed-torque law at a tick, the
replay loop and one period on a state array (``FiveBarPlant.step``), one source built on
Python floats (:data:`FLOAT`) and compiled by numba (:func:`compiled`, cached), bit for bit
the same.

Examples
--------
>>> import math
>>> P = pack((0.6119, 0.4679, 0.6119, 0.3419), 1.125, 0.458, 0.386, 1.294, 1,
...          (0.06877, 0.05575, 0.06877, 0.04765), (0.306, 0.2339, 0.306, 0.1709),
...          (0.0030522, 0.0015516, 0.0030522, 0.00074428), (7.0, 3.0), (0.2, 0.17),
...          (0.1, 0.04), 9.8)
>>> out = terms_float(P, -1.2, 3.6, 0.0, 0.0, False)   # the device alone
>>> M11, M12, M22 = out[0], out[1], out[2]
>>> M11 > 0 and M11 * M22 - M12 * M12 > 0
True
"""

from __future__ import annotations

import math
import types

import numpy as np

#: Index of each output of the kernel (the tuple it returns).
OUT = ("M11", "M12", "M22", "h1", "h2", "G1", "G2", "U", "q3", "q4", "dq3", "dq4", "rho1",
       "rho2", "drho1", "drho2", "s34", "sr2", "xe", "ye", "Je11", "Je12", "Je21", "Je22",
       "aex", "aey")
IDX = {name: i for i, name in enumerate(OUT)}
#: Length of :func:`pack`'s tuple.
P_SIZE = 28


def pack(link_lengths, l5, thigh, leg, hip_x, branch, link_masses, link_centroids,
         link_inertias, seg_masses, seg_centroids, seg_inertias, g) -> tuple:
    """The kernel's parameter tuple (all floats).

    Examples
    --------
    >>> len(pack((1, 1, 1, 1), 1, 1, 1, 1, 1, (1,) * 4, (0.5,) * 4, (0.1,) * 4, (1, 1),
    ...          (0.5, 0.5), (0.1, 0.1), 9.8)) == P_SIZE
    True
    """
    vals = (*link_lengths, l5, thigh, leg, hip_x, branch, *link_masses, *seg_masses,
            *link_centroids, *seg_centroids, *link_inertias, *seg_inertias, g)
    return tuple(float(v) for v in vals)


# the math the kernel calls; each build below binds its own (math, numpy or numba)
_cos, _sin, _sqrt, _atan2, _acos = math.cos, math.sin, math.sqrt, math.atan2, math.acos


def _clip1(x):
    return -1.0 if x < -1.0 else (1.0 if x > 1.0 else x)


def _terms(P, q1, q2, d1, d2, with_leg):  # noqa: N803 (P: the parameters, as in pack)
    (L1, L2, L3, L4, L5, Lt, Ll, hx, br, m1, m2, m3, m4, mt, ml, c1, c2, c3, c4, ct, cl,
     J1, J2, J3, J4, Jt, Jl, g) = P
    C1 = _cos(q1)
    S1 = _sin(q1)
    C2 = _cos(q2)
    S2 = _sin(q2)
    # device loop: the heel is on circles of radius L3 about L1's tip and L4 about L2's tip
    e1x = L1 * C1
    e1y = L1 * S1
    e2x = L5 + L2 * C2
    e2y = L2 * S2
    dx = e2x - e1x
    dy = e2y - e1y
    dd = _sqrt(dx * dx + dy * dy)
    ux = dx / dd
    uy = dy / dd
    al = (dd * dd + L3 * L3 - L4 * L4) / (2.0 * dd)
    hh = _sqrt(abs(L3 * L3 - al * al))
    xe = e1x + al * ux - br * hh * uy
    ye = e1y + al * uy + br * hh * ux
    t3 = _atan2(ye - e1y, xe - e1x)
    t4 = _atan2(ye - e2y, xe - e2x)
    C3 = _cos(t3)
    S3 = _sin(t3)
    C4 = _cos(t4)
    S4 = _sin(t4)
    s34 = S4 * C3 - C4 * S3  # sin(theta4 - theta3): 0 at the parallel singularity
    # angle rates of L3, L4 per unit Q1', Q2' (loop-closure velocity dotted with u4, u3)
    a31 = -L1 * (S4 * C1 - C4 * S1) / (L3 * s34)
    a32 = L2 * (S4 * C2 - C4 * S2) / (L3 * s34)
    a41 = -L1 * (S3 * C1 - C3 * S1) / (L4 * s34)
    a42 = L2 * (S3 * C2 - C3 * S2) / (L4 * s34)
    w3 = a31 * d1 + a32 * d2
    w4 = a41 * d1 + a42 * d2
    # their accelerations at q'' = 0 (centripetal terms of the loop closure)
    wx = L1 * C1 * d1 * d1 + L3 * C3 * w3 * w3 - L2 * C2 * d2 * d2 - L4 * C4 * w4 * w4
    wy = L1 * S1 * d1 * d1 + L3 * S3 * w3 * w3 - L2 * S2 * d2 * d2 - L4 * S4 * w4 * w4
    b3 = (wx * C4 + wy * S4) / (L3 * s34)
    b4 = (wx * C3 + wy * S3) / (L4 * s34)
    # heel: velocity Jacobian and acceleration at q'' = 0 (chain 1)
    Je11 = -L1 * S1 - L3 * S3 * a31
    Je12 = -L3 * S3 * a32
    Je21 = L1 * C1 + L3 * C3 * a31
    Je22 = L3 * C3 * a32
    aex = -L1 * C1 * d1 * d1 - L3 * S3 * b3 - L3 * C3 * w3 * w3
    aey = -L1 * S1 * d1 * d1 + L3 * C3 * b3 - L3 * S3 * w3 * w3

    M11 = J1 + m1 * c1 * c1
    M22 = J2 + m2 * c2 * c2
    M12 = 0.0 * M11
    h1 = 0.0 * M11
    h2 = 0.0 * M11
    G1 = g * m1 * c1 * C1
    G2 = g * m2 * c2 * C2
    U = g * (m1 * c1 * S1 + m2 * c2 * S2 + m3 * (L1 * S1 + c3 * S3) + m4 * (L2 * S2 + c4 * S4))
    # link 3: L1 u(Q1) + c3 u(theta3)
    jx1 = -L1 * S1 - c3 * S3 * a31
    jx2 = -c3 * S3 * a32
    jy1 = L1 * C1 + c3 * C3 * a31
    jy2 = c3 * C3 * a32
    ax = -L1 * C1 * d1 * d1 - c3 * S3 * b3 - c3 * C3 * w3 * w3
    ay = -L1 * S1 * d1 * d1 + c3 * C3 * b3 - c3 * S3 * w3 * w3
    M11 += m3 * (jx1 * jx1 + jy1 * jy1) + J3 * a31 * a31
    M12 += m3 * (jx1 * jx2 + jy1 * jy2) + J3 * a31 * a32
    M22 += m3 * (jx2 * jx2 + jy2 * jy2) + J3 * a32 * a32
    h1 += m3 * (jx1 * ax + jy1 * ay) + J3 * a31 * b3
    h2 += m3 * (jx2 * ax + jy2 * ay) + J3 * a32 * b3
    G1 += g * m3 * jy1
    G2 += g * m3 * jy2
    # link 4: (L5, 0) + L2 u(Q2) + c4 u(theta4)
    jx1 = -c4 * S4 * a41
    jx2 = -L2 * S2 - c4 * S4 * a42
    jy1 = c4 * C4 * a41
    jy2 = L2 * C2 + c4 * C4 * a42
    ax = -L2 * C2 * d2 * d2 - c4 * S4 * b4 - c4 * C4 * w4 * w4
    ay = -L2 * S2 * d2 * d2 + c4 * C4 * b4 - c4 * S4 * w4 * w4
    M11 += m4 * (jx1 * jx1 + jy1 * jy1) + J4 * a41 * a41
    M12 += m4 * (jx1 * jx2 + jy1 * jy2) + J4 * a41 * a42
    M22 += m4 * (jx2 * jx2 + jy2 * jy2) + J4 * a42 * a42
    h1 += m4 * (jx1 * ax + jy1 * ay) + J4 * a41 * b4
    h2 += m4 * (jx2 * ax + jy2 * ay) + J4 * a42 * b4
    G1 += g * m4 * jy1
    G2 += g * m4 * jy2

    r1 = 0.0 * M11
    r2 = 0.0 * M11
    wr = 0.0 * M11
    wp = 0.0 * M11
    sr2 = 0.0 * M11 + 1.0
    if with_leg:
        # the leg: hip at (hx, 0), heel = hip + Lt u(rho1) + Ll u(phi), knee flexion rho2 >= 0
        px = xe - hx
        py = ye
        cr2 = _clip1((px * px + py * py - Lt * Lt - Ll * Ll) / (2.0 * Lt * Ll))
        r2 = _acos(cr2)
        sr2 = _sin(r2)
        r1 = _atan2(py, px) - _atan2(Ll * sr2, Lt + Ll * cr2)
        Cr = _cos(r1)
        Sr = _sin(r1)
        ph = r1 + r2
        Cp = _cos(ph)
        Sp = _sin(ph)
        # rho1' = v_e . u(phi) / (Lt sin rho2),  phi' = -v_e . u(rho1) / (Ll sin rho2)
        ar1 = (Je11 * Cp + Je21 * Sp) / (Lt * sr2)
        ar2 = (Je12 * Cp + Je22 * Sp) / (Lt * sr2)
        ap1 = -(Je11 * Cr + Je21 * Sr) / (Ll * sr2)
        ap2 = -(Je12 * Cr + Je22 * Sr) / (Ll * sr2)
        wr = ar1 * d1 + ar2 * d2
        wp = ap1 * d1 + ap2 * d2
        qx = aex + Lt * Cr * wr * wr + Ll * Cp * wp * wp
        qy = aey + Lt * Sr * wr * wr + Ll * Sp * wp * wp
        br1 = (qx * Cp + qy * Sp) / (Lt * sr2)
        bp = -(qx * Cr + qy * Sr) / (Ll * sr2)
        U = U + g * (mt * ct * Sr + ml * (Lt * Sr + cl * Sp))
        # thigh: hip + ct u(rho1)
        jx1 = -ct * Sr * ar1
        jx2 = -ct * Sr * ar2
        jy1 = ct * Cr * ar1
        jy2 = ct * Cr * ar2
        ax = -ct * Sr * br1 - ct * Cr * wr * wr
        ay = ct * Cr * br1 - ct * Sr * wr * wr
        M11 += mt * (jx1 * jx1 + jy1 * jy1) + Jt * ar1 * ar1
        M12 += mt * (jx1 * jx2 + jy1 * jy2) + Jt * ar1 * ar2
        M22 += mt * (jx2 * jx2 + jy2 * jy2) + Jt * ar2 * ar2
        h1 += mt * (jx1 * ax + jy1 * ay) + Jt * ar1 * br1
        h2 += mt * (jx2 * ax + jy2 * ay) + Jt * ar2 * br1
        G1 += g * mt * jy1
        G2 += g * mt * jy2
        # leg: hip + Lt u(rho1) + cl u(phi)
        jx1 = -Lt * Sr * ar1 - cl * Sp * ap1
        jx2 = -Lt * Sr * ar2 - cl * Sp * ap2
        jy1 = Lt * Cr * ar1 + cl * Cp * ap1
        jy2 = Lt * Cr * ar2 + cl * Cp * ap2
        ax = -Lt * Sr * br1 - Lt * Cr * wr * wr - cl * Sp * bp - cl * Cp * wp * wp
        ay = Lt * Cr * br1 - Lt * Sr * wr * wr + cl * Cp * bp - cl * Sp * wp * wp
        M11 += ml * (jx1 * jx1 + jy1 * jy1) + Jl * ap1 * ap1
        M12 += ml * (jx1 * jx2 + jy1 * jy2) + Jl * ap1 * ap2
        M22 += ml * (jx2 * jx2 + jy2 * jy2) + Jl * ap2 * ap2
        h1 += ml * (jx1 * ax + jy1 * ay) + Jl * ap1 * bp
        h2 += ml * (jx2 * ax + jy2 * ay) + Jl * ap2 * bp
        G1 += g * ml * jy1
        G2 += g * ml * jy2
    return (M11, M12, M22, h1, h2, G1, G2, U, t3 - q1, t4 - q2, w3 - d1, w4 - d2, r1, r2, wr,
            wp - wr, s34, sr2, xe, ye, Je11, Je12, Je21, Je22, aex, aey)


def _build(namespace: dict):
    return types.FunctionType(_terms.__code__, {**globals(), **namespace}, "_terms")


#: One state on plain floats (``math``): a division by zero raises ZeroDivisionError.
terms_float = _build({"_cos": math.cos, "_sin": math.sin, "_sqrt": math.sqrt,
                      "_atan2": math.atan2, "_acos": math.acos, "_clip1": _clip1})
#: Arrays of states, elementwise (``numpy``): a division by zero gives inf or nan.
terms_array = _build({"_cos": np.cos, "_sin": np.sin, "_sqrt": np.sqrt, "_atan2": np.arctan2,
                      "_acos": np.arccos, "_clip1": lambda x: np.clip(x, -1.0, 1.0)})


# ------------------------------------------------------------------ the plant and its control
# One source for the replay plant of gonioflow.sim.fivebar_plant: the accelerations, the RK4
# period under a held torque, the computed-torque law at a tick, the replay loop (law, then
# period, tick after tick) and one period on a state array (FiveBarPlant.step). Built twice
# by _chain: on Python floats (_terms_safe) and compiled by numba (compiled()). The compiled
# code lives in this one file on purpose: numba's cache is invalidated when the source file
# of a function changes, not when a function it calls in another file does.


def _accel(P, b1, b2, q1, q2, d1, d2, t1, t2, s_min):  # noqa: N803
    """The plant's accelerations under t1, t2 and friction b; whether the state is regular."""
    o = _terms(P, q1, q2, d1, d2, True)
    ok = abs(o[16]) >= s_min and o[17] >= s_min
    r1 = t1 - b1 * d1 - o[3] - o[5]
    r2 = t2 - b2 * d2 - o[4] - o[6]
    det = o[0] * o[2] - o[1] * o[1]
    return (o[2] * r1 - o[1] * r2) / det, (o[0] * r2 - o[1] * r1) / det, ok


def _period(P, b1, b2, q1, q2, d1, d2, t1, t2, h, nsub, s_min):  # noqa: N803
    """``nsub`` RK4 steps of ``h`` s under t1, t2 held: (q1, q2, d1, d2, regular)."""
    hh = 0.5 * h
    for _ in range(nsub):
        a1, a2, ok1 = _accel(P, b1, b2, q1, q2, d1, d2, t1, t2, s_min)
        x1, x2, y1, y2 = q1 + hh * d1, q2 + hh * d2, d1 + hh * a1, d2 + hh * a2
        b_1, b_2, ok2 = _accel(P, b1, b2, x1, x2, y1, y2, t1, t2, s_min)
        z1, z2, w1, w2 = q1 + hh * y1, q2 + hh * y2, d1 + hh * b_1, d2 + hh * b_2
        c_1, c_2, ok3 = _accel(P, b1, b2, z1, z2, w1, w2, t1, t2, s_min)
        e1, e2, f1, f2 = q1 + h * w1, q2 + h * w2, d1 + h * c_1, d2 + h * c_2
        g_1, g_2, ok4 = _accel(P, b1, b2, e1, e2, f1, f2, t1, t2, s_min)
        if not (ok1 and ok2 and ok3 and ok4):
            return q1, q2, d1, d2, False
        q1 += h / 6.0 * (d1 + 2.0 * y1 + 2.0 * w1 + f1)
        q2 += h / 6.0 * (d2 + 2.0 * y2 + 2.0 * w2 + f2)
        d1 += h / 6.0 * (a1 + 2.0 * b_1 + 2.0 * c_1 + g_1)
        d2 += h / 6.0 * (a2 + 2.0 * b_2 + 2.0 * c_2 + g_2)
    return q1, q2, d1, d2, True


def _clamp(t, lim):
    """``t`` saturated at +-lim; whether it was."""
    if t > lim:
        return lim, True
    if t < -lim:
        return -lim, True
    return t, False


def _law(Pc, kp, kd, lim, flags, ffc, qr, dqr, ddqr, k, q1, q2, d1, d2, s_min,  # noqa: N803
         out_tau, out_req, out_sat):
    """The law at tick k on the state: row k of out_tau, out_req, out_sat; False if singular."""
    o = _terms(Pc, q1, q2, d1, d2, True)
    if not (abs(o[16]) >= s_min and o[17] >= s_min):
        return False
    t1 = 0.0
    t2 = 0.0
    if flags[0] == 1:
        u1 = ddqr[k, 0] + kp[0] * (qr[k, 0] - q1) + kd[0] * (dqr[k, 0] - d1)
        u2 = ddqr[k, 1] + kp[1] * (qr[k, 1] - q2) + kd[1] * (dqr[k, 1] - d2)
        t1 += o[0] * u1 + o[1] * u2
        t2 += o[1] * u1 + o[2] * u2
    elif flags[0] == 2:
        t1 += o[0] * ddqr[k, 0] + o[1] * ddqr[k, 1]
        t2 += o[1] * ddqr[k, 0] + o[2] * ddqr[k, 1]
    if flags[1] == 1:
        t1 += o[3]
        t2 += o[4]
    if flags[2] == 1:
        t1 += o[5]
        t2 += o[6]
    t1 += ffc[0] * d1
    t2 += ffc[1] * d2
    out_req[k, 0] = t1
    out_req[k, 1] = t2
    out_tau[k, 0], out_sat[k, 0] = _clamp(t1, lim[0])
    out_tau[k, 1], out_sat[k, 1] = _clamp(t2, lim[1])
    return True


def _loop(P, Pc, fr, kp, kd, lim, flags, ffc, qr, dqr, ddqr, state, h, nsub,  # noqa: N803
          s_min, out_s, out_tau, out_req, out_sat):
    """Periods 0..N-1: the law at each tick, then the period; (stop tick, why) or (-1, 0)."""
    q1, q2, d1, d2 = state[0], state[1], state[2], state[3]
    out_s[0, 0] = q1
    out_s[0, 1] = q2
    out_s[0, 2] = d1
    out_s[0, 3] = d2
    for k in range(qr.shape[0] - 1):
        if not _law(Pc, kp, kd, lim, flags, ffc, qr, dqr, ddqr, k, q1, q2, d1, d2, s_min,
                    out_tau, out_req, out_sat):
            return k, 1
        q1, q2, d1, d2, ok = _period(P, fr[0], fr[1], q1, q2, d1, d2, out_tau[k, 0],
                                     out_tau[k, 1], h, nsub, s_min)
        if not ok:
            return k, 2
        out_s[k + 1, 0] = q1
        out_s[k + 1, 1] = q2
        out_s[k + 1, 2] = d1
        out_s[k + 1, 3] = d2
    return -1, 0


def _step(P, fr, state, t1, t2, h, nsub, s_min):  # noqa: N803
    """One period on ``state`` (4,) in place; False (state untouched) if it met a singularity."""
    q1, q2, d1, d2, ok = _period(P, fr[0], fr[1], state[0], state[1], state[2], state[3], t1,
                                 t2, h, nsub, s_min)
    if ok:
        state[0] = q1
        state[1] = q2
        state[2] = d1
        state[3] = d2
    return ok


_SINGULAR = (math.nan,) * len(OUT)


def _terms_safe(P, q1, q2, d1, d2, with_leg):  # noqa: N803
    """The float kernel, with a division by zero (an exact singularity) as NaNs."""
    try:
        return terms_float(P, q1, q2, d1, d2, with_leg)
    except (ZeroDivisionError, ValueError):
        return _SINGULAR


#: The plant's functions, called by name from one another, in the order they are built.
_CHAIN = ("_accel", "_period", "_clamp", "_law", "_loop", "_step")


def _chain(terms, wrap) -> dict:
    """:data:`_CHAIN` built on ``terms``, each ``wrap``-ped (numba.njit, or as is)."""
    built = {"_terms": terms}
    for name in _CHAIN:
        fn = globals()[name]
        built[name] = wrap(types.FunctionType(fn.__code__, {**globals(), **built}, name))
    return {name.lstrip("_"): fn for name, fn in built.items()}


#: The plant on Python floats: ``FLOAT["loop"]``, ``FLOAT["law"]``, ``FLOAT["step"]``, ...
FLOAT = _chain(_terms_safe, lambda fn: fn)
_NUMBA: dict = {}


def numba_available() -> bool:
    """Whether numba can be imported (the compiled replay loop needs it).

    Examples
    --------
    >>> isinstance(numba_available(), bool)
    True
    """
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def compiled() -> dict:
    """:data:`FLOAT`'s functions compiled by numba (``error_model='numpy'``), once a process.

    Cached by numba in ``__pycache__`` next to this file (compiled in every process, with no
    cache, where no cache directory is writable): the first time about 10 s on a 2-core
    machine, later processes load it in well under a second. A singular state gives inf or
    NaN here where the float build raises, caught: both report it as not regular.

    Examples
    --------
    >>> sorted(compiled()) if numba_available() else ['accel', 'clamp', 'law', 'loop',
    ...                                                'period', 'step', 'terms']
    ['accel', 'clamp', 'law', 'loop', 'period', 'step', 'terms']
    """
    if not _NUMBA:
        import numba

        def jit(fn):
            try:
                return numba.njit(cache=True, error_model="numpy")(fn)
            except RuntimeError:  # numba: "cannot cache function ...: no locator available"
                return numba.njit(error_model="numpy")(fn)

        terms = jit(_build({"_cos": math.cos, "_sin": math.sin, "_sqrt": math.sqrt,
                            "_atan2": math.atan2, "_acos": math.acos, "_clip1": jit(_clip1)}))
        _NUMBA.update(_chain(terms, jit))
    return _NUMBA


def terms_numba():
    """The kernel compiled by numba (cached; ``error_model='numpy'``).

    Examples
    --------
    >>> callable(terms_numba()) if numba_available() else True
    True
    """
    return compiled()["terms"]
