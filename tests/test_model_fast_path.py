"""NukawaModel's one-state fast path: the batch's numbers, the Lagrange model's, the refusals.

One state (an ndarray of dtype float64 and shape ``(3,)``, any strides) takes a path of its
own through ``mass_matrix``, ``coriolis``, ``gravity``, ``forward_dynamics`` and
``dynamics_terms`` (cheap checks, the compiled arithmetic's machine code called directly on the
arrays as they are); everything else takes the general path (the compiled batch). These
tests hold the fast path to the general one bit for bit, to the independent
Lagrangian formulation (:mod:`gonioflow.sim.lagrange`), and to the same refusals.
"""
# ruff: noqa: N806  (physics notation: M, V, G as in the paper)

from __future__ import annotations

import copy
import math
import pickle
import re
import warnings

import numpy as np
import pytest

from gonioflow.sim import NukawaModel, SimInputError, jit
from gonioflow.sim.lagrange import lagrange_forward_dynamics, lagrange_terms


def _models() -> list[NukawaModel]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # DesignRangeWarning: a subject outside the range
        return [NukawaModel.table1(), NukawaModel.from_subject(height_m=1.44, mass_kg=50),
                NukawaModel.from_subject(height_m=1.9, mass_kg=100, sex="male"),
                NukawaModel.table1().scaled(mass=0.3, length=1.4)]


MODELS = _models()
IDS = [m.source[:24] for m in MODELS]


