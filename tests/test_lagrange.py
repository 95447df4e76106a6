"""The second formulation: Lagrange's equations by automatic differentiation of T and U."""
# ruff: noqa: N806  (physics notation: M, C, L1..L3 as in the paper)

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from gonioflow.sim import DesignRangeWarning, NukawaModel
from gonioflow.sim.lagrange import (
    Dual,
    christoffel_symbols,
    cos,
    kinetic_energy,
    lagrange_forward_dynamics,
    lagrange_terms,
    mass_matrix_derivatives,
    potential_energy,
    sin,
)

RNG = np.random.default_rng(7)


def test_dual_numbers_differentiate_exactly():
    # f(x) = x^2 sin(x) - 3 cos(x): f' = 2x sin x + x^2 cos x + 3 sin x
    def f(x):
        return x * x * sin(x) - 3 * cos(x)

    x0 = 0.7
    d = f(Dual(x0, 1.0))
    assert d.a == pytest.approx(x0 ** 2 * math.sin(x0) - 3 * math.cos(x0), abs=1e-15)
    assert d.b == pytest.approx(2 * x0 * math.sin(x0) + x0 ** 2 * math.cos(x0)
                                + 3 * math.sin(x0), abs=1e-14)
    # nested: f'' = 2 sin x + 4x cos x - x^2 sin x + 3 cos x
    dd = f(Dual(Dual(x0, 1.0), Dual(1.0, 0.0)))
    assert dd.b.b == pytest.approx(2 * math.sin(x0) + 4 * x0 * math.cos(x0)
                                   - x0 ** 2 * math.sin(x0) + 3 * math.cos(x0), abs=1e-14)
    assert (1.0 - Dual(2.0, 3.0)).b == -3.0 and (-Dual(2.0, 3.0)).a == -2.0


def random_state(speed=10.0):
    return RNG.uniform(-math.pi, math.pi, 3), RNG.uniform(-speed, speed, 3)


@pytest.mark.parametrize("model", [
    NukawaModel.table1(),
    NukawaModel((0.42, 0.44, 0.07), (10.3, 3.4, 0.9), (19.0, 9.0, 11.0), kfr=(10, 20, 5)),
], ids=["table1", "subject-like"])
def test_the_two_formulations_agree_at_random_states(model):
    worst = {"M": 0.0, "V": 0.0, "G": 0.0, "qdd": 0.0}
    for _ in range(150):
        q, dq = random_state()
        tau = RNG.uniform(-700, 700, 3)
        M, V, G = lagrange_terms(model, q, dq)
        worst["M"] = max(worst["M"], np.abs(M - model.mass_matrix(q)).max())
        worst["V"] = max(worst["V"], np.abs(V - model.coriolis(q, dq)).max())
        worst["G"] = max(worst["G"], np.abs(G - model.gravity(q)).max())
        a = lagrange_forward_dynamics(model, q, dq, tau)
        b = model.forward_dynamics(q, dq, tau)
        worst["qdd"] = max(worst["qdd"], np.abs(a - b).max() / max(1.0, np.abs(b).max()))
    # N m, kg m^2, and relative for qdd (|qdd| reaches 1e4 rad/s^2 at the light foot)
    assert max(worst.values()) < 1e-9, worst


def test_subject_model_agrees_too():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DesignRangeWarning)
        model = NukawaModel.from_subject(height_m=1.5, mass_kg=95, sex="male")
    for _ in range(20):
        q, dq = random_state()
        M, V, G = lagrange_terms(model, q, dq)
        np.testing.assert_allclose(M, model.mass_matrix(q), rtol=0, atol=1e-10)
        np.testing.assert_allclose(V, model.coriolis(q, dq), rtol=0, atol=1e-9)
        np.testing.assert_allclose(G, model.gravity(q), rtol=0, atol=1e-9)


def test_energies_match_the_models():
    m = NukawaModel.table1()
    for _ in range(50):
        q, dq = random_state()
        assert kinetic_energy(m, q, dq) == pytest.approx(float(m.kinetic_energy(q, dq)),
                                                         rel=1e-12, abs=1e-12)
        assert potential_energy(m, q) == pytest.approx(float(m.potential_energy(q)),
                                                       rel=1e-12, abs=1e-10)


def test_mass_matrix_derivatives_by_ad_and_by_finite_differences():
    m = NukawaModel.table1()
    h = 1e-4
    for _ in range(10):
        q, _ = random_state()
        D = mass_matrix_derivatives(m, q)
        for i in range(3):
            e = np.zeros(3)
            e[i] = h
            fd = (m.mass_matrix(q + e) - m.mass_matrix(q - e)) / (2 * h)
            np.testing.assert_allclose(D[i], fd, rtol=0, atol=1e-7)


def test_christoffel_symbols_give_v_and_skew_symmetry():
    m = NukawaModel.table1()
    for _ in range(30):
        q, dq = random_state()
        gamma = christoffel_symbols(m, q)
        C = np.einsum("ijk,i->kj", gamma, dq)
        np.testing.assert_allclose(C @ dq, m.coriolis(q, dq), rtol=0, atol=1e-9)
        Mdot = np.einsum("ikj,i->kj", mass_matrix_derivatives(m, q), dq)
        N = Mdot - 2 * C
        assert np.abs(N + N.T).max() < 1e-10
