"""Computed-torque control: modes, linear error dynamics, model error, saturation, timing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import fsolve

from gonioflow.sim import (
    ComputedTorqueController,
    NukawaModel,
    SimInputError,
    hold_reference,
    simulate,
)

PLANT = NukawaModel.table1()
KP, KD = 150.0, 15.0  # Table 1: Kp 150, Td 0.1 s
RNG = np.random.default_rng(11)


def analytic_reference(t):
    """A smooth trajectory around a sitting posture, with exact derivatives."""
    qc = np.radians([20.0, -45.0, 80.0])
    amp = np.radians([25.0, 30.0, 10.0])
    w = np.array([1.0, 1.3, 0.7])
    phase = w * t[:, None] + np.array([0.0, 0.5, 1.0])
    return (qc + amp * np.sin(phase), amp * w * np.cos(phase), -amp * w * w * np.sin(phase))


def linear_error(t, e0):
    """The solution of e'' + Kd e' + Kp e = 0 with e(0) = e0, e'(0) = 0 (underdamped here)."""
    wn = math.sqrt(KP)
    zeta = KD / (2 * wn)
    wd = wn * math.sqrt(1 - zeta ** 2)
    decay = np.exp(-zeta * wn * t)[:, None]
    return e0 * decay * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))[:, None]


def tracking_deviation(ts):
    """Largest |e(t) - e_linear(t)| per joint, relative to the largest initial error."""
    ctc = ComputedTorqueController(PLANT, ts_s=ts, torque_limits_nm=math.inf,
                                   friction_compensation=True)  # the exact model, friction too
    n = round(3.0 / ts)
    t = np.arange(n + 1) * ts
    q, dq, ddq = analytic_reference(t)
    e0 = np.radians([3.0, -2.0, 4.0])
    res = simulate(PLANT, ctc, q[0] - e0, q, dq, ddq, dq0=dq[0])
    assert not res.saturated.any()
    dev = np.abs(res.error_rad - linear_error(t, e0)).max(axis=0) / np.abs(e0).max()
    return dev, res


def test_tracking_error_decays_as_the_linear_closed_loop():
    # The sampled loop holds each torque for Ts, a lag of about Ts/2 on dynamics whose fastest
    # rate is wn = sqrt(Kp) = 12.2 rad/s; the stated bound: the error stays within
    # wn * Ts * max|e0| of the continuous solution (0.245 max|e0| at Ts = 0.02 s).
    wn = math.sqrt(KP)
    dev_20ms, res = tracking_deviation(0.02)
    dev_2ms, res_2ms = tracking_deviation(0.002)
    assert (dev_20ms < wn * 0.02).all()  # measured 0.034, 0.073, 0.149
    assert (dev_2ms < wn * 0.002).all()  # measured 0.004, 0.006, 0.013
    # and the deviation is the sampling's: ten times shorter Ts, about ten times smaller
    assert (dev_20ms / dev_2ms > 6).all()
    # the initial error (up to 4 deg) is gone after 1.5 s: what is left (0.14 deg measured) is
    # the lag of the held torque on the moving reference, also proportional to Ts
    late = np.abs(res.error_rad[res.time_s >= 1.5]).max()
    late_2ms = np.abs(res_2ms.error_rad[res_2ms.time_s >= 1.5]).max()
    assert late < math.radians(0.2) and late / late_2ms > 6


def test_paper_law_without_friction_compensation_lags_a_moving_reference():
    # the paper's law leaves kfr * qd uncompensated: a steady lag, larger than with it
    ctc = ComputedTorqueController(PLANT, torque_limits_nm=math.inf)
    t = np.arange(151) * 0.02
    q, dq, ddq = analytic_reference(t)
    res = simulate(PLANT, ctc, q[0], q, dq, ddq, dq0=dq[0])
    _, exact = tracking_deviation(0.02)
    assert np.abs(res.error_rad[75:]).max() > 3 * np.abs(exact.error_rad[75:150]).max()


@pytest.mark.parametrize("posture", [(0.0, 0.0, 90.0), (-90.0, 0.0, 90.0), (0.0, -90.0, 90.0)])
def test_exact_model_holds_exactly(posture):
    q0 = np.radians(posture)
    res = simulate(PLANT, ComputedTorqueController(PLANT), q0, hold_reference(q0, duration_s=2))
    assert np.abs(res.error_rad).max() < 1e-12
    np.testing.assert_allclose(res.tau[0], PLANT.gravity(q0), atol=1e-9)


def test_twenty_percent_mass_error_holds_with_the_predicted_offset():
    model = PLANT.scaled(mass=1.2)
    q_ref = np.radians([0.0, 0.0, 90.0])
    res = simulate(PLANT, ComputedTorqueController(model), q_ref,
                   hold_reference(q_ref, duration_s=6.0))
    e_final = res.error_rad[-1]
    assert np.abs(res.dq[-1]).max() < 1e-6  # settled

    # at rest the plant's gravity equals the controller's torque: G(q) = G^(q) + M^(q) Kp e
    def balance(e):
        q = q_ref - e
        return PLANT.gravity(q) - model.gravity(q) - model.mass_matrix(q) @ (KP * e)

    e_star = fsolve(balance, np.zeros(3), xtol=1e-14)
    np.testing.assert_allclose(e_final, e_star, atol=1e-7)
    assert np.abs(e_star).max() > math.radians(0.1)  # a real offset, the model is off
    assert np.abs(np.degrees(res.error_rad)).max() < 5.0  # and the leg still holds


def test_saturation_clips_to_the_motor_limits():
    q0 = np.radians([0.0, 0.0, 90.0])
    ref = np.tile(q0 + np.radians(60.0), (51, 1))  # a 60 degree step on every joint
    res = simulate(PLANT, ComputedTorqueController(PLANT), q0, ref)
    limits = np.array(PLANT.torque_limits_nm)
    assert res.saturated[0].all()
    np.testing.assert_array_equal(np.abs(res.tau[0]), limits)
    assert (np.abs(res.tau) <= limits).all()
    assert (np.abs(res.tau_requested[0]) > limits).all()
    np.testing.assert_array_equal(res.tau[~res.saturated], res.tau_requested[~res.saturated])
    unlimited = simulate(PLANT, ComputedTorqueController(PLANT, torque_limits_nm=math.inf), q0,
                         ref)
    assert not unlimited.saturated.any()
    assert np.abs(unlimited.tau[0]).max() > limits.max()


def test_each_mode_computes_what_table_5_says():
    for _ in range(20):
        q, dq = RNG.uniform(-3, 3, 3), RNG.uniform(-3, 3, 3)
        qd, dqd, ddqd = RNG.uniform(-3, 3, 3), RNG.uniform(-3, 3, 3), RNG.uniform(-9, 9, 3)
        m, v, g = PLANT.mass_matrix(q), PLANT.coriolis(q, dq), PLANT.gravity(q)
        want = {
            "full": m @ (ddqd + KP * (qd - q) + KD * (dqd - dq)) + v + g,
            "none": np.zeros(3), "gravity": g, "coriolis": v, "inertia": m @ ddqd,
        }
        for mode, expected in want.items():
            ctc = ComputedTorqueController(PLANT, mode=mode, torque_limits_nm=math.inf)
            np.testing.assert_allclose(ctc.step(q, dq, qd, dqd, ddqd), expected, rtol=1e-12,
                                       atol=1e-9)
        fc = ComputedTorqueController(PLANT, torque_limits_nm=math.inf,
                                      friction_compensation=True)
        np.testing.assert_allclose(fc.step(q, dq, qd, dqd, ddqd),
                                   want["full"] - PLANT.friction(dq), rtol=1e-12, atol=1e-9)


def test_inertia_mode_holds_nothing():
    # Mc under a hold: qdd_d = 0, so no torque, and the leg falls exactly as unheld
    q0 = np.radians([0.0, 0.0, 90.0])
    ref = hold_reference(q0, duration_s=1.0)
    mc = simulate(PLANT, ComputedTorqueController(PLANT, mode="inertia"), q0, ref)
    none = simulate(PLANT, ComputedTorqueController(PLANT, mode="none"), q0, ref)
    np.testing.assert_array_equal(mc.q, none.q)
    assert np.abs(mc.tau).max() == 0.0


def test_compute_time_is_measured_and_far_below_ts():
    ctc = ComputedTorqueController(PLANT)
    q0 = np.radians([0.0, -90.0, 90.0])
    res = simulate(PLANT, ctc, q0, hold_reference(q0, duration_s=1.0))
    assert res.compute_s.shape == (50,) and (res.compute_s > 0).all()
    assert len(ctc.compute_times_s) == 50
    ctc.step(q0, np.zeros(3), q0)
    t = ctc.timing()
    assert t["n"] == 51 and t["mean_s"] < ctc.ts_s / 20 and t["max_s"] >= t["mean_s"]
    assert t["mean_s"] == pytest.approx(np.mean(ctc.compute_times_s))


def test_default_reference_derivatives_are_central_differences():
    t = np.arange(101) * 0.02
    q, dq, ddq = analytic_reference(t)
    ctc = ComputedTorqueController(PLANT)
    given = simulate(PLANT, ctc, q[0], q, dq, ddq, dq0=dq[0])
    derived = simulate(PLANT, ctc, q[0], q, dq0=dq[0])
    assert np.abs(given.q - derived.q).max() < math.radians(0.05)


def test_controller_parameters():
    ctc = ComputedTorqueController(PLANT)
    assert ctc.kp.tolist() == [150.0] * 3 and ctc.td_s.tolist() == [0.1] * 3
    assert ctc.kd.tolist() == pytest.approx([15.0] * 3) and ctc.ts_s == 0.02
    assert ctc.torque_limits_nm.tolist() == [768.458, 371.377, 102.689]
    assert ComputedTorqueController(PLANT, kp=(100, 120, 140)).kp.tolist() == [100, 120, 140]


@pytest.mark.parametrize("kwargs", [
    {"mode": "Tu"}, {"kp": 0}, {"kp": float("nan")}, {"td_s": -0.1}, {"ts_s": 0},
    {"torque_limits_nm": (1, 0, 1)}, {"mode": "gravity", "friction_compensation": True},
])
def test_controller_refusals(kwargs):
    with pytest.raises(SimInputError):
        ComputedTorqueController(PLANT, **kwargs)


def test_simulate_refusals():
    ctc = ComputedTorqueController(PLANT)
    with pytest.raises(SimInputError, match="q_ref"):
        simulate(PLANT, ctc, [0, 0, 0], np.zeros((1, 3)))
    with pytest.raises(SimInputError, match="shape"):
        simulate(PLANT, ctc, [0, 0, 0], np.zeros((5, 3)), dq_ref=np.zeros((4, 3)))
    with pytest.raises(SimInputError, match="finite"):
        ctc.step([0, 0, 0], [0, float("nan"), 0], [0, 0, 0])
    with pytest.raises(SimInputError):
        ComputedTorqueController("table1")
    with pytest.raises(SimInputError, match="duration"):
        hold_reference([0, 0, 0], duration_s=-1)
