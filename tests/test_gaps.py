"""Gap filling: known gaps cut out of a known smooth signal come back close to the truth."""

from __future__ import annotations

import numpy as np
import pytest

from gonioflow.filters import FilterInputError, LongGapError, fill_gaps
from gonioflow.recording import Channel, Device

FS = 1000.0


def truth(t):
    return (30 * np.sin(2 * np.pi * 0.3 * t) + 10 * np.sin(2 * np.pi * 1.1 * t + 1)
            + 5 * np.sin(2 * np.pi * 2.0 * t + 2))


def truth_d2_max():
    # bound on |x''| of truth(): sum of A (2 pi f)^2
    return 30 * (2 * np.pi * 0.3) ** 2 + 10 * (2 * np.pi * 1.1) ** 2 + 5 * (2 * np.pi * 2.0) ** 2


GAPS = [(1000, 1), (2000, 5), (3000, 20), (4000, 13), (4025, 3), (9990, 8)]  # (first row, size)


def cut(n=10_000, gaps=GAPS):
    idx = np.arange(n)
    drop = np.concatenate([np.arange(s, s + m) for s, m in gaps])
    return np.setdiff1d(idx, drop), drop


def test_short_gaps_filled_close_to_truth_and_reported():
    t = np.arange(10_000) / FS
    x = truth(t)
    keep, drop = cut()
    out = fill_gaps(keep, x[keep], fs_hz=FS)
    assert len(out.segments) == 1 and out.split_at_s == []
    seg = out.segments[0]
    assert seg.start_index == 0 and seg.n_samples == 10_000
    np.testing.assert_array_equal(seg.x[keep], x[keep])           # real samples untouched
    # linear interpolation across the longest gap (20 missing, h = 21 samples) may be off by
    # h^2/8 max|x''| = 0.075 deg here; the local cubic must do at least 50 times better
    linear_bound = (21 / FS) ** 2 / 8 * truth_d2_max()
    err = np.abs(seg.x[drop] - x[drop])
    assert err.max() < linear_bound / 50
    assert err.max() < 1.5e-3
    assert [(g.time_s, g.n_samples) for g in out.filled] == [
        (s / FS, m) for s, m in GAPS
    ]
    assert [g.duration_s for g in out.filled] == [m / FS for _, m in GAPS]


def test_noise_in_the_fill_is_below_the_noise_of_the_data():
    # 300 noise realisations at once (as 300 channels), so the RMS is a stable estimate
    rng = np.random.default_rng(4)
    t = np.arange(10_000) / FS
    sigma = 0.05
    x = truth(t)[:, None] + rng.normal(0, sigma, (t.size, 300))
    keep, drop = cut()
    filled = fill_gaps(keep, x[keep], fs_hz=FS).segments[0].x[drop]
    rms = np.sqrt(np.mean((filled - truth(t)[drop][:, None]) ** 2))
    # linear interpolation between the two noisy neighbours, for comparison (about 0.8 sigma
    # from noise alone: sqrt(mean((1-u)^2 + u^2)) = sqrt(2/3))
    linear = np.column_stack([np.interp(drop, keep, x[keep, c]) for c in range(300)])
    rms_linear = np.sqrt(np.mean((linear - truth(t)[drop][:, None]) ** 2))
    assert rms < 0.65 * sigma
    assert rms < 0.75 * rms_linear


def test_several_channels_at_once_match_one_by_one():
    t = np.arange(5000) / FS
    x = np.column_stack([truth(t), 2 * truth(t + 0.1) + 5])
    keep, _ = cut(5000, [(1000, 4), (3000, 15)])
    both = fill_gaps(keep, x[keep], fs_hz=FS).segments[0].x
    for c in range(2):
        one = fill_gaps(keep, x[keep, c], fs_hz=FS).segments[0].x
        np.testing.assert_allclose(both[:, c], one, rtol=1e-12, atol=1e-12)


def test_limit_is_inclusive_20_samples_at_1_khz():
    keep, _ = cut(3000, [(1000, 20)])
    fill_gaps(keep, np.zeros(keep.size), fs_hz=FS)                # exactly 20 ms: filled
    keep, _ = cut(3000, [(1000, 21)])
    with pytest.raises(LongGapError):
        fill_gaps(keep, np.zeros(keep.size), fs_hz=FS)


