"""The sweep's fast paths against the formulations they replace, kept here as references.

- the lag by cumulative sums and one matrix product (:func:`~gonioflow.replay.scores.lags_s`)
  against the loop over shifts that centres each overlap and takes its dot products;
- the friction rate from the postures whose trace can hold the maximum against the closed
  form on the whole grid (the same numbers, bit for bit) and against numpy's eigvalsh;
- the scores of a batch at once against each replay scored alone and against plain formulas.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from gonioflow.replay import SimPlant, Supervisor, replay
from gonioflow.replay.scores import (
    MIN_LAG_MOTION_DEG,
    joint_scores,
    joint_scores_many,
    joints_scores_many,
    lag_s,
    lags_s,
    scores,
)
from gonioflow.sim import ComputedTorqueController, NukawaModel, integrate
from gonioflow.sim.integrate import friction_rate
from gonioflow.studies.batch_loop import replay_many
from gonioflow.studies.sweep import (
    JOINT_KEYS,
    SweepAxes,
    SweepSettings,
    SweepTask,
    build_cases,
    case_models,
    case_row,
    run_task,
)
from gonioflow.trajectories.reference import Reference

DT = 0.02


def loop_lag_s(desired, actual, dt_s, max_lag_s=1.0, *, curvature=False):
    """The reference: each shift's overlap centred, its correlation coefficient by dot products.

    With ``curvature``, also ``c[i-1] - 2 c[i] + c[i+1]`` at the peak (how sharp it is).
    """
    y = np.asarray(desired, dtype=float)
    x = np.asarray(actual, dtype=float)
    if y.size < 3 or np.ptp(y) < MIN_LAG_MOTION_DEG:
        return (None, None) if curvature else None
    n = y.size
    max_k = max(1, min(int(round(max_lag_s / dt_s)), n - 3))
    lags = np.arange(-max_k, max_k + 1)
    c = np.empty(lags.size)
    for i, k in enumerate(lags.tolist()):
        a, b = (x[k:], y[:n - k]) if k >= 0 else (x[:n + k], y[-k:])
        a = a - a.mean()
        b = b - b.mean()
        den = math.sqrt(float(np.dot(a, a)) * float(np.dot(b, b)))
        c[i] = float(np.dot(a, b)) / den if den > 0 else -np.inf
    i = int(np.argmax(c))
    if not math.isfinite(c[i]):
        return (None, None) if curvature else None
    shift = den = 0.0
    if 0 < i < c.size - 1:
        den = c[i - 1] - 2 * c[i] + c[i + 1]
        if den < 0:
            shift = 0.5 * (c[i - 1] - c[i + 1]) / den
    lag = float((lags[i] + shift) * dt_s)
    return (lag, den) if curvature else lag


def _wave(t, delay_s=0.0):
    u = t - delay_s
    return 90.0 + 30 * np.sin(2 * np.pi * u / 4) + 5 * np.sin(2 * np.pi * u / 1.3)


@pytest.mark.parametrize("delay_samples", [0, 3, 12, 49, -1, -7, -40])
def test_lag_of_known_whole_sample_delays_equals_the_loop(delay_samples):
    t = np.arange(0, 12, DT)
    delay = delay_samples * DT
    desired, actual = _wave(t), _wave(t, delay)
    got, ref = lag_s(desired, actual, DT), loop_lag_s(desired, actual, DT)
    assert ref == pytest.approx(delay, abs=DT / 10)        # the ground truth, a tenth of a sample
    assert got == pytest.approx(ref, abs=1e-12)


def test_lag_on_random_and_sinusoidal_series_equals_the_loop():
    rng = np.random.default_rng(17)
    worst = 0.0
    for trial in range(90):
        n = int(rng.integers(3, 2500))
        t = np.arange(n) * DT
        kind = trial % 3
        if kind == 0:                          # sine with a fractional delay and noise, offset
            d, f = rng.uniform(-0.9, 0.9), rng.uniform(0.05, 2.0)
            desired = 40 * np.sin(2 * np.pi * f * t) + 90
            actual = 40 * np.sin(2 * np.pi * f * (t - d)) + 90 + rng.normal(0, 0.5, n)
        elif kind == 1:                        # a random walk, delayed and noisy
            desired = np.cumsum(rng.normal(size=n))
            actual = np.roll(desired, 3) + rng.normal(0, 0.1, n)
        else:                                  # unrelated noise: the peak is anywhere
            desired, actual = rng.normal(size=n) * 10, rng.normal(size=n)
        ref, got = loop_lag_s(desired, actual, DT), lag_s(desired, actual, DT)
        assert (ref is None) == (got is None), (trial, n)
        if ref is not None:
            worst = max(worst, abs(got - ref))
    assert worst <= 1e-12


def test_lag_of_a_flat_peak_agrees_as_far_as_the_peak_is_defined():
    """A ramp correlates with its shifts to within 1e-10: the peak is set by 1e-3 deg noise and
    both computations place it to rounding of the coefficients over its curvature."""
    rng = np.random.default_rng(3)
    for _ in range(30):
        n = int(rng.integers(50, 2500))
        desired = np.linspace(0, rng.uniform(1, 60), n)
        actual = np.concatenate([[0.0] * 2, desired[:-2]]) + rng.normal(0, 1e-3, n)
        ref, curvature = loop_lag_s(desired, actual, DT, curvature=True)
        assert abs(curvature) < 1e-5           # flat: 1e-16 in c moves the peak 1e-11 samples
        assert lag_s(desired, actual, DT) == pytest.approx(ref, abs=DT * 1e-14 / abs(curvature))


def test_lag_edge_cases():
    t = np.arange(0, 4, DT)
    wave = _wave(t)
    for desired, actual in [(np.full(t.size, 12.0), wave),         # desired still: no lag
                            (wave, np.full(t.size, 90.0)),          # actual still: no peak
                            (wave, np.zeros(t.size)),
                            (wave[:2], wave[:2])]:                 # too short
        assert lag_s(desired, actual, DT) is None
        assert loop_lag_s(desired, actual, DT) is None
    for n in (3, 4, 5, 8):                       # the shortest series: shifts of 1..n-3 samples
        y = np.array([0.0, 3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0][:n])
        x = np.roll(y, 1) * 2.0
        assert lag_s(y, x, DT) == pytest.approx(loop_lag_s(y, x, DT), abs=1e-12)
    nan = wave.copy()
    nan[100] = np.nan                            # a NaN anywhere: no lag, as the loop says
    assert lag_s(wave, nan, DT) is None and loop_lag_s(wave, nan, DT) is None
    assert lag_s(nan, wave, DT) is None and loop_lag_s(nan, wave, DT) is None
    far = _wave(t, 0.3)                          # max_lag_s beyond the series: n - 3 shifts
    assert lag_s(wave[:30], far[:30], DT, max_lag_s=5.0) == pytest.approx(
        loop_lag_s(wave[:30], far[:30], DT, max_lag_s=5.0), abs=1e-12)
    with pytest.raises(ValueError, match="same length"):
        lag_s(wave, wave[:-1], DT)


def test_lags_of_many_rows_are_each_rows_lag():
    t = np.arange(0, 10, DT)
    delays = [0.0, 0.06, -0.1, 0.333, 0.9]
    rows = np.array([_wave(t, d) for d in delays] + [np.full(t.size, 5.0)])
    got = lags_s(_wave(t), rows, DT)
    assert got[-1] is None
    for d, g, row in zip(delays, got[:-1], rows, strict=False):
        assert g == pytest.approx(loop_lag_s(_wave(t), row, DT), abs=1e-12)
        assert g == pytest.approx(d, abs=DT / 10)
    assert lags_s(_wave(t), rows[:0], DT) == []
    assert lags_s(np.zeros(t.size), rows, DT) == [None] * len(rows)


def grid_friction_rate(model):
    """The reference: the closed-form largest eigenvalue at every posture of the grid, + 5 %."""
    kfr = np.sqrt(np.asarray(model.kfr))
    if not kfr.any():
        return 0.0
    a1, a2, a3, g12, g23, g13 = model.kernel_constants[:6]  # A1, A2, A3, B12, B23, B13
    c2, c3, c23 = integrate._COS2, integrate._COS3, integrate._COS23
    b12, b23, b13 = g12 * c2, g23 * c3, g13 * c23
    m33 = a3
    m23 = a3 + b23
    m13 = m23 + b13
    m22 = m23 + a2 + b23
    m12 = m22 + b12 + b13
    m11 = m12 + a1 + b12 + b13
    c11 = m22 * m33 - m23 * m23
    c12 = m13 * m23 - m12 * m33
    c13 = m12 * m23 - m13 * m22
    det = m11 * c11 + m12 * c12 + m13 * c13
    k1, k2, k3 = (float(v) for v in kfr)
    s = (k1 * k1 * c11 / det, k2 * k2 * (m11 * m33 - m13 * m13) / det,
         k3 * k3 * (m11 * m22 - m12 * m12) / det, k1 * k2 * c12 / det, k1 * k3 * c13 / det,
         k2 * k3 * (m12 * m13 - m11 * m23) / det)
    return float(integrate._largest_eigenvalue_sym3(*s).max()) * 1.05


def _models():
    rng = np.random.default_rng(5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = [NukawaModel.from_subject(height_m=h, mass_kg=m, sex=s, foot_link_m=foot)
               for h in (1.44, 1.57, 1.71, 1.85) for m in (50.0, 77.0, 100.0)
               for s in ("male", "female") for foot in (None, "table3")]
    out.append(NukawaModel.table1())
    for i in range(60):
        kfr = ((40.0,) * 3 if i % 3 == 0 else
               tuple(rng.uniform(0.0, 60.0, 3) * (rng.uniform(size=3) > 0.4)))
        out.append(NukawaModel(tuple(rng.uniform(0.05, 0.6, 3)), tuple(rng.uniform(0.5, 20, 3)),
                               tuple(rng.uniform(0.0, 20.0, 3)), kfr=kfr))
    return out


def test_friction_rate_is_the_whole_grids_bit_for_bit():
    models = _models()
    assert any(0.0 in m.kfr and any(m.kfr) for m in models)  # semi-definite S included
    for m in models:
        assert friction_rate(m) == grid_friction_rate(m)


def test_friction_rate_against_eigvalsh_on_the_grid():
    q2, q3 = np.meshgrid(integrate._GRID, integrate._GRID)
    q = np.stack([np.zeros(q2.size), q2.ravel(), q3.ravel()], -1)
    for m in _models()[::16]:
        k = np.sqrt(np.asarray(m.kfr))
        sym = k[:, None] * np.linalg.inv(m.mass_matrix(q)) * k[None, :]
        assert friction_rate(m) == pytest.approx(np.linalg.eigvalsh(sym).max() * 1.05,
                                                 rel=1e-12)


def _plain_joint(t, qd, q, tau, sat, limit):
    """A joint's scores by plain Python sums (the trapezoid written out)."""
    e = [a - b for a, b in zip(qd, q, strict=True)]
    dt = [t[i + 1] - t[i] for i in range(len(t) - 1)]
    ise = sum(dt[i] * (e[i] ** 2 + e[i + 1] ** 2) / 2 for i in range(len(dt)))
    return {"ise_deg2_s": ise, "normalized_ise_deg2": ise / (t[-1] - t[0]),
            "iae_deg_s": sum(dt[i] * (abs(e[i]) + abs(e[i + 1])) / 2 for i in range(len(dt))),
            "rms_error_deg": math.sqrt(sum(v * v for v in e) / len(e)),
            "max_abs_error_deg": max(abs(v) for v in e), "torque_max_nm": max(tau),
            "torque_min_nm": min(tau), "torque_max_pct_of_limit": 100 * max(tau) / limit,
            "saturated_ticks": sum(bool(s) for s in sat), "angle_min_deg": min(q),
            "angle_max_deg": max(q)}


