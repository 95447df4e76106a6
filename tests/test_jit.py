"""The compiled kernels (gonioflow.sim.jit) against the pure-Python and numpy references."""
# ruff: noqa: N806  (physics notation: M, V, G, L1..L3 as in the paper)

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from gonioflow.sim import ComputedTorqueController, NukawaModel, SimInputError, jit, kernel
from gonioflow.sim.controller import MODES, control_law

# the reference: the float kernel on math.cos and math.sin, in pure Python
ACCEL, ADVANCE, CTC = kernel.build(math.cos, math.sin)


def _models():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return [NukawaModel.table1(), NukawaModel.from_subject(height_m=1.44, mass_kg=50),
                NukawaModel.from_subject(height_m=1.9, mass_kg=100, sex="male"),
                NukawaModel.table1().scaled(mass=0.3, length=1.4)]


def _states(n, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, 9)) * np.array([2, 2, 2, 5, 5, 5, 300, 200, 80])
    x[: n // 10, :3] *= 1e3  # large angles: the argument reduction of cos and sin
    return x.tolist()


@pytest.mark.parametrize("model", _models(), ids=lambda m: m.source[:20])
def test_plant_kernel_is_the_python_kernel_bit_for_bit(model):
    k = model.kernel_constants
    ka = np.array(k)
    for x in _states(400):
        assert jit.accel(ka, *x) == ACCEL(k, *x)
        assert jit.advance(ka, *x, 0.0004, 7) == ADVANCE(k, *x, 0.0004, 7)
        for flags in [(True, True, True), (True, False, False), (False, True, False),
                      (False, False, True), (False, False, False)]:
            assert jit.ctc(ka, *x, *flags) == CTC(k, *x, *flags)


@pytest.mark.parametrize("mode", list(MODES))
def test_control_law_is_the_python_law_bit_for_bit(mode):
    m = NukawaModel.table1()
    for fc, limits in [(False, None), (mode == "full", (50.0, 20.0, 5.0)),
                       (False, (math.inf,) * 3)]:
        c = ComputedTorqueController(m.scaled(mass=1.1), mode=mode, kp=(150, 90, 40),
                                     td_s=0.1, friction_compensation=fc,
                                     torque_limits_nm=limits)
        p, m_code, use_v, use_g = jit.plan_vector(c.plan)
        pt = tuple(p.tolist())
        for x in _states(200, seed=1):
            s, ref = x[:6], x[3:] + x[:3]
            got = jit.control(p, m_code, use_v, use_g, *s, *ref)
            want = control_law(c.plan, *s, *ref)
            assert got[:6] == want
            if not any(want[3:]):
                assert got[6:] == want[:3]  # the demand, unclipped
            # the kernel's law (the compiled one's source) run in pure Python: the same
            assert kernel.control(pt, m_code, use_v, use_g, *s, *ref) == got


def _python_loop(model, ctrl, q_ref, dq_ref, ddq_ref, nsub):
    """The replay loop on floats: the reference implementation of jit.run_case."""
    k, h = model.kernel_constants, ctrl.ts_s / nsub
    s = (*q_ref[0], 0.0, 0.0, 0.0)
    states, taus, sats = [], [], []
    for i in range(len(q_ref)):
        states.append(s)
        out = control_law(ctrl.plan, *s, *q_ref[i], *dq_ref[i], *ddq_ref[i])
        taus.append(out[:3])
        sats.append(out[3:])
        if i < len(q_ref) - 1:
            s = ADVANCE(k, *s, *out[:3], h, nsub)
    return np.array(states), np.array(taus), np.array(sats)


@pytest.mark.parametrize("model", _models()[:2], ids=["table1", "subject"])
def test_compiled_loop_is_the_float_loop_bit_for_bit(model):
    from gonioflow.sim.integrate import substeps_for

    n = 120
    t = np.arange(n) * 0.02
    q = np.stack([0.4 * np.sin(2 * t), -0.8 + 0.6 * np.sin(3 * t), 1.5 + 0.3 * np.cos(t)], 1)
    dq, ddq = np.gradient(q, 0.02, axis=0), np.zeros_like(q)
    ctrl = ComputedTorqueController(model.scaled(mass=1.3), torque_limits_nm=(300, 90, 10))
    nsub = substeps_for(model)
    want = _python_loop(model, ctrl, q.tolist(), dq.tolist(), ddq.tolist(), nsub)
    p, m_code, use_v, use_g = jit.plan_vector(ctrl.plan)
    states, taus, demands = np.empty((n, 6)), np.empty((n, 3)), np.empty((n, 3))
    sats, compute = np.zeros((n, 3), dtype=bool), np.empty(n)
    end = jit.run_case(np.array(model.kernel_constants), 0.02 / nsub, nsub, p, m_code, use_v,
                       use_g, q, dq, ddq, False, True, np.empty((0, 2)), 0.0, 0.0, 0.0,
                       states, taus, sats, demands, compute, np.zeros(2, dtype=np.int64))
    assert end == (n - 1, jit.DONE, -1, 0)
    assert states.tobytes() == want[0].tobytes() and taus.tobytes() == want[1].tobytes()
    assert np.array_equal(sats, want[2]) and want[2].any()  # saturation was exercised
    assert (compute > 0).all() and (compute < 0.01).all()


def _numpy_model(model, q, dq):
    """The paper's equations 3-19 on numpy arrays: the transcription the model used to run."""
    L1, L2, L3 = model.lengths_m
    m1, m2, m3 = model.masses_kg
    q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2]
    q1p, q2p, q3p = dq[..., 0], dq[..., 1], dq[..., 2]
    c2, c3, c23 = np.cos(q2), np.cos(q3), np.cos(q2 + q3)
    s2, s3, s23 = np.sin(q2), np.sin(q3), np.sin(q2 + q3)
    M = np.stack([
        np.stack([m3 * L3 * (L1 * c23 + L2 * c3 + L3) + m2 * L2 * (L1 * c2 + L2)
                  + m3 * L2 * (L1 * c2 + L2 + L3 * c3) + m1 * L1 ** 2 + m2 * L1 * (L1 + L2 * c2)
                  + m3 * L1 * (L1 + L2 * c2 + L3 * c23),
                  m3 * L3 * (L2 * c3 + L3) + m2 * L2 ** 2 + m3 * L2 * (L2 + L3 * c3)
                  + m2 * L1 * L2 * c2 + m3 * L1 * (L2 * c2 + L3 * c23),
                  m3 * L3 ** 2 + m3 * L2 * L3 * c3 + m3 * L1 * L3 * c23], -1),
        np.stack([m3 * L3 * (L1 * c23 + L2 * c3 + L3) + m2 * L2 * (L1 * c2 + L2)
                  + m3 * L2 * (L1 * c2 + L2 + L3 * c3),
                  m3 * L3 * (L2 * c3 + L3) + m2 * L2 ** 2 + m3 * L2 * (L2 + L3 * c3),
                  m3 * L3 ** 2 + m3 * L2 * L3 * c3], -1),
        np.stack([m3 * L3 * (L1 * c23 + L2 * c3 + L3), m3 * L3 * (L2 * c3 + L3),
                  np.broadcast_to(m3 * L3 ** 2, c2.shape)], -1)], -2)
    V31 = m3 * L3 * (L1 * s23 * q1p ** 2 + L2 * s3 * (q1p + q2p) ** 2)
    V21 = (V31 + m2 * L1 * L2 * s2 * q1p ** 2
           + m3 * L2 * (L1 * s2 * q1p ** 2 - L3 * s3 * (q1p + q2p + q3p) ** 2))
    V11 = (V21 - m2 * L1 * L2 * s2 * (q1p + q2p) ** 2
           - m3 * L1 * (L2 * s2 * (q1p + q2p) ** 2 + L3 * s23 * (q1p + q2p + q3p) ** 2))
    V = np.stack([V11, V21, V31], -1)
    c1, c12, c123 = np.cos(q1), np.cos(q1 + q2), np.cos(q1 + q2 + q3)
    G = model.g * np.stack([
        m3 * L3 * c123 + m2 * L2 * c12 + m3 * L2 * c12 + m1 * L1 * c1 + m2 * L1 * c1
        + m3 * L1 * c1, m3 * L3 * c123 + m2 * L2 * c12 + m3 * L2 * c12, m3 * L3 * c123], -1)
    return M, V, G