def _states(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random ``q, dq, tau`` ``(n, 3)``, one in ten with large angles (argument reduction)."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-math.pi, math.pi, (n, 3))
    q[: n // 10] *= 1e3
    return q, rng.uniform(-8.0, 8.0, (n, 3)), rng.normal(0.0, 100.0, (n, 3))


def _singles(model: NukawaModel, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> dict:
    """Every method called on one state at a time (rows of C arrays: float64 ``(3,)``)."""
    terms = [model.dynamics_terms(a, b) for a, b in zip(q, dq, strict=True)]
    return {"M": np.array([model.mass_matrix(a) for a in q]),
            "V": np.array([model.coriolis(a, b) for a, b in zip(q, dq, strict=True)]),
            "G": np.array([model.gravity(a) for a in q]),
            "FD": np.array([model.forward_dynamics(a, b, t)
                            for a, b, t in zip(q, dq, tau, strict=True)]),
            "terms M": np.array([t[0] for t in terms]), "terms V": np.array([t[1] for t in terms]),
            "terms G": np.array([t[2] for t in terms])}


@pytest.mark.parametrize("model", MODELS, ids=IDS)
def test_one_state_gives_the_batch_numbers_bit_for_bit(model):
    q, dq, tau = _states(300, seed=17)
    assert q[0].shape == (3,) and q[0].dtype == np.float64  # the fast path's input
    one = _singles(model, q, dq, tau)
    batch = {"M": model.mass_matrix(q), "V": model.coriolis(q, dq), "G": model.gravity(q),
             "FD": model.forward_dynamics(q, dq, tau)}
    for key in ("M", "V", "G", "FD"):
        assert np.array_equal(one[key], batch[key]), key
    for key in ("M", "V", "G"):
        assert np.array_equal(one[f"terms {key}"], batch[key]), key


@pytest.mark.parametrize("model", MODELS, ids=IDS)
def test_one_state_matches_the_lagrange_model(model):
    q, dq, tau = _states(40, seed=3)
    one = _singles(model, q, dq, tau)
    for i in range(len(q)):
        M, V, G = lagrange_terms(model, q[i], dq[i])
        acc = lagrange_forward_dynamics(model, q[i], dq[i], tau[i])
        for key, ref in (("M", M), ("V", V), ("G", G), ("FD", acc), ("terms M", M),
                         ("terms V", V), ("terms G", G)):
            scale = max(float(np.abs(ref).max()), 1.0)
            np.testing.assert_allclose(one[key][i], ref, rtol=0, atol=1e-12 * scale,
                                       err_msg=f"{key}, state {i}")


def _methods(model: NukawaModel, q, dq, tau) -> dict:
    """``mass_matrix``, ``coriolis``, ``gravity``, ``forward_dynamics`` and ``dynamics_terms``."""
    M, V, G = model.dynamics_terms(q, dq)
    return {"M": model.mass_matrix(q), "V": model.coriolis(q, dq), "G": model.gravity(q),
            "FD": model.forward_dynamics(q, dq, tau), "terms M": M, "terms V": V, "terms G": G}


def _assert_same(got: dict, want: dict, name: str) -> None:
    for key in got:
        assert np.array_equal(got[key], want[key.removeprefix("terms ")]), (name, key)


class _Sub(np.ndarray):
    """An ndarray subclass (the fast path takes plain arrays only)."""


def _other_forms(x: np.ndarray) -> dict:
    """The same three numbers in other forms.

    The float64 arrays (strided, read-only, misaligned) take the fast path as they are; the
    rest (lists, float32, big-endian, a subclass) the general one.
    """
    strided = np.empty(6)
    strided[::2] = x
    readonly = x.copy()
    readonly.flags.writeable = False
    raw = np.zeros(3 * 8 + 1, dtype=np.uint8)
    misaligned = np.frombuffer(raw.data, dtype=np.float64, count=3, offset=1)
    misaligned = misaligned if misaligned.flags.writeable else misaligned.copy()
    misaligned[:] = x
    return {"list": x.tolist(), "tuple": tuple(x.tolist()), "float32": x.astype(np.float32),
            "strided": strided[::2], "readonly": readonly, "misaligned": misaligned,
            "big-endian": x.astype(">f8"), "subclass": x.view(_Sub),
            "0-d items": [np.float64(v) for v in x]}


def test_inputs_the_fast_path_does_not_take_give_the_same_numbers():
    m = NukawaModel.table1()
    q, dq, tau = np.array([0.4, -1.1, 0.9]), np.array([1.5, -2.0, 3.0]), np.array([5.0, -3, 1])
    q32 = q.astype(np.float32).astype(np.float64)  # the values a float32 array holds
    want = {"M": m.mass_matrix(q), "V": m.coriolis(q, dq), "G": m.gravity(q),
            "FD": m.forward_dynamics(q, dq, tau)}
    want32 = {"M": m.mass_matrix(q32), "V": m.coriolis(q32, dq), "G": m.gravity(q32),
              "FD": m.forward_dynamics(q32, dq, tau)}
    for name, x in _other_forms(q).items():
        _assert_same(_methods(m, x, dq, tau), want32 if name == "float32" else want, name)
    for name, x in _other_forms(dq).items():  # dq and tau in the other forms too
        if name != "float32":
            assert np.array_equal(m.coriolis(q, x), want["V"]), name
            assert np.array_equal(m.forward_dynamics(q, x, tau), want["FD"]), name
    for name, x in _other_forms(tau).items():
        if name != "float32":
            assert np.array_equal(m.forward_dynamics(q, dq, x), want["FD"]), name
    assert np.array_equal(m.gravity(np.arange(3)), m.gravity(np.arange(3.0)))  # int64


def test_one_row_and_broadcast_shapes_are_kept():
    m = NukawaModel.table1()
    q, dq = np.array([0.4, -1.1, 0.9]), np.array([1.5, -2.0, 3.0])
    assert m.mass_matrix(q[None]).shape == (1, 3, 3)
    assert m.gravity(q[None]).shape == (1, 3)
    assert m.coriolis(q, np.stack([dq, 2 * dq])).shape == (2, 3)
    M, V, G = m.dynamics_terms(np.stack([q, q]), dq)
    assert (M.shape, V.shape, G.shape) == ((2, 3, 3), (2, 3), (2, 3))
    assert np.array_equal(M[1], m.mass_matrix(q)) and np.array_equal(V[1], m.coriolis(q, dq))
    assert np.array_equal(G[0], m.gravity(q))


def test_outputs_are_fresh_writable_arrays():
    m = NukawaModel.table1()
    q, dq, tau = np.array([0.4, -1.1, 0.9]), np.array([1.5, -2.0, 3.0]), np.ones(3)
    for call in (lambda: m.mass_matrix(q), lambda: m.coriolis(q, dq), lambda: m.gravity(q),
                 lambda: m.forward_dynamics(q, dq, tau), lambda: m.dynamics_terms(q, dq)[0],
                 lambda: m.dynamics_terms(q, dq)[2]):
        a = call()
        kept = a.copy()
        assert a.flags.writeable
        a[...] = np.nan  # the caller's to change: the next call does not see it
        b = call()
        assert np.array_equal(b, kept) and not np.shares_memory(a, b)
    assert np.array_equal(q, [0.4, -1.1, 0.9]) and np.array_equal(dq, [1.5, -2.0, 3.0])


def test_models_copied_or_unpickled_take_the_fast_path_with_the_same_numbers():
    # the fast path calls compiled code for the parameter array's type directly: every model's
    # array must be of that type (float64, C-contiguous, writable, aligned), however made
    q, dq = np.array([0.4, -1.1, 0.9]), np.array([1.5, -2.0, 3.0])
    for model in MODELS:
        for other in (pickle.loads(pickle.dumps(model)), copy.deepcopy(model),
                      NukawaModel(model.lengths_m, model.subject_masses_kg,
                                  model.robot_masses_kg, model.g, model.kfr)):
            assert jit.gravity.typeof_pyval(other._p) == jit.gravity.typeof_pyval(np.zeros(10))
            assert np.array_equal(other.mass_matrix(q), model.mass_matrix(q))
            assert np.array_equal(other.coriolis(q, dq), model.coriolis(q, dq))
            assert np.array_equal(other.gravity(q), model.gravity(q))


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("joint", [0, 1, 2])
def test_one_state_refusals_name_the_argument_and_its_values(value, joint):
    m = NukawaModel.table1()
    good = np.array([0.4, -1.1, 0.9])
    bad = good.copy()
    bad[joint] = value

    def refused(name):
        return pytest.raises(SimInputError,
                             match="^" + re.escape(f"{name} must be finite, got {bad.tolist()}"))

    with refused("q"):
        m.mass_matrix(bad)  # even q1, which M does not use
    with refused("q"):
        m.gravity(bad)
    with refused("q"):
        m.coriolis(bad, good)
    with refused("dq"):
        m.coriolis(good, bad)
    with refused("q"):
        m.forward_dynamics(bad, good, good)
    with refused("dq"):
        m.forward_dynamics(good, bad, good)
    with refused("tau"):
        m.forward_dynamics(good, good, bad)
    with refused("q"):
        m.dynamics_terms(bad, good)
    with refused("dq"):
        m.dynamics_terms(good, bad)


@pytest.mark.parametrize("shape", [(), (2,), (4,), (3, 2)])
def test_shape_refusals_as_before(shape):
    m = NukawaModel.table1()
    x = np.zeros(shape)
    ok = np.zeros(3)
    msg = re.escape(f"must have shape (3,) or (..., 3), got {shape}")
    for call in (lambda: m.mass_matrix(x), lambda: m.gravity(x), lambda: m.coriolis(x, ok),
                 lambda: m.coriolis(ok, x), lambda: m.forward_dynamics(ok, ok, x),
                 lambda: m.dynamics_terms(x, ok), lambda: m.dynamics_terms(ok, x)):
        with pytest.raises(SimInputError, match=msg):
            call()


def _float64_layouts(x: np.ndarray) -> dict:
    """``x`` (3,) as float64 ndarrays of every layout the fast path takes as it is."""
    strided = np.empty(9)
    strided[::3] = x
    backwards = x[::-1].copy()[::-1]
    fortran = np.asfortranarray(np.stack([x, x + 1.0], axis=1))
    readonly = np.array(x)
    readonly.flags.writeable = False
    misaligned = np.frombuffer(bytearray(3 * 8 + 3), dtype=np.float64, count=3, offset=3)
    misaligned[:] = x
    return {"contiguous": x, "strided": strided[::3], "negative strides": backwards,
            "column of a Fortran array": fortran[:, 0], "read-only": readonly,
            "misaligned": misaligned,
            "read-only strided": np.lib.stride_tricks.as_strided(strided, (3,), (24,),
                                                                writeable=False)}


def test_every_float64_layout_gives_the_contiguous_numbers():
    m = NukawaModel.table1()
    q, dq, tau = np.array([0.4, -1.1, 0.9]), np.array([1.5, -2.0, 3.0]), np.array([5.0, -3, 1])
    want = {"M": m.mass_matrix(q), "V": m.coriolis(q, dq), "G": m.gravity(q),
            "FD": m.forward_dynamics(q, dq, tau)}
    lq, ldq, ltau = _float64_layouts(q), _float64_layouts(dq), _float64_layouts(tau)
    assert not lq["misaligned"].flags.aligned and lq["negative strides"].strides == (-8,)
    for name in lq:
        a, b, t = lq[name], ldq[name], ltau[name]
        assert a.dtype == np.float64 and a.shape == (3,) and np.array_equal(a, q), name
        _assert_same(_methods(m, a, b, t), want, name)
        assert np.array_equal(m.coriolis(q, b), want["V"]), name  # mixed layouts
        assert np.array_equal(m.forward_dynamics(q, dq, t), want["FD"]), name
    # a stride of zero: one value three times, as its contiguous copy
    same = np.broadcast_to(np.array([0.7]), (3,))
    assert same.strides == (0,)
    assert np.array_equal(m.gravity(same), m.gravity(same.copy()))
    assert np.array_equal(m.dynamics_terms(same, same)[1], m.coriolis(same.copy(), same.copy()))


@pytest.mark.parametrize("layout", ["strided", "negative strides", "read-only", "misaligned"])
def test_refusals_of_other_layouts_name_the_argument_and_its_values(layout):
    m = NukawaModel.table1()
    good = np.array([0.4, -1.1, 0.9])
    for joint in range(3):
        values = good.copy()
        values[joint] = math.nan
        bad = _float64_layouts(values)[layout]
        msg = "^" + re.escape(f"must be finite, got {bad.tolist()}")
        for call, args, name in ((m.mass_matrix, (bad,), "q"), (m.gravity, (bad,), "q"),
                                 (m.coriolis, (good, bad), "dq"),
                                 (m.dynamics_terms, (bad, good), "q"),
                                 (m.forward_dynamics, (good, good, bad), "tau")):
            with pytest.raises(SimInputError, match=msg.replace("^", "^" + name + " ")):
                call(*args)
        # the output of a refused call is not returned, and the next call is right again
        assert np.array_equal(m.gravity(_float64_layouts(good)[layout]), m.gravity(good))


def test_machine_code_of_one_state_writes_nothing_when_refusing():
    # jit.one_state's functions return False before writing when an input is not finite
    m = NukawaModel.table1()
    mass, coriolis, gravity, terms, forward = jit.one_state(m._p)
    q, bad = np.array([0.4, -1.1, 0.9]), np.array([0.0, math.inf, 0.0])
    outs = [np.full((3, 3), 7.0), np.full(3, 7.0), np.full(3, 7.0)]
    assert mass(m._p, bad, outs[0]) is False and coriolis(m._p, q, bad, outs[1]) is False
    assert gravity(m._p, bad, outs[2]) is False
    assert terms(m._p, q, bad, *outs) is False and forward(m._p, q, q, bad, outs[1]) is False
    assert all((o == 7.0).all() for o in outs)
    assert gravity(m._p, q, outs[2]) is True and np.array_equal(outs[2], m.gravity(q.tolist()))
