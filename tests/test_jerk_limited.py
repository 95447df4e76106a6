"""Jerk-limited following: property tests over random references and limits."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from gonioflow.trajectories.jerk_limited import (
    jerk_limited_reference,
    state_to_state,
    verify_limits,
)
from gonioflow.trajectories.limits import KinematicLimits

DT = 0.02


def _smooth_reference(seed: int, n: int, amplitude: float, freq_hz: float):
    """Rest-to-rest sums of sinusoids (raised-cosine windowed), with analytic derivatives."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    span = t[-1]
    q = np.zeros((n, 3))
    dq = np.zeros((n, 3))
    ddq = np.zeros((n, 3))
    for k in range(3):
        f = freq_hz * rng.uniform(0.3, 1.0)
        a = amplitude * rng.uniform(-1, 1)
        # a (1 - cos(w t)) with w = 2 pi m / span: at rest at both ends
        m = max(1, int(round(f * span)))
        w = 2 * np.pi * m / span
        q[:, k] = a * (1 - np.cos(w * t)) + rng.uniform(-1, 1)
        dq[:, k] = a * w * np.sin(w * t)
        ddq[:, k] = a * w * w * np.cos(w * t)
    return t, q, dq, ddq


@settings(max_examples=60, deadline=None)
@example(seed=1362, n=195, amplitude=0.27623199568706214, freq_hz=1.25,
         vmax=1.9554665103808857, amax=11.0, jmax=30.071139671847934)  # ruckig's solver corner
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(10, 400),
    amplitude=st.floats(0.01, 2.0),
    freq_hz=st.floats(0.05, 3.0),
    vmax=st.floats(0.2, 4.0),
    amax=st.floats(0.5, 20.0),
    jmax=st.floats(2.0, 200.0),
)
def test_every_output_sample_is_within_its_limits(seed, n, amplitude, freq_hz, vmax, amax, jmax):
    _, q, dq, ddq = _smooth_reference(seed, n, amplitude, freq_hz)
    lim = KinematicLimits(np.full(3, vmax), np.full(3, amax), np.full(3, jmax))
    rest = np.random.default_rng(seed + 1).uniform(-1, 1, 3)
    ref = jerk_limited_reference(q, dq, ddq, dt_s=DT, limits=lim, rest_rad=rest)
    # independent check of the written samples: finite differences
    v = np.diff(ref.q_rad, axis=0) / DT
    a = np.diff(ref.q_rad, 2, axis=0) / DT ** 2
    j = np.diff(ref.q_rad, 3, axis=0) / DT ** 3
    assert np.all(np.abs(v) <= vmax * (1 + 1e-6) + 1e-12)
    assert np.all(np.abs(a) <= amax * (1 + 1e-6) + 1e-12)
    assert np.all(np.abs(j) <= jmax * (1 + 1e-6) + 1e-12)
    # the reported states too
    assert np.all(np.abs(ref.dq_rad_s) <= vmax * (1 + 1e-9))
    assert np.all(np.abs(ref.ddq_rad_s2) <= amax * (1 + 1e-9))
    # starts and ends at rest, at the rest pose
    np.testing.assert_allclose(ref.q_rad[[0, -1]], [rest, rest], atol=1e-12)
    assert np.all(ref.dq_rad_s[[0, -1]] == 0) and np.all(ref.ddq_rad_s2[[0, -1]] == 0)
    assert verify_limits(ref.q_rad, dt_s=DT, limits=lim)["ok"]


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(300, 900))
def test_a_reference_inside_the_limits_comes_out_unchanged(seed, n):
    # slow, small movements (at least 6 s, one to two cycles): inside the default limits
    _, q, dq, ddq = _smooth_reference(seed, n, amplitude=0.2, freq_hz=0.1)
    assert np.abs(dq).max() < 0.5 and np.abs(ddq).max() < 1.0
    ref = jerk_limited_reference(q, dq, ddq, dt_s=DT, limits=KinematicLimits(),
                                 rest_rad=np.zeros(3))
    got = ref.q_rad[ref.follow_slice]
    assert np.abs(got - q).max() < 2e-3  # rad: about 0.1 deg


def test_state_to_state_is_time_optimal_on_a_known_case():
    # one joint, 1 rad at vmax 1.5, amax 6, jmax 60: the jerk-limited time-optimal profile reaches
    # vmax (needs 1.5/6 + 6/60 = 0.35 s of acceleration, covering 0.525 rad each way): duration
    # = 2 * 0.35 + (1 - 2 * 0.2625) / 1.5 = 1.0167 s -> 51 periods (rounded up to a whole period)
    q, dq, _ = state_to_state(np.zeros(3), np.array([1.0, 0.0, 0.0]), dt_s=DT,
                              limits=KinematicLimits())
    assert q.shape[0] - 1 == 51
    assert np.abs(dq[:, 0]).max() == pytest.approx(1.5, rel=0.02)
