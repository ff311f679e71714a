"""The plots' data (pure Python, numpy), in the column layout the page's plotting library (uPlot) draws: one
x column and y columns of the same length, ``None`` for a gap. Values are rounded to what a screen shows
(displacements to 0.01 um, forces to 0.01 N, times to 0.1 ms) so a message stays small.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from rlt_dashboard.series import TRACE_FIELDS, StrideTrace, extreme_indices, finite_or_none

if TYPE_CHECKING:
    from rlt_dashboard.series import FloatArray
    from rlt_dashboard.stream_view import Cycle

_D, _F, _T = 8, 2, 4  # decimals: m, N, s


def _r(values: Any, digits: int) -> list[float | None]:
    return finite_or_none(np.round(np.asarray(values, dtype=float), digits))


def cycle_series(c: Cycle | None, sample_period: float) -> dict[str, Any]:
    """One cycle: time in the cycle (s), command and measured displacement (m), force (N), and whether each
    sample is of the load (1) or of the reset or wait (0); with its cycle, attempt and stride."""
    if c is None:
        return {'cycle': 0, 'attempt': 0, 'stride': 1, 't': [], 'command': [], 'displacement': [], 'force': [],
                'load': []}
    idx, vals = c.trace.columns()
    col = {k: vals[:, i] for i, k in enumerate(TRACE_FIELDS)}
    return {'cycle': c.cycle, 'attempt': c.attempt, 'stride': c.trace.stride, 'samples': c.trace.received,
            't': _r(idx * sample_period, _T), 'command': _r(col['command'], _D),
            'displacement': _r(col['displacement'], _D), 'force': _r(col['force'], _F),
            'load': [int(v) if math.isfinite(v) else 0 for v in col['load'].tolist()]}


def return_series(trace: StrideTrace, sample_period: float) -> dict[str, Any]:
    """The actuator's own return to rest after an abort: time from its start (s), command and displacement (m)."""
    idx, vals = trace.columns()
    return {'t': _r(idx * sample_period, _T), 'command': _r(vals[:, 0], _D), 'displacement': _r(vals[:, 1], _D)}


def history_series(forces: dict[int, tuple[float, ...]], targets: dict[int, float],
                   reference: tuple[FloatArray, FloatArray] | None, dt: float, max_points: int) -> dict[str, Any]:
    """The per-step history so far: targets d_i and accepted forces R_i against the reference's, and per cycle
    the repeatability error, attempts, repeats, flags and the tracking error; decimated to ``max_points``
    keeping each bucket's extremes of R_i and of the repeatability error (the dense arrays are only built here).

    Args:
        forces: ``{step: (R, x, command, attempts, e, flagged, repeats, tracking rms, desired rms)}`` (SI units).
        targets: ``{step: d}`` (m).
        reference: d and R of the reference, steps 0..N, or ``None``.
        dt: The integration step (s).
    """
    steps = sorted(set(forces) | set(targets))
    n = len(steps)
    f = np.full((n, 9), math.nan)
    d = np.full(n, math.nan)
    for k, i in enumerate(steps):
        if i in forces:
            f[k] = forces[i]
        d[k] = targets.get(i, math.nan)
    idx = np.arange(0)
    if n:  # the extremes of R_i and of the repeatability error, and every flagged or repeated step (to a bound)
        half = max(4, max_points // 2)
        marks = np.flatnonzero((f[:, 5] > 0) | (f[:, 6] > 0))[:max_points // 4]
        idx = np.union1d(np.union1d(extreme_indices(f[:, 0], half), extreme_indices(f[:, 4], half)), marks)
    st = np.asarray(steps, dtype=float)[idx]
    ref_d = ref_f = np.full(len(idx), math.nan)
    if reference is not None:
        rd, rf = reference
        ok = st.astype(int) < len(rd)
        sel = np.where(ok, st.astype(int), 0)
        ref_d = np.where(ok, rd[sel], math.nan)
        ref_f = np.where(ok, rf[sel], math.nan)
    fi = f[idx]
    with np.errstate(invalid='ignore', divide='ignore'):
        tracking = np.where(fi[:, 8] > 0, 100.0 * fi[:, 7] / fi[:, 8], math.nan)
    flagged = [int(v) for v, ok in zip(st.tolist(), (fi[:, 5] > 0).tolist(), strict=True) if ok]
    repeated = [int(v) for v, ok in zip(st.tolist(), (fi[:, 6] > 0).tolist(), strict=True) if ok]
    return {'steps': n, 'forces': len(forces), 'targets': len(targets), 'shown': len(idx),
            't': _r(st * dt, _T), 'step': [int(v) for v in st.tolist()],
            'target': _r(d[idx], _D), 'force': _r(fi[:, 0], _F), 'ref_target': _r(ref_d, _D),
            'ref_force': _r(ref_f, _F), 'repeatability': _r(fi[:, 4], 6), 'attempts': _r(fi[:, 3], 0),
            'tracking_pct': _r(tracking, 3), 'tracking_rms': _r(fi[:, 7], 9), 'flagged': flagged,
            'repeated': repeated, 'flagged_total': int(np.sum(f[:, 5] > 0)) if n else 0,
            'repeats_total': int(np.nansum(f[:, 6])) if n else 0}
