"""Timing of periodic real-time loops, pure Python: deadline sleeping and lateness statistics.

A loop that runs tick ``k`` at the deadline ``t0 + k T`` (no drift: deadlines never depend on when earlier
ticks ran) measures its *lateness* ``wake - deadline`` at every tick. :class:`LoopStats` folds those into:

* a whole-run histogram with logarithmic bins, :data:`BINS_PER_DECADE` per decade from 1 us to 100 s (each
  bin spans a factor 10^(1/50) = 1.047, so a percentile read from it is within 4.7 % above the exact one;
  bin 0 holds lateness under 1 us, including early wake-ups);
* exact figures over the last ``window`` ticks (a ring buffer, for time series);
* the exact maximum, the count of deadline misses (a tick that started more than one period late, so it
  could not run in its own slot) and the wake-to-wake period.

``add`` does O(1) work on preallocated storage; percentiles are computed by the caller's reporting timer,
never inside the loop. The same class measures the floor loop of ``bench/realtime_stream.py`` so that our
figures and the machine's floor are read the same way.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

#: Histogram resolution (bins per decade of lateness).
BINS_PER_DECADE = 50
#: Lower edge of bin 1 (s); bin 0 is everything below.
HIST_MIN = 1.0e-6
#: Decades covered above HIST_MIN (to 100 s); the last bin also holds anything longer.
HIST_DECADES = 8
N_BINS = 1 + BINS_PER_DECADE * HIST_DECADES


def bin_upper_edge(i: int) -> float:
    """Upper edge (s) of histogram bin ``i`` (bin 0: HIST_MIN)."""
    return float(HIST_MIN * 10.0 ** (i / BINS_PER_DECADE))


def hist_percentile(counts: np.ndarray | list[int], q: float, maximum: float | None = None) -> float:
    """The ``q``-th percentile (0..100) of a lateness histogram, as the upper edge of the bin holding it.

    Args:
        counts: Shape ``(N_BINS,)`` counts.
        q: Percentile in [0, 100].
        maximum: The exact maximum, used to cap the answer (a bin's edge may exceed every sample in it).

    Returns:
        Lateness (s); NaN for an empty histogram.
    """
    c = np.asarray(counts, dtype=np.int64)
    total = int(c.sum())
    if total == 0:
        return math.nan
    rank = max(1, int(math.ceil(q / 100.0 * total)))
    i = int(np.searchsorted(np.cumsum(c), rank))
    edge = bin_upper_edge(i)
    if i == 0:
        edge = min(edge, maximum) if maximum is not None and maximum > 0 else 0.0
    return min(edge, maximum) if maximum is not None else edge


def encode_histogram(counts: np.ndarray | list[int]) -> str:
    """Sparse text form ``"i:count i:count ..."`` of the non-empty bins (for a diagnostics value)."""
    return ' '.join(f'{i}:{int(n)}' for i, n in enumerate(counts) if n)


def decode_histogram(text: str) -> np.ndarray:
    """Inverse of :func:`encode_histogram`; shape ``(N_BINS,)``.

    Raises:
        ValueError: On a malformed entry or a bin index out of range.
    """
    out = np.zeros(N_BINS, dtype=np.int64)
    for item in text.split():
        i, _, n = item.partition(':')
        k = int(i)
        if not 0 <= k < N_BINS:
            raise ValueError(f'histogram bin {k} out of range 0..{N_BINS - 1}')
        out[k] += int(n)
    return out


class LoopStats:
    """Lateness and period statistics of one periodic loop.

    Args:
        period: The loop's period T (s); a tick later than T is a deadline miss.
        window: Ticks kept for the recent-window figures.
    """

    def __init__(self, period: float, window: int = 1000) -> None:
        if not period > 0:
            raise ValueError(f'period must be > 0 s, got {period!r}')
        self.period = period
        self.ticks = 0
        self.misses = 0
        self.max = 0.0
        self.hist = [0] * N_BINS  # a list: item increments are cheaper than numpy scalar indexing
        self._window = np.zeros(max(1, int(window)))
        self._w = 0
        self._last_wake: float | None = None
        self.period_min = math.inf
        self.period_max = 0.0
        self._period_sum = 0.0
        self._scale = BINS_PER_DECADE
        self._top = N_BINS - 1

    def add(self, lateness: float, wake: float | None = None) -> None:
        """Record one tick: ``lateness`` = wake time - deadline (s); ``wake`` (s, any epoch) for the period."""
        self.ticks += 1
        if lateness > self.max:
            self.max = lateness
        if lateness > self.period:
            self.misses += 1
        if lateness < HIST_MIN:
            i = 0
        else:
            i = int(math.log10(lateness / HIST_MIN) * self._scale) + 1
            if i > self._top:
                i = self._top
        self.hist[i] += 1
        self._window[self._w % len(self._window)] = lateness
        self._w += 1
        if wake is not None:
            if self._last_wake is not None:
                p = wake - self._last_wake
                self._period_sum += p
                if p < self.period_min:
                    self.period_min = p
                if p > self.period_max:
                    self.period_max = p
            self._last_wake = wake

    def percentile(self, q: float) -> float:
        """Whole-run percentile of lateness (s), from the histogram (within 4.7 % above the exact value)."""
        return hist_percentile(self.hist, q, self.max)

    def window_values(self) -> np.ndarray:
        """Lateness of the last ``window`` ticks (s), oldest first (a copy)."""
        n = len(self._window)
        if self._w < n:
            return self._window[:self._w].copy()
        k = self._w % n
        return np.concatenate([self._window[k:], self._window[:k]])

    def summary(self) -> dict[str, float]:
        """Whole-run figures (s, counts) and exact ones over the recent window (``window_*``)."""
        w = self.window_values()
        periods = self.ticks - 1
        out = {
            'ticks': float(self.ticks), 'misses': float(self.misses),
            'lateness_p50_s': self.percentile(50.0), 'lateness_p99_s': self.percentile(99.0),
            'lateness_p999_s': self.percentile(99.9), 'lateness_max_s': self.max if self.ticks else math.nan,
            'period_mean_s': self._period_sum / periods if periods > 0 else math.nan,
            'period_min_s': self.period_min if periods > 0 else math.nan,
            'period_max_s': self.period_max if periods > 0 else math.nan,
        }
        if len(w):
            p50, p99, p999 = np.percentile(w, [50.0, 99.0, 99.9])
            out.update({'window_lateness_p50_s': float(p50), 'window_lateness_p99_s': float(p99),
                        'window_lateness_p999_s': float(p999), 'window_lateness_max_s': float(w.max())})
        return out


def sleep_until(deadline: float, spin: float = 0.0, clock: Callable[[], float] = time.monotonic) -> float:
    """Sleep, then busy-wait the last ``spin`` seconds, until ``clock() >= deadline``; return the wake time.

    The OS wakes a sleeping thread late by its timer slack and scheduling latency (about 0.1 ms here); the
    spin trades CPU for that precision. With ``spin = 0`` it only sleeps.
    """
    d = deadline - clock() - spin
    if d > 0:
        time.sleep(d)
    now = clock()
    while now < deadline:
        now = clock()
    return now


def loop_values(stats: LoopStats, t_start: float, thread_cpu: float) -> dict[str, float | str]:
    """What a loop reports on ``/diagnostics``: :meth:`LoopStats.summary` (``misses`` as ``deadline_misses``),
    ``elapsed_s`` since ``t_start`` (monotonic s; 0 before the loop started), the loop thread's CPU
    ``thread_cpu_s`` (as last sampled by the thread), the process CPU, and the lateness histogram as text."""
    values: dict[str, float | str] = dict(stats.summary())
    values['deadline_misses'] = values.pop('misses')
    values['elapsed_s'] = time.monotonic() - t_start if t_start else 0.0
    values['thread_cpu_s'] = thread_cpu
    values['process_cpu_s'] = time.process_time()
    values['lateness_histogram'] = encode_histogram(stats.hist)
    return values
