"""Comparison metrics between a test signal x and a reference signal y (same sampling, shape ``(n,)``).

Definitions (all returned in percent):

* amplitude deviation: ``| max|x| - max|y| | / max|y|``
* normalised RMS error: ``rms(x - y) / rms(y)`` (normalised by the reference's RMS, not its peak)
* correlation coefficient: Pearson's ``cov(x, y) / (std(x) std(y))``
"""

from __future__ import annotations

import math

import numpy as np


def _check(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1 or len(x) < 2:
        raise ValueError(f'signals must be 1-D of equal length >= 2, got {x.shape} and {y.shape}')
    return x, y


def amplitude_deviation_pct(x: np.ndarray, y: np.ndarray) -> float:
    """``100 |max|x| - max|y|| / max|y|``; NaN if y is all zeros."""
    x, y = _check(x, y)
    py = float(np.max(np.abs(y)))
    return math.nan if py == 0 else 100.0 * abs(float(np.max(np.abs(x))) - py) / py


def nrmse_pct(x: np.ndarray, y: np.ndarray) -> float:
    """``100 rms(x - y) / rms(y)``; NaN if y is all zeros."""
    x, y = _check(x, y)
    ry = math.sqrt(float(np.mean(y * y)))
    return math.nan if ry == 0 else 100.0 * math.sqrt(float(np.mean((x - y) ** 2))) / ry


def correlation_pct(x: np.ndarray, y: np.ndarray) -> float:
    """``100 * Pearson correlation of x and y``; NaN if either is constant."""
    x, y = _check(x, y)
    xc, yc = x - x.mean(), y - y.mean()
    den = math.sqrt(float(np.dot(xc, xc)) * float(np.dot(yc, yc)))
    return math.nan if den == 0 else 100.0 * float(np.dot(xc, yc)) / den


def compare(x: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """All three metrics of x (test) against y (reference)."""
    return {'amplitude_deviation_pct': amplitude_deviation_pct(x, y), 'nrmse_pct': nrmse_pct(x, y),
            'correlation_pct': correlation_pct(x, y)}


def delay_samples(command: np.ndarray, achieved: np.ndarray, max_lag: int) -> int:
    """Lag k (samples, |k| <= max_lag) maximising the Pearson correlation of ``achieved[n]`` with
    ``command[n - k]`` over their overlap (positive k: achieved lags).

    Each lag is normalised over its own overlap: the plain cross-correlation of a record only a few periods
    long is biased towards k = 0 by its shrinking overlap, which hides a lag of a few samples.
    """
    c, a = _check(command, achieved)
    n = len(c)
    max_lag = max(0, min(int(max_lag), n - 2))
    best, best_r = 0, -math.inf
    for k in range(-max_lag, max_lag + 1):
        x = a[k:] if k >= 0 else a[:n + k]
        y = c[:n - k] if k >= 0 else c[-k:]
        xc, yc = x - x.mean(), y - y.mean()
        den = math.sqrt(float(np.dot(xc, xc)) * float(np.dot(yc, yc)))
        r = float(np.dot(xc, yc)) / den if den > 0 else -math.inf
        if r > best_r:
            best, best_r = k, r
    return best


def tracking_error(command: np.ndarray, achieved: np.ndarray, sample_period: float,
                   max_delay: float = 0.25) -> dict[str, float]:
    """Actuator tracking of ``achieved`` against ``command`` (same sampling, shape ``(n,)``).

    Returns:
        ``nrmse_pct``: 100 rms(achieved - command) / rms(command); ``peak_error_pct``: 100
        max|achieved - command| / max|command|; ``delay_s``: the lag of :func:`delay_samples` (searched
        within ``max_delay`` s) times the sample period, positive when the actuator lags.
    """
    c, a = _check(command, achieved)
    e = a - c
    rc = math.sqrt(float(np.mean(c * c)))
    pc = float(np.max(np.abs(c)))
    lag = delay_samples(c, a, int(round(max_delay / sample_period)))
    return {'nrmse_pct': math.nan if rc == 0 else 100.0 * math.sqrt(float(np.mean(e * e))) / rc,
            'peak_error_pct': math.nan if pc == 0 else 100.0 * float(np.max(np.abs(e))) / pc,
            'delay_s': lag * sample_period}
