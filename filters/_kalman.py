"""A linear Kalman filter and RTS smoother, exactly filterpy's, fast on long signals.

filterpy (``KalmanFilter.batch_filter`` then ``rts_smoother``) costs about 80 us per sample in
Python. For a time-invariant model with a scalar measurement the covariances and gains do not
depend on the data and converge to steady state; so this module

1. runs the covariance recursion (filterpy's equations: predict ``P = F P F' + Q``, update in
   Joseph form ``P = (I - K H) P (I - K H)' + K R K'``) sample by sample only until the gain has
   converged to 1e-14 (a few hundred samples), with all channels' states updated together;
2. runs the rest of the forward pass, ``x_k = A x_(k-1) + K y_k`` with ``A = (I - K H) F``, as
   decoupled first-order recursions in A's eigenbasis (``scipy.signal.lfilter``, complex);
3. runs the backward (RTS) pass the same way: ``x^s_k = (I - C F) x_k + C x^s_(k+1)`` with the
   steady smoother gain ``C = P F' (F P F' + Q)^-1`` where the forward covariance is steady, and
   sample by sample with the stored gains over the first (transient) samples.

The result equals filterpy's to rounding (checked in the tests). Where an eigenbasis is badly
conditioned (never for the models used here) it falls back to the sample-by-sample loop.

Examples
--------
>>> import numpy as np
>>> f = np.array([[1.0, 0.1], [0.0, 1.0]])
>>> q = np.array([[0.1 ** 3 / 3, 0.1 ** 2 / 2], [0.1 ** 2 / 2, 0.1]])
>>> y = np.arange(200.0)[:, None] * 0.1                  # a ramp of slope 1 per second
>>> res = kalman_rts(y, f, q, np.array([1.0, 0.0]), 0.01, np.zeros((2, 1)), 100 * np.eye(2))
>>> round(float(res.x_smooth[1, 100, 0]), 6), res.n_transient < 200
(1.0, True)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

#: Relative change of the gain below which the covariance recursion counts as converged.
GAIN_TOL = 1e-14
#: Consecutive converged steps required.
SETTLE_STEPS = 5
#: Eigenbases worse conditioned than this are not used (sample-by-sample loop instead).
MAX_COND = 1e8


@dataclass
class SmootherResult:
    """States of the smoother and how the work was split."""

    x_smooth: np.ndarray     # (dim, n, k)
    x_filter: np.ndarray     # (dim, n, k)
    n_transient: int         # samples run step by step before the gains were steady


def _eig_run(a: np.ndarray, g: np.ndarray, inp: np.ndarray, s0: np.ndarray) -> np.ndarray | None:
    """Solve s_i = a s_(i-1) + g inp_i for i = 0..m-1, with s_-1 = s0.

    ``a`` (dim, dim), ``g`` (dim, p), ``inp`` (p, m, k), ``s0`` (dim, k); returns (dim, m, k), or
    None where a's eigenbasis is too badly conditioned. In the eigenbasis each mode is a
    first-order recursion (``lfilter``); of a complex-conjugate pair only one is run (the other
    is its conjugate).
    """
    lam, vec = np.linalg.eig(a)
    if np.linalg.cond(vec) > MAX_COND:
        return None
    inv = np.linalg.inv(vec)
    keep = np.flatnonzero(lam.imag >= 0)
    if np.count_nonzero(lam.imag > 0) != np.count_nonzero(lam.imag < 0):
        return None
    weight = np.where(lam[keep].imag > 0, 2.0, 1.0)
    p, m, k = inp.shape
    dim = a.shape[0]
    w = ((inv[keep] @ g) @ inp.reshape(p, m * k)).reshape(keep.size, m, k)
    w0 = inv[keep] @ s0
    for j, i in enumerate(keep):
        w[j], _ = lfilter([1.0], [1.0, -lam[i]], w[j], axis=0, zi=(lam[i] * w0[j])[None, :])
    out = ((vec[:, keep] * weight) @ w.reshape(keep.size, m * k)).real
    return out.reshape(dim, m, k)


def kalman_rts(
    y: np.ndarray, f: np.ndarray, q: np.ndarray, h: np.ndarray, r: float, x0: np.ndarray,
    p0: np.ndarray,
) -> SmootherResult:
    """Kalman filter + RTS smoother of scalar measurements, channels sharing one model.

    Parameters
    ----------
    y : ndarray, shape (n, k)
        Measurements, k channels.
    f, q : ndarray, shape (dim, dim)
        State transition and process noise covariance (per step).
    h : ndarray, shape (dim,)
        Measurement row.
    r : float
        Measurement noise variance.
    x0 : ndarray, shape (dim, k)
        Prior mean, one step *before* the first measurement (filterpy's convention: each
        measurement is preceded by a predict).
    p0 : ndarray, shape (dim, dim)
        Prior covariance.

    Returns
    -------
    SmootherResult
        States as (dim, n, k).
    """
    n, k = y.shape
    dim = f.shape[0]
    eye = np.eye(dim)
    hrow = h.reshape(1, dim)
    xf = np.empty((dim, n, k))
    p_filt: list[np.ndarray] = []
    x = x0.astype(np.float64).copy()
    p = p0.astype(np.float64).copy()
    gain = np.zeros((dim, 1))
    gain_prev = None
    settled = 0
    i = 0
    while i < n and settled < SETTLE_STEPS:
        # predict (filterpy: x = F x; P = F P F' + Q), then update (Joseph form)
        x = f @ x
        p = f @ p @ f.T + q
        s = float((hrow @ p @ hrow.T)[0, 0]) + r
        gain = (p @ hrow.T) / s                     # (dim, 1)
        x = x + gain @ (y[i][None, :] - hrow @ x)
        ikh = eye - gain @ hrow
        p = ikh @ p @ ikh.T + gain * r @ gain.T
        xf[:, i, :] = x
        p_filt.append(p)
        i += 1
        if gain_prev is not None:
            change = np.max(np.abs(gain - gain_prev)) / max(np.max(np.abs(gain)), 1e-300)
            settled = settled + 1 if change <= GAIN_TOL else 0
        gain_prev = gain
    n_tr = i
    steady_ok = True
    if n_tr < n:
        a = (eye - gain @ hrow) @ f
        run = _eig_run(a, gain, y[None, n_tr:, :], x)
        if run is None:
            steady_ok = False
            for j in range(n_tr, n):
                x = a @ x + gain @ y[j][None, :]
                xf[:, j, :] = x
        else:
            xf[:, n_tr:, :] = run

    # backward (filterpy rts_smoother): Pp = F P_k F' + Q; C = P_k F' Pp^-1;
    # x_k += C (x_(k+1) - F x_k), for k = n-2 .. 0
    xs = xf.copy()
    start = n - 2
    if n_tr <= n - 2:             # P_k steady for k >= n_tr - 1: the steady gain for k >= n_tr
        pp = f @ p @ f.T + q
        c = p @ f.T @ np.linalg.inv(pp)
        b = eye - c @ f
        part = xf[:, n_tr:n - 1, :][:, ::-1, :]          # k = n-2 .. n_tr
        m = part.shape[1]
        run = _eig_run(c, b, part, xs[:, n - 1, :]) if steady_ok else None
        if run is None:
            nxt = xs[:, n - 1, :]
            for j in range(m):
                nxt = b @ part[:, j, :] + c @ nxt
                xs[:, n - 2 - j, :] = nxt
        else:
            xs[:, n_tr:n - 1, :] = run[:, ::-1, :]
        start = n_tr - 1
    for kk in range(start, -1, -1):
        pk = p_filt[kk]
        pp = f @ pk @ f.T + q
        c = pk @ f.T @ np.linalg.inv(pp)
        xs[:, kk, :] = xf[:, kk, :] + c @ (xs[:, kk + 1, :] - f @ xf[:, kk, :])
    return SmootherResult(x_smooth=xs, x_filter=xf, n_transient=n_tr)
