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