def test_long_gap_raises_with_its_time_and_duration():
    keep, _ = cut(5000, [(700, 3), (2500, 100), (4000, 50)])
    message = r"100 dropped samples \(0\.100 s\) at t = 2\.500 s"
    with pytest.raises(LongGapError, match=message) as e:
        fill_gaps(keep, np.zeros(keep.size), fs_hz=FS)
    assert e.value.time_s == pytest.approx(2.5)
    assert e.value.duration_s == pytest.approx(0.1)
    assert e.value.n_samples == 100
    assert "split=True" in str(e.value)
    assert isinstance(e.value, FilterInputError) and isinstance(e.value, ValueError)


def test_split_gives_the_right_segments():
    t = np.arange(5000) / FS
    x = truth(t)
    keep, _ = cut(5000, [(700, 3), (2500, 100), (4000, 50), (4500, 2)])
    out = fill_gaps(keep, x[keep], fs_hz=FS, split=True)
    assert [(s.start_index, s.n_samples) for s in out.segments] == [
        (0, 2500), (2600, 1400), (4050, 950)]
    assert out.split_at_s == [2.5, 4.0]
    assert [(g.time_s, g.n_samples) for g in out.filled] == [(0.7, 3), (4.5, 2)]
    for seg in out.segments:
        ts = seg.time_s(FS)
        np.testing.assert_allclose(seg.x, truth(ts), atol=1e-3)


def test_with_a_devices_sample_index_and_time_base():
    # the recording's own gap report and fill_gaps agree on where the gap is
    idx = np.array([0, 1, 2, 3, 7, 8, 9, 10, 11, 12, 13, 14])
    dev = Device(name="d", family="biosignalsplux", sampling_rate_hz=1000.0,
                 channels=[Channel(1, "knee", "GONIO", 16)],
                 samples=(32768 + 10 * idx)[:, None], sample_index=idx)
    out = fill_gaps(dev.sample_index, dev.samples, fs_hz=dev.sampling_rate_hz)
    gap = dev.gaps[0]
    assert out.filled[0].time_s == pytest.approx(gap.time_s + 1 / 1000)
    assert out.filled[0].n_samples == gap.dropped
    np.testing.assert_allclose(out.segments[0].x[:, 0], 32768 + 10 * np.arange(15), atol=1e-9)


def test_gap_near_the_start_with_few_samples_on_one_side():
    idx = np.array([0, 5, 6, 7, 8, 9, 10, 11, 12])
    out = fill_gaps(idx, 2.0 * idx + 1, fs_hz=FS)                 # a line: any fit is exact
    np.testing.assert_allclose(out.segments[0].x, 2.0 * np.arange(13) + 1, atol=1e-9)


def test_nothing_to_fill_and_empty():
    out = fill_gaps(np.arange(5), np.arange(5.0), fs_hz=FS)
    assert out.filled == [] and out.segments[0].x.tolist() == [0, 1, 2, 3, 4]
    assert fill_gaps(np.zeros(0, dtype=np.int64), np.zeros(0), fs_hz=FS).segments == []
    keep, _ = cut(100, [(50, 1)])
    with pytest.raises(LongGapError):                     # max_gap_s=0: every gap is long
        fill_gaps(keep, np.zeros(keep.size), fs_hz=FS, max_gap_s=0)


def test_refusals():
    with pytest.raises(FilterInputError, match="row 2 has 1 after 1"):
        fill_gaps(np.array([0, 1, 1, 2]), np.zeros(4), fs_hz=FS)
    with pytest.raises(FilterInputError, match="row 2 has 0 after 5"):
        fill_gaps(np.array([0, 5, 0]), np.zeros(3), fs_hz=FS)
    with pytest.raises(FilterInputError, match="integers"):
        fill_gaps(np.array([0.0, 1.0]), np.zeros(2), fs_hz=FS)
    with pytest.raises(FilterInputError, match="shape"):
        fill_gaps(np.arange(4), np.zeros(5), fs_hz=FS)
    with pytest.raises(FilterInputError, match="index 2"):
        fill_gaps(np.arange(4), np.array([0, 1, np.nan, 3]), fs_hz=FS)
    with pytest.raises(FilterInputError, match="max_gap_s"):
        fill_gaps(np.arange(4), np.zeros(4), fs_hz=FS, max_gap_s=-1)
    with pytest.raises(FilterInputError, match="fs_hz"):
        fill_gaps(np.arange(4), np.zeros(4), fs_hz=0)
