"""Bounded series for display (pure Python, numpy): what a browser is sent is a few thousand points, whatever the
length of the test.

Two reductions, both exact about what they keep:

- :class:`StrideTrace` keeps the samples of one cycle whose index is a multiple of a stride, and doubles the
  stride (dropping every other kept sample) whenever more than ``capacity`` are kept, so between half the
  capacity and all of it: a 37-s cycle at 1 kHz (37,000 samples) is shown as 1,157 of its samples with the
  default capacity of 2000; a short one sample by sample.
- :func:`extreme_indices` picks, from a per-step series, the first and last points and each bucket's minimum
  and maximum, so a peak of R_i is never decimated away (a stride would miss it).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

#: Fields of a kept sample of a cycle, in :meth:`StrideTrace.columns` order.
TRACE_FIELDS = ('command', 'displacement', 'force', 'load')


class StrideTrace:
    """One cycle's samples at a stride that keeps at most ``capacity`` of them.

    Commands and measurements of a sample arrive in different messages (the setpoints run ahead of the
    measurements), so a kept sample is filled field by field; a field not received yet is NaN.

    Args:
        capacity: Most samples kept (>= 2).

    Attributes:
        stride: Every ``stride``-th sample of the cycle (by its index within the cycle) is kept.
        received: Samples received (commands or measurements, whichever covered more).
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 2:
            raise ValueError(f'capacity must be at least 2, got {capacity}')
        self.capacity = capacity
        self.stride = 1
        self._rows: dict[int, list[float]] = {}
        self.received = 0

    def __len__(self) -> int:
        return len(self._rows)

    def add(self, first: int, count: int, **fields: FloatArray | float) -> None:
        """Samples ``first .. first + count - 1`` of the cycle.

        Args:
            first: Index within the cycle of the first sample.
            count: Samples covered.
            **fields: Values by :data:`TRACE_FIELDS` name: an array of ``count`` values, or one value for all
                (a held command, the phase flag).
        """
        if count <= 0:
            return
        self.received = max(self.received, first + count)
        lo = first + (-first) % self.stride
        if lo >= first + count:
            return
        cols = [(TRACE_FIELDS.index(k), v) for k, v in fields.items()]
        for i in range(lo, first + count, self.stride):
            row = self._rows.get(i)
            if row is None:
                row = self._rows[i] = [math.nan] * len(TRACE_FIELDS)
            for c, v in cols:
                row[c] = float(v[i - first]) if isinstance(v, np.ndarray) else float(v)
        while len(self._rows) > self.capacity:
            self.stride *= 2
            self._rows = {i: r for i, r in self._rows.items() if i % self.stride == 0}

    def columns(self) -> tuple[FloatArray, FloatArray]:
        """``(index, values)``: the kept samples' indices within the cycle, shape ``(n,)``, and their fields,
        shape ``(n, len(TRACE_FIELDS))``, in index order."""
        keys = sorted(self._rows)
        idx = np.asarray(keys, dtype=float)
        vals = np.asarray([self._rows[k] for k in keys], dtype=float).reshape(len(keys), len(TRACE_FIELDS))
        return idx, vals


def extreme_indices(y: FloatArray, max_points: int) -> npt.NDArray[np.intp]:
    """Indices of at most ``max_points`` points of ``y`` (shape ``(n,)``) that keep its shape: all of them when
    there are few enough, else the first, the last, and each bucket's minimum and maximum (NaN ignored; a
    bucket of NaN only keeps its first point), in order.

    Raises:
        ValueError: ``max_points`` under 4.
    """
    if max_points < 4:
        raise ValueError(f'max_points must be at least 4, got {max_points}')
    n = len(y)
    if n <= max_points:
        return np.arange(n)
    buckets = (max_points - 2) // 2
    edges = np.linspace(1, n - 1, buckets + 1).astype(int)
    keep = {0, n - 1}
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if b <= a:
            continue
        seg = y[a:b]
        if np.all(np.isnan(seg)):
            keep.add(int(a))
            continue
        keep.add(int(a + np.nanargmin(seg)))
        keep.add(int(a + np.nanargmax(seg)))
    return np.asarray(sorted(keep), dtype=np.intp)


def finite_or_none(values: FloatArray) -> list[float | None]:
    """``values`` as a JSON list: NaN and infinities become ``None`` (a gap in the plot)."""
    return [float(v) if math.isfinite(v) else None for v in values.tolist()]