@pytest.mark.parametrize("model", _models(), ids=lambda m: m.source[:20])
def test_model_api_matches_the_numpy_transcription(model):
    rng = np.random.default_rng(3)
    q, dq, tau = rng.normal(size=(3, 500, 3)) * np.array([[[2.0]], [[4.0]], [[100.0]]])
    M, V, G = _numpy_model(model, q, dq)
    scale = np.abs(M).max()
    np.testing.assert_allclose(model.mass_matrix(q), M, rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(model.coriolis(q, dq), V, rtol=1e-12, atol=1e-12 * np.abs(V).max())
    np.testing.assert_allclose(model.gravity(q), G, rtol=1e-12, atol=1e-12 * np.abs(G).max())
    rhs = tau - np.asarray(model.kfr) * dq - V - G
    acc = np.linalg.solve(M, rhs[..., None])[..., 0]
    np.testing.assert_allclose(model.forward_dynamics(q, dq, tau), acc, rtol=1e-10,
                               atol=1e-10 * np.abs(acc).max())
    for i in range(0, 500, 50):  # one state per call: the same numbers as the batch
        assert np.array_equal(model.mass_matrix(q[i]), model.mass_matrix(q)[i])
        assert np.array_equal(model.coriolis(q[i], dq[i]), model.coriolis(q, dq)[i])
        assert np.array_equal(model.gravity(q[i]), model.gravity(q)[i])
        assert np.array_equal(model.forward_dynamics(q[i], dq[i], tau[i]),
                              model.forward_dynamics(q, dq, tau)[i])
    # shapes (..., 3) and broadcasting as before
    assert model.mass_matrix(q.reshape(5, 100, 3)).shape == (5, 100, 3, 3)
    assert model.coriolis(q[0], dq).shape == (500, 3)
    assert model.forward_dynamics(q[:1], dq, tau[0]).shape == (500, 3)


@pytest.mark.parametrize("bad", [[0.0, math.nan, 1.0], [[0.0, 0.0, 0.0], [math.inf, 0, 0]]])
def test_model_api_refuses_non_finite_states_as_before(bad):
    m = NukawaModel.table1()
    arr = np.array(bad)
    for call in (lambda: m.mass_matrix(arr), lambda: m.gravity(arr),
                 lambda: m.coriolis(np.zeros_like(arr), arr),
                 lambda: m.forward_dynamics(arr, np.zeros_like(arr), np.zeros_like(arr))):
        with pytest.raises(SimInputError, match=r"(q|dq) must be finite"):
            call()
    with pytest.raises(SimInputError, match=r"shape \(3,\) or \(\.\.\., 3\)"):
        m.gravity(np.zeros(4))


# ---------------------------------------------------------------- one source (kernel.py)

def test_the_compiled_functions_are_the_kernels_own():
    # not copies: numba compiles kernel.py's functions (their source is kernel.py's)
    for name in ("accel", "advance", "ctc", "control"):
        assert getattr(jit, name).py_func is getattr(kernel, name), name
    assert kernel.build(math.cos, math.sin) == (kernel.accel, kernel.advance, kernel.ctc)
    assert jit.M_CODES is kernel.M_CODES


def test_jit_records_the_kernel_source_it_was_checked_against():
    # numba's cache of jit.py's loops does not see a change of kernel.py, whose code they
    # contain: jit.py records kernel.py's digest, and compiles without a cache when it differs
    import hashlib
    from pathlib import Path

    digest = hashlib.sha256(Path(kernel.__file__).read_bytes().replace(b"\r\n", b"\n"))
    assert jit.kernel_digest() == digest.hexdigest()
    assert jit.KERNEL_SHA256 == digest.hexdigest(), (
        f"kernel.py changed: set KERNEL_SHA256 in sim/jit.py to {digest.hexdigest()!r}")


def test_saturate_as_the_controllers_saturation():
    for lim in (5.0, math.inf):
        for t in (0.0, -0.0, 4.9, 5.0, -5.0, 5.1, -7.0, math.inf, -math.inf, math.nan):
            got = kernel.saturate(lim, t)
            clipped = not (-lim <= t <= lim)
            assert got[1] is clipped
            want = math.copysign(lim, t) if clipped else t
            assert got[0] == want or (math.isnan(want) and math.isnan(got[0]))


def _par(model):
    return kernel.model_parameters(model.lengths_m, model.masses_kg, model.g, model.kfr)


@pytest.mark.parametrize("model", _models(), ids=lambda m: m.source[:20])
def test_the_models_equations_in_python_are_the_compiled_ones_bit_for_bit(model):
    par = _par(model)
    assert np.array_equal(np.array(par), model._p)
    x = np.array(_states(300, seed=9))
    q, dq, tau = x[:, :3], x[:, 3:6], x[:, 6:]
    M, V, G = model.mass_matrix(q), model.coriolis(q, dq), model.gravity(q)
    acc = model.forward_dynamics(q, dq, tau)
    for i, (a, b, t) in enumerate(zip(q.tolist(), dq.tolist(), tau.tolist(), strict=True)):
        py_m = np.array(kernel.model_mass(par, a[1], a[2])).reshape(3, 3)
        py_v = np.array(kernel.model_coriolis(par, a[1], a[2], *b))
        py_g = np.array(kernel.model_gravity(par, *a))
        py_a = np.array(kernel.model_forward_dynamics(par, *a, *b, *t))
        assert py_m.tobytes() == M[i].tobytes() and py_v.tobytes() == V[i].tobytes()
        assert py_g.tobytes() == G[i].tobytes() and py_a.tobytes() == acc[i].tobytes()
        one = model.dynamics_terms(q[i], dq[i])  # the one-state compiled path too
        assert one[0].tobytes() == py_m.tobytes() and one[1].tobytes() == py_v.tobytes()
        assert one[2].tobytes() == py_g.tobytes()
        assert model.forward_dynamics(q[i], dq[i], tau[i]).tobytes() == py_a.tobytes()


def _pivoting_systems():
    """3x3 systems that take every pivot choice of partial pivoting, and their right sides."""
    rng = np.random.default_rng(21)
    systems = []
    for perm in ([0, 1, 2], [1, 0, 2], [2, 1, 0], [1, 2, 0], [2, 0, 1], [0, 2, 1]):
        for _ in range(30):
            a = rng.normal(size=(3, 3)) + np.diag([6.0, 4.0, 2.0])  # rows by pivot size
            systems.append((a[perm], rng.normal(size=3)))
    systems.append((np.array([[2.0, 1.0, 0.0], [-2.0, 3.0, 1.0], [2.0, 0.0, 5.0]]),
                    np.array([1.0, 2.0, 3.0])))  # ties in |a_i1|: the first is the pivot
    systems.append((np.array([[1e-18, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
                    np.array([1.0, 2.0, 3.0])))  # without pivoting: 1/1e-18, all lost
    return systems


def test_solve3_is_partial_pivoting_compiled_or_not():
    from numba import njit

    compiled = njit(kernel.solve3)  # what jit.py's model functions run
    for a, b in _pivoting_systems():
        args = (*a.ravel().tolist(), *b.tolist())
        x = kernel.solve3(*args)
        assert compiled(*args) == x
        want = np.linalg.solve(a, b)
        np.testing.assert_allclose(x, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