def test_joint_scores_of_many_cases_against_plain_sums():
    rng = np.random.default_rng(2)
    t = np.cumsum(rng.uniform(0.01, 0.03, 200))
    qd = 20 * np.sin(t)
    q = qd + rng.normal(0, 1.0, (4, t.size))
    tau = rng.normal(0, 30, (4, t.size))
    sat = rng.uniform(size=(4, t.size)) > 0.9
    limits = [50.0, 60.0, 70.0, math.inf]
    many = joint_scores_many(t, qd, q, tau, sat, dt_s=DT, torque_limits_nm=limits,
                             rom_deg=(-40.0, 40.0))
    for i, got in enumerate(many):
        alone = joint_scores(t, qd, q[i], tau[i], sat[i], dt_s=DT, torque_limit_nm=limits[i],
                             rom_deg=(-40.0, 40.0))
        assert got == alone
        plain = _plain_joint(t.tolist(), qd.tolist(), q[i].tolist(), tau[i].tolist(), sat[i],
                             limits[i])
        for key, value in plain.items():
            if key == "torque_max_pct_of_limit" and math.isinf(limits[i]):
                assert got[key] is None and got["torque_limit_nm"] is None
            else:
                assert got[key] == pytest.approx(value, rel=1e-12, abs=1e-12), key
        assert got["rom_headroom_max_deg"] == pytest.approx(40.0 - q[i].max(), abs=1e-12)
        assert got["lag_s"] == pytest.approx(loop_lag_s(qd, q[i], DT), abs=1e-12)
    with pytest.raises(ValueError, match="one row"):
        joint_scores_many(t, qd, q[:, :-1], tau, sat, dt_s=DT, torque_limits_nm=limits)


