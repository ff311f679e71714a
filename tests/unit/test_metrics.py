"""Metric formulas against hand-computed cases."""

import math

import numpy as np
import pytest

from rlt_analysis.metrics import amplitude_deviation_pct, compare, correlation_pct, nrmse_pct, tracking_error


def test_hand_computed_metrics():
    y = np.array([1.0, -2.0, 3.0, -4.0])
    x = np.array([1.0, -2.0, 3.0, -4.4])
    assert amplitude_deviation_pct(x, y) == pytest.approx(10.0)
    assert nrmse_pct(x, y) == pytest.approx(100 * math.sqrt(0.16 / 4) / math.sqrt(30 / 4))
    assert correlation_pct(2 * y + 1, y) == pytest.approx(100.0)
    assert correlation_pct(-y, y) == pytest.approx(-100.0)
    m = compare(y, y)
    assert m == {'amplitude_deviation_pct': 0.0, 'nrmse_pct': 0.0, 'correlation_pct': pytest.approx(100.0)}


def test_degenerate_and_bad_input():
    assert math.isnan(nrmse_pct(np.ones(3), np.zeros(3)))
    with pytest.raises(ValueError, match='equal length'):
        compare(np.ones(3), np.ones(4))


def test_tracking_delay_from_cross_correlation():
    t = np.arange(2000) * 0.001
    c = np.sin(2 * np.pi * 2 * t)
    a = np.sin(2 * np.pi * 2 * (t - 0.016))
    assert tracking_error(c, a, 0.001)['delay_s'] == pytest.approx(0.016)


def test_metrics_on_hand_computed_signals():
    y = np.array([0.0, 1.0, 0.0, -1.0])
    x = np.array([0.0, 1.2, 0.0, -1.0])
    # max|x| = 1.2, max|y| = 1: 20 %. rms(x - y) = sqrt(0.04 / 4) = 0.1, rms(y) = sqrt(2 / 4): 14.142 %.
    assert amplitude_deviation_pct(x, y) == pytest.approx(20.0)
    assert nrmse_pct(x, y) == pytest.approx(100 * 0.1 / math.sqrt(0.5))
    # means 0.05 and 0; cov = sum(xc yc) = 2.2 - 0 ; |xc|^2 = 2.44 - 4 * 0.05^2, |yc|^2 = 2.
    assert correlation_pct(x, y) == pytest.approx(100 * 2.2 / math.sqrt((2.44 - 0.01) * 2.0))
    assert correlation_pct(-y, y) == pytest.approx(-100.0)


def test_tracking_error_figures_and_short_record_delay():
    # A 2-s record of a slow, one-sided motion: the plain cross-correlation peaks at lag 0 for it (its
    # overlap shrinks with the lag); the per-lag normalised one finds the 16-ms lag.
    t = np.arange(2001) * 0.001
    c = 0.004 * np.sin(np.pi * t / 2.0) ** 3
    a = np.interp(t - 0.016, t, c, left=0.0)
    plain = np.correlate(a - a.mean(), c - c.mean(), mode='full')
    assert int(np.argmax(plain)) - (len(c) - 1) != 16
    r = tracking_error(c, a, 0.001)
    assert r['delay_s'] == pytest.approx(0.016, abs=1e-12)
    e = a - c
    assert r['peak_error_pct'] == pytest.approx(100 * np.max(np.abs(e)) / np.max(np.abs(c)))
    assert r['nrmse_pct'] == pytest.approx(100 * np.sqrt(np.mean(e ** 2) / np.mean(c ** 2)))
