"""Butterworth design and correction, streaming vs offline, cutoff criteria."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from wheelchair_ros.analysis import filters
from wheelchair_ros.analysis.errors import FilterDesignError

FS = 120.0


@pytest.mark.parametrize("cutoff", [6.0, 12.0, 30.0])
def test_zero_lag_filter_is_minus_3db_at_the_requested_cutoff(cutoff):
    d = filters.design_lowpass(FS, cutoff, passes=2)
    _, h = signal.sosfreqz(d.sos, worN=[cutoff], fs=FS)
    assert abs(h[0]) ** 4 == pytest.approx(0.5, rel=1e-9)   # two passes: |H|^2 each
    assert d.effective_order == 4 and d.design_cutoff > cutoff
    causal = filters.design_lowpass(FS, cutoff, passes=1)
    _, hc = signal.sosfreqz(causal.sos, worN=[cutoff], fs=FS)
    assert abs(hc[0]) ** 2 == pytest.approx(0.5, rel=1e-9)


def test_zero_lag_filter_has_zero_phase_and_causal_lags_by_the_group_delay():
    t = np.arange(1200) / FS
    x = np.sin(2 * np.pi * 1.0 * t)
    pos = np.stack([x, x, x], -1)[:, None, :]
    zl = filters.filter_zero_lag(pos, FS, 10.0)[:, 0, 0]
    ca = filters.filter_causal(pos, FS, 10.0)[:, 0, 0]
    inner = slice(200, 1000)
    assert np.max(np.abs(zl[inner] - x[inner])) < 1e-3
    delay = filters.causal_group_delay(filters.design_lowpass(FS, 10.0))
    assert delay == pytest.approx(np.sqrt(2) / (2 * np.pi * 10.0), rel=0.05)
    shifted = np.sin(2 * np.pi * 1.0 * (t - delay))
    assert np.max(np.abs(ca[inner] - shifted[inner])) < 5e-3


def test_streaming_equals_causal_offline_with_gaps():
    rng = np.random.default_rng(0)
    pos = np.cumsum(rng.normal(size=(600, 5, 3)), axis=0) * 0.001
    valid = np.ones((600, 5), bool)
    valid[100:110, 2] = False
    valid[300:301, 4] = False
    pos[~valid] = np.nan
    sb = filters.StreamingButterworth(5, FS, 8.0)
    stream = np.stack([sb.step(pos[f], valid[f]) for f in range(600)])
    offline = filters.filter_causal(pos, FS, 8.0, valid=valid)
    assert np.array_equal(np.isnan(stream), np.isnan(offline))
    assert np.nanmax(np.abs(stream - offline)) < 1e-9


def test_design_errors_name_the_values():
    with pytest.raises(FilterDesignError, match="Nyquist"):
        filters.design_lowpass(FS, 60.0)
    with pytest.raises(FilterDesignError, match="positive"):
        filters.design_lowpass(-1.0, 5.0)


def test_spectrum_cutoff_finds_the_band_of_a_two_tone_signal():
    t = np.arange(2400) / FS
    x = np.sin(2 * np.pi * 2 * t) + 0.3 * np.sin(2 * np.pi * 7 * t)
    pos = np.stack([x, 2 * x, x], -1)[:, None, :]
    res = filters.spectrum_cutoff(pos, FS)
    assert np.all((res.cutoff >= 6.5) & (res.cutoff <= 7.5))
    assert res.cumulative[-1].max() == pytest.approx(1.0)


def test_residual_cutoff_on_a_band_limited_signal_with_white_noise():
    rng = np.random.default_rng(1)
    t = np.arange(2400) / FS
    x = 0.05 * np.sin(2 * np.pi * 1.5 * t) + 0.01 * np.sin(2 * np.pi * 6 * t + 1)
    pos = (np.stack([x, x, x], -1) + rng.normal(scale=0.001, size=(2400, 3)))[:, None, :]
    res = filters.residual_cutoff(pos, FS)
    assert np.all((res.cutoff > 6.0) & (res.cutoff < 12.0)), res.cutoff
    assert res.intercept[0, 0] == pytest.approx(0.001, rel=0.2)     # the intercept is the noise RMS