def _reference(seconds=3.0):
    t = np.arange(0, seconds + 1e-9, DT)
    w = 2 * np.pi / seconds
    q = np.radians([10.0, -60.0, 80.0]) + 0.4 * np.sin(w * t)[:, None]
    dq = 0.4 * w * np.cos(w * t)[:, None] * np.ones(3)
    ddq = -0.4 * w * w * np.sin(w * t)[:, None] * np.ones(3)
    return Reference(t, q, dq, ddq, position_limits_rad=((-0.5, 1.0), (-2.0, 0.1), (0.5, 2.2)))


def test_batch_scores_are_each_replays_scores_alone():
    ref = _reference()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plants = [NukawaModel.from_subject(height_m=h, mass_kg=m)
                  for h, m in ((1.44, 50.0), (1.7, 90.0), (1.85, 100.0))]
    ctrls = [ComputedTorqueController(p) for p in plants]
    lim = ref.position_limits_rad
    many = replay_many(ref.time_s, ref.q_rad, ref.dq_rad_s, ref.ddq_rad_s2, plants=plants,
                       controllers=ctrls, supervisor=Supervisor(lim))
    batch = joints_scores_many(many, position_limits_rad=lim)
    for plant, r, got in zip(plants, many, batch, strict=True):
        assert got == scores(r, position_limits_rad=lim)["joints"]
        single = replay(ref.time_s, ref.q_rad, ref.dq_rad_s, ref.ddq_rad_s2,
                        plant=SimPlant(plant), controller=ComputedTorqueController(plant),
                        supervisor=Supervisor(lim))
        alone = scores(single, position_limits_rad=lim)["joints"]
        for i, (j, js) in enumerate(got.items()):
            expected = loop_lag_s(np.degrees(single.q_ref[:, i]), np.degrees(single.q[:, i]), DT)
            assert js["lag_s"] == pytest.approx(expected, abs=1e-9)
            assert js["normalized_ise_deg2"] == pytest.approx(alone[j]["normalized_ise_deg2"],
                                                              rel=1e-9, abs=1e-12)
    with pytest.raises(ValueError, match="same ticks"):
        joints_scores_many([many[0], replay(ref.time_s[:50], ref.q_rad[:50], ref.dq_rad_s[:50],
                                            ref.ddq_rad_s2[:50], plant=SimPlant(plants[0]),
                                            controller=ctrls[0])])


