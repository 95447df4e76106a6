"""The five-bar device as a replay plant under computed-torque control."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gonioflow.sim import SimInputError
from gonioflow.sim._fivebar_kernel import numba_available
from gonioflow.sim.fivebar_model import FiveBarModel, heel_from_leg
from gonioflow.sim.fivebar_plant import (
    STOP_REASONS,
    FiveBarPlant,
    replay_fivebar,
    replay_fivebar_stepped,
    replay_scores,
    supervise,
)
from gonioflow.trajectories import fivebar as fb

TS = 0.02


@pytest.fixture(scope="module")
def model():
    return FiveBarModel.table2(fb.PAPER_THIGH_M, fb.PAPER_LEG_M, 70.0)


def knee_exercise(model, seconds, ts=TS):
    """Knee 30..90 deg and thigh 15..35 deg above the bed, 6 s cycles, exact derivatives."""
    t = np.arange(round(seconds / ts) + 1) * ts
    w = 2 * np.pi / 6

    def cyc(mid, amp):
        return (np.radians(mid - amp * np.cos(w * t)), np.radians(amp * w * np.sin(w * t)),
                np.radians(amp * w * w * np.cos(w * t)))

    (r1, d1, a1), (r2, d2, a2) = cyc(155.0, 10.0), cyc(60.0, 30.0)
    return model.actuated_from_heel(*heel_from_leg(r1, r2, d1, d2, a1, a2, model.geometry))


def test_a_hold_is_held_exactly(model):
    q, dq, ddq = model.actuated_from_heel(np.full(51, 0.6), np.full(51, 0.3))
    res = replay_fivebar(model, q, dq, ddq, engine="python")
    assert res.stopped_at is None
    assert np.abs(res.q - q).max() < 1e-9
    np.testing.assert_allclose(res.tau, np.tile(model.gravity(q[0]), (50, 1)), atol=1e-9)


def test_error_follows_the_second_order_law(model):
    # exact model, no saturation: e'' + Kd e' + Kp e = 0 (Kp 150, Kd 15), sampled with the
    # torque held: within sqrt(Kp) Ts |e0| of the continuous solution
    q, dq, ddq = model.actuated_from_heel(np.full(151, 0.6), np.full(151, 0.3))
    e0 = np.radians([1.0, -0.5])
    res = replay_fivebar(model, q, dq, ddq, q0=q[0] - e0, engine="python")
    kp, kd = 150.0, 15.0
    w = math.sqrt(kp - kd * kd / 4)
    t = res.time_s
    env = np.exp(-kd / 2 * t)
    e_exact = env[:, None] * (np.cos(w * t)[:, None] * e0
                              + (kd / 2 / w) * np.sin(w * t)[:, None] * e0)
    err = res.q_ref - res.q
    assert np.abs(err - e_exact).max() < math.sqrt(kp) * TS * np.abs(e0).max()
    assert np.abs(err[-20:]).max() < 1e-3 * np.abs(e0).max()


def test_plant_steps_equal_the_replay(model):
    # the law written here from the model's public methods, stepped on FiveBarPlant
    q, dq, ddq = knee_exercise(model, 1.0)
    res = replay_fivebar(model, q, dq, ddq, q0=q[0] + 0.01, engine="python")
    plant = FiveBarPlant(model, q[0] + 0.01, dq[0])
    s = plant.state.copy()
    for k in range(q.shape[0] - 1):
        u = ddq[k] + 150.0 * (q[k] - s[:2]) + 15.0 * (dq[k] - s[2:])
        tau = model.mass_matrix(s[:2]) @ u + model.bias(s[:2], s[2:])
        np.testing.assert_allclose(tau, res.tau[k], rtol=1e-10, atol=1e-10)
        s = plant.step(tau)
        np.testing.assert_allclose(s[:2], res.q[k + 1], atol=1e-10)


ENGINES = ["python", pytest.param("numba", marks=pytest.mark.skipif(
    not numba_available(), reason="numba is not installed"))]


def rk4_period(model, s, tau, ts=TS, n=4):
    """One period of classical RK4 under tau held, on the model's public forward dynamics."""
    def f(x):
        return np.concatenate([x[2:], model.forward_dynamics(x[:2], x[2:], tau)])

    h = ts / n
    for _ in range(n):
        k1 = f(s)
        k2 = f(s + h / 2 * k1)
        k3 = f(s + h / 2 * k2)
        k4 = f(s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


@pytest.mark.parametrize("engine", ENGINES)
def test_plant_step_is_rk4_on_the_public_forward_dynamics(model, engine):
    # the RK4 written above on FiveBarModel.forward_dynamics (numpy's solve of M, the model's
    # checks) from each state the plant reaches; the torques track the knee exercise (the
    # law from the model's public methods) with a random +-3 N m on top, friction on
    fr = model.with_params(friction_nms_rad=(1.5, 0.5))
    rng = np.random.default_rng(17)
    q, dq, ddq = knee_exercise(fr, 2.0)
    plant = FiveBarPlant(fr, q[0] + 0.01, dq[0], engine=engine)
    s = plant.state
    for k in range(q.shape[0] - 1):
        u = ddq[k] + 150.0 * (q[k] - s[:2]) + 15.0 * (dq[k] - s[2:])
        tau = fr.inverse_dynamics(s[:2], s[2:], u) + rng.uniform(-3.0, 3.0, 2)
        expected = rk4_period(fr, s, tau)
        s = plant.step(tau)
        np.testing.assert_allclose(s, expected, rtol=0, atol=1e-12)
    # it went along the exercise (0.7 and 1.0 rad of Q1, Q2), within a few degrees
    assert np.abs(s[:2] - q[0]).min() > 0.6 and np.abs(s[:2] - q[-1]).max() < 0.1


@pytest.mark.skipif(not numba_available(), reason="numba is not installed")
def test_numba_and_python_engines_agree_bit_for_bit(model):
    q, dq, ddq = knee_exercise(model, 2.0)
    a = replay_fivebar(model, q, dq, ddq, q0=q[0] + 0.02, engine="python")
    b = replay_fivebar(model, q, dq, ddq, q0=q[0] + 0.02, engine="numba")
    c = replay_fivebar_stepped(FiveBarPlant(model, q[0], engine="python"), model, q, dq, ddq,
                               q0=q[0] + 0.02, engine="python")
    d = replay_fivebar_stepped(FiveBarPlant(model, q[0], engine="numba"), model, q, dq, ddq,
                               q0=q[0] + 0.02, engine="numba")
    assert a.stopped_at is None and a.tau.shape[0] == q.shape[0] - 1
    for r in (b, c, d):
        for name in ("q", "dq", "tau", "tau_requested", "saturated"):
            assert np.array_equal(getattr(a, name), getattr(r, name)), name


@pytest.mark.parametrize("engine", ENGINES)
def test_a_singular_period_is_refused_and_leaves_the_state(model, engine):
    # unheld (tau = 0, as mode "none"), the device falls into a singularity: the plant
    # refuses the period at the tick where the loop stops, its state the one before
    q, dq, ddq = model.actuated_from_heel(np.full(101, 0.6), np.full(101, 0.3))
    res = replay_fivebar(model, q, dq, ddq, mode="none", engine="python")
    assert res.stop_reason == STOP_REASONS[2]
    plant = FiveBarPlant(model, q[0], engine=engine)
    for k in range(res.stopped_at):
        assert np.array_equal(plant.step((0.0, 0.0)), np.r_[res.q[k + 1], res.dq[k + 1]])
    before = plant.state
    with pytest.raises(SimInputError, match="singularity .* within this period"):
        plant.step((0.0, 0.0))
    assert np.array_equal(plant.state, before)


@pytest.mark.parametrize("kwargs, match", [({"substeps": 0}, "substeps"),
                                           ({"engine": "gpu"}, "engine")])
def test_plant_refuses_bad_options(model, kwargs, match):
    q = model.actuated_from_heel(0.6, 0.3)[0][0]
    with pytest.raises(SimInputError, match=match):
        FiveBarPlant(model, q, **kwargs)
    plant = FiveBarPlant(model, q, engine="python")
    for tau in ([1.0], [np.nan, 0.0]):
        with pytest.raises(SimInputError, match="tau must be two finite numbers"):
            plant.step(tau)


def test_unheld_device_falls_and_stops_at_a_singularity(model):
    q, dq, ddq = model.actuated_from_heel(np.full(101, 0.6), np.full(101, 0.3))
    res = replay_fivebar(model, q, dq, ddq, mode="none", engine="python")
    assert res.stopped_at is not None and 0 < res.stopped_at < 100
    assert "singularity" in res.stop_reason
    sup = supervise(res)
    assert sup["violations"][-1]["check"] == "stopped"
    kin = model.kinematics(res.q[-1], res.dq[-1])
    assert float(kin["ye_m"]) < 0.3  # it fell


def test_saturation_is_flagged(model):
    q, dq, ddq = model.actuated_from_heel(np.full(26, 0.6), np.full(26, 0.3))
    lim = np.abs(model.gravity(q[0])) * 0.5
    res = replay_fivebar(model, q, dq, ddq, torque_limits_nm=lim, engine="python")
    assert res.saturated[0].all()
    np.testing.assert_allclose(np.abs(res.tau[0]), lim)
    assert (np.abs(res.tau_requested[0]) > lim).all()
    checks = {v["check"] for v in supervise(res)["violations"]}
    assert {"tau1_saturated", "tau2_saturated"} <= checks


def test_model_error_leaves_a_small_tracking_error(model):
    q, dq, ddq = knee_exercise(model, 3.0)
    wrong = model.with_params(segment_masses_kg=tuple(1.2 * m for m in model.segment_masses_kg))
    res = replay_fivebar(model, q, dq, ddq, controller_model=wrong, engine="python")
    exact = replay_fivebar(model, q, dq, ddq, engine="python")
    s_wrong, s_exact = replay_scores(res), replay_scores(exact)
    # the exact model lags only by the torque held over each period; 20 % heavier legs in
    # the controller's model add an error several times larger, still of a degree or so
    assert s_exact["ise_hip_deg2"] < 0.01 < 0.5 < s_wrong["ise_hip_deg2"] < 10.0
    assert s_wrong["ise_knee_deg2"] > 3 * s_exact["ise_knee_deg2"]


def test_hip_and_knee_tracking_are_the_leg_angles(model):
    q, dq, ddq = knee_exercise(model, 1.0)
    res = replay_fivebar(model, q, dq, ddq, q0=q[0] + np.array([0.02, -0.01]), engine="python")
    sup = supervise(res)
    ref = model.kinematics(res.q_ref[0], res.dq_ref[0])
    act = model.kinematics(res.q[0], res.dq[0])
    assert sup["knee_error_deg"][0] == pytest.approx(
        math.degrees(float(ref["rho2_rad"] - act["rho2_rad"])))
    assert abs(sup["hip_error_deg"]).max() < 10  # no 360 deg wrap


@pytest.mark.parametrize("kwargs, match", [
    ({"mode": "stiff"}, "mode must be"), ({"kp": -1.0}, "kp and td_s"),
    ({"substeps": 0}, "substeps"), ({"engine": "gpu"}, "engine"),
    ({"torque_limits_nm": (0.0, 1.0)}, "torque_limits_nm"),
    ({"mode": "gravity", "friction_compensation": True}, "friction_compensation")])
def test_refuses_bad_options(model, kwargs, match):
    q, dq, ddq = model.actuated_from_heel(np.full(3, 0.6), np.full(3, 0.3))
    with pytest.raises(SimInputError, match=match):
        replay_fivebar(model, q, dq, ddq, **kwargs)


def test_refuses_bad_references(model):
    q, dq, ddq = model.actuated_from_heel(np.full(3, 0.6), np.full(3, 0.3))
    bad = q.copy()
    bad[1, 0] = np.nan
    with pytest.raises(SimInputError, match="q_ref is not finite at tick 1"):
        replay_fivebar(model, bad, dq, ddq)
    with pytest.raises(SimInputError, match="shape"):
        replay_fivebar(model, q[:, :1], dq, ddq)
    with pytest.raises(SimInputError, match="one shape"):
        replay_fivebar(model, q, dq[:2], ddq)
    with pytest.raises(SimInputError, match="cannot close the loop"):
        replay_fivebar(model, q, dq, ddq, q0=[0.0, 0.0])
