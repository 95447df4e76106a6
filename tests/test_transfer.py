"""PLUX's nominal GONIO transfer function against the datasheet's own numbers."""

from __future__ import annotations

import numpy as np
import pytest

from gonioflow.ingest.transfer import (
    nominal_counts_per_deg,
    nominal_gonio_counts,
    nominal_gonio_deg,
)


def test_datasheet_figures():
    # ANG = ((VCC / (2^n - 1)) * ADC - VCC/2) / ((VCC/2) * 606e-5), VCC = 3 V
    assert nominal_counts_per_deg(resolution_bits=16) == pytest.approx(198.57, abs=0.01)
    assert float(nominal_gonio_deg(65535 / 2)) == pytest.approx(0.0, abs=1e-12)
    # full scale: (VCC/2) / ((VCC/2) * 606e-5) = 1 / 606e-5 degrees
    assert float(nominal_gonio_deg(65535)) == pytest.approx(1 / 606e-5)
    assert float(nominal_gonio_deg(4095, resolution_bits=12)) == pytest.approx(1 / 606e-5)


def test_inverse_round_trip():
    angles = np.linspace(-150, 150, 61)
    for bits in (8, 12, 16):
        back = nominal_gonio_deg(nominal_gonio_counts(angles, resolution_bits=bits),
                                 resolution_bits=bits)
        np.testing.assert_allclose(back, angles, atol=1e-9)


def test_slope_is_the_nominal_gain():
    counts = nominal_gonio_counts(np.array([10.0, 11.0]))
    assert counts[1] - counts[0] == pytest.approx(nominal_counts_per_deg(resolution_bits=16))