def test_task_rows_equal_rows_of_each_case_scored_alone():
    ref = _reference(2.0)
    settings = SweepSettings(friction_compensation=True)
    cases = build_cases(SweepAxes(heights_m=(1.44, 1.62, 1.85), masses_kg=(50.0, 100.0),
                                  model_mass_error=(0.0, 0.4)), ["wave"])
    rows = run_task(SweepTask(ref, tuple(cases), settings))
    pairs = [case_models(c, settings) for c in cases]
    sup = Supervisor(ref.position_limits_rad)
    many = replay_many(ref.time_s, ref.q_rad, ref.dq_rad_s, ref.ddq_rad_s2,
                       plants=[p for p, _ in pairs], controllers=[c for _, c in pairs],
                       supervisor=sup)
    for c, r, row in zip(cases, many, rows, strict=True):
        alone = case_row(c, r, position_limits_rad=ref.position_limits_rad,
                         reference_ticks=ref.time_s.size, supervisor=sup)
        assert list(alone) == list(row)
        for key in alone:
            a, b = alone[key], row[key]
            assert (a == b) or (isinstance(a, float) and math.isnan(a) and math.isnan(b)), key
        js = scores(r, position_limits_rad=ref.position_limits_rad)["joints"]
        for j in ("hip", "knee", "ankle"):
            for key in JOINT_KEYS:
                if key in js[j]:
                    value = js[j][key]
                    assert row[f"{j}_{key}"] == (math.nan if value is None else value) or (
                        value is None and math.isnan(row[f"{j}_{key}"])), key
