"""The feedback-timing check (``docs/controller_protocol.md`` section 3.3): does feedback sample k answer the
command of the same sample? Under the protocol's timing it cannot (sample k is measured at t_k, before command
k is applied, and a sampled actuator is strictly proper); a controller that measures after the command acts
makes it look as if it does, and the test is then silently off by one sample (about 3 % in force for the
paper's damper).

The check fits an ARX model of the loading system, ``d_k = c + sum_{i=1..na} a_i d_{k-i} + sum_{j=0..nb} b_j
u_{k-j}``, written in differences for conditioning, ``d_k - d_{k-1} = c + g d_{k-1} + S (u_{k-1} - d_{k-1}) +
sum_{i<na} al_i D^i d_{k-1} + sum_{j<nb} be_j D^j u_{k-1} + b_0 D^2 u_k`` (D the backward difference), so that
only the last column carries u_k and its coefficient is b_0. A least-squares fit is refitted with instrumental
variables (the first fit's noise-free simulated output in place of d in the regressors), which removes the bias
that displacement noise gives least squares. Two numbers come out:

* ``z = b_0 / se(b_0)``, one-sided (z^2 is the F statistic of the u_k tap): is b_0 there at all;
* ``rho = h_0 / (h_0 + h_1)``, the fitted model's step response at sample 0 over sample 1: how large it is
  (0 under the protocol's timing; about 0.26 for a second-order actuator one sample late, 0.14 behind a 2-5 ms
  servo-valve lag).

Limits, measured (``bench/timing_check.py``): with noise-free feedback one restart cycle (1700 samples) decides
(z of thousands); smooth commands reveal u_k only at their slope changes, a trace of 0.02-0.1 um, so with 1 um
of displacement noise no normal test decides and the check stays silent (the conformance kit's square wave
decides it, section 13); a transport delay of a sample or more hides the wrong timing from any estimator.

Pure numpy/scipy; the bridge feeds measured blocks from its loop (:meth:`TimingCheck.feed`, a copy into a
buffer) and evaluates complete windows from its housekeeping (:meth:`TimingCheck.evaluate`), so the 1 kHz loop
never waits for a fit (about 1.3 ms per 1000 samples).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from math import comb

import numpy as np

from rlt_actuator_sim.actuator import lfilter

#: ARX orders (past displacements; commands besides u_k): nb must cover the order and delay of the loading
#: system and one more, or a delayed system looks as if it answered u_k.
NA, NB = 3, 5
#: Verdicts: ``z`` and ``rho`` both above a pair of thresholds.
WARN = (5.0, 0.03)
ABORT = (8.0, 0.05)


def _design(u: np.ndarray, x: np.ndarray, k: np.ndarray, na: int, nb: int) -> np.ndarray:
    """The regressors of rows ``k`` (the difference form above), shape ``(len(k), na + nb + 2)``."""
    cols = [np.ones(len(k)), x[k - 1], u[k - 1] - x[k - 1]]
    cols += [np.diff(x, i)[k - 1 - i] for i in range(1, na)]
    cols += [np.diff(u, j)[k - 1 - j] for j in range(1, nb)]
    cols.append(np.diff(u, 2)[k - 2])
    return np.column_stack(cols)


def _arx(theta: np.ndarray, na: int, nb: int) -> tuple[np.ndarray, np.ndarray]:
    """``(a, b)`` of the ARX model (shapes ``(na,)``, ``(nb + 1,)``) from the difference form's coefficients."""
    a = np.zeros(na)
    b = np.zeros(max(nb, 2) + 1)
    g, s = theta[1], theta[2]
    a[0] += 1.0 + g - s
    b[1] += s
    for i in range(1, na):  # D^i x_{k-1} = sum_l (-1)^l C(i, l) x_{k-1-l}
        for lag in range(i + 1):
            a[lag] += theta[2 + i] * (-1) ** lag * comb(i, lag)
    for j in range(1, nb):
        for lag in range(j + 1):
            b[1 + lag] += theta[1 + na + j] * (-1) ** lag * comb(j, lag)
    b[:3] += theta[-1] * np.array([1.0, -2.0, 1.0])
    return a, b


def timing_statistic(u: np.ndarray | Sequence[np.ndarray], d: np.ndarray | Sequence[np.ndarray], na: int = NA,
                     nb: int = NB) -> tuple[float, float]:
    """``(rho, z)`` of the feedback timing (see the module).

    Args:
        u: Commands (m), shape ``(n,)``, or a sequence of such segments of consecutive samples.
        d: Measured displacements (m) of the same samples (and segments); sample k of ``u`` and ``d`` belong
            to one tick.
        na, nb: ARX orders.

    Returns:
        ``(rho, z)``; ``(nan, nan)`` when the data cannot tell (too few moving rows, no u_k content).

    Raises:
        ValueError: If a segment's ``u`` and ``d`` differ in shape.
    """
    us = [np.asarray(u, dtype=float)] if isinstance(u, np.ndarray) else [np.asarray(x, dtype=float) for x in u]
    ds = [np.asarray(d, dtype=float)] if isinstance(d, np.ndarray) else [np.asarray(x, dtype=float) for x in d]
    if len(us) != len(ds) or any(a.shape != b.shape or a.ndim != 1 for a, b in zip(us, ds)):
        raise ValueError(f'u and d must be 1-D segments of one length each, got {[a.shape for a in us]} and '
                         f'{[b.shape for b in ds]}')
    p, npar = max(na, nb, 2), na + nb + 2
    rows = [_rows(x, p) for x in us]
    if sum(len(k) for k in rows) < 8 * npar:
        return float('nan'), float('nan')
    parts = [(uu, dd, k) for uu, dd, k in zip(us, ds, rows) if len(k)]
    x = np.vstack([_design(uu, dd, k, na, nb) for uu, dd, k in parts])
    y = np.concatenate([dd[k] - dd[k - 1] for _, dd, k in parts])
    scale = np.sqrt(np.einsum('ij,ij->j', x, x))
    scale[scale == 0] = 1.0
    xs = x / scale
    q, r = np.linalg.qr(xs)
    diag = np.abs(np.diag(r))
    if diag[-1] <= 1e-10 * diag.max():
        return float('nan'), float('nan')
    theta = np.linalg.lstsq(r, q.T @ y, rcond=1e-13)[0]
    se = np.sqrt(np.sum(np.linalg.pinv(r, rcond=1e-13) ** 2, axis=1))  # per unit residual deviation
    a, b = _arx(theta / scale, na, nb)
    den = np.concatenate(([1.0], -a))
    if np.all(np.abs(np.roots(den)) < 1.0):  # a stable first fit: its noise-free output as instruments
        zs = np.vstack([_design(uu, lfilter(b, den, uu - uu[0]) + dd[0], k, na, nb) for uu, dd, k in parts]) / scale
        m = zs.T @ xs
        theta = np.linalg.solve(m, zs.T @ y)
        se = np.sqrt(np.abs(np.diag(np.linalg.solve(m, np.linalg.solve(m, zs.T @ zs).T))))
        a, b = _arx(theta / scale, na, nb)
    res = y - xs @ theta
    # a floor of 1e-6 of the motion per sample keeps z finite (and meaningful) on exact, noise-free data
    sd = max(float(np.sqrt(res @ res / (len(y) - npar))), 1e-6 * float(np.sqrt(np.mean(y * y))))
    h0, h1 = b[0], b[1] + a[0] * b[0]
    rho = float(h0 / (h0 + h1)) if h0 + h1 != 0 else float('nan')
    return rho, float(theta[-1] / (sd * se[-1]))


def _rows(u: np.ndarray, p: int) -> np.ndarray:
    """The rows k >= p of a segment whose command window u_{k-p} .. u_k moves (a constant one tells nothing)."""
    k = np.arange(p, len(u))
    if not len(k):
        return k
    changes = np.concatenate(([0], np.cumsum(np.diff(u) != 0)))
    return k[changes[k] - changes[k - p] > 0]


def step_statistic(u: np.ndarray, d: np.ndarray, settle: int = 20) -> tuple[float, float]:
    """``(rho, z)`` of the feedback timing from steps of the command (the conformance kit's square wave).

    At each step k (``u_k != u_{k-1}``, the command constant for ``settle`` samples before and one after) the
    response at the step's own sample, ``r0 = D^2 d_k``, against the one a sample later, ``r1 = D^2 d_{k+1} + r0``
    (both with the settling trend removed by the second difference). Under the protocol's timing ``r0`` is noise
    only; one sample late, it is ``b_1`` times the step. ``rho = sum(D r0) / sum(D r1)`` and ``z = sum(D r0) /
    (sd sqrt(sum D^2))`` with ``sd`` the second differences' spread over the settled samples before the steps.

    Args:
        u: Commands, shape ``(n,)`` (m). d: measured displacements, shape ``(n,)`` (m).
        settle: Samples of constant command before a step for it to count.

    Returns:
        ``(rho, z)``; ``(nan, nan)`` without a usable step.
    """
    u = np.asarray(u, dtype=float)
    d = np.asarray(d, dtype=float)
    if u.shape != d.shape or u.ndim != 1:
        raise ValueError(f'u and d must be 1-D of one length, got {u.shape} and {d.shape}')
    d2 = np.zeros_like(d)
    d2[2:] = d[2:] - 2 * d[1:-1] + d[:-2]
    steps = [int(k) for k in np.flatnonzero(np.diff(u) != 0) + 1
             if settle + 2 <= k < len(u) - 2 and np.all(u[k - settle:k] == u[k - 1]) and u[k + 1] == u[k]]
    if not steps:
        return float('nan'), float('nan')
    k = np.array(steps)
    step = u[k] - u[k - 1]
    r0, r1 = d2[k], d2[k + 1] + d2[k]
    quiet = np.concatenate([d2[j - settle + 2:j] for j in k])
    sd = max(float(np.std(quiet)), 1e-6 * float(np.sqrt(np.mean(r1 ** 2))))
    num, den = float(step @ r0), float(step @ r1)
    return (num / den if den else float('nan')), num / (sd * float(np.sqrt(step @ step)))


def verdict(rho: float, z: float) -> str:
    """``'ok'``, ``'warn'``, ``'abort'`` or ``'undecided'`` for a window's statistic."""
    if not np.isfinite(z):
        return 'undecided'
    if z > ABORT[0] and rho > ABORT[1]:
        return 'abort'
    if z > WARN[0] and rho > WARN[1]:
        return 'warn'
    return 'ok'


class TimingCheck:
    """Windows of measured samples with motion, in segments of consecutive samples, for :func:`timing_statistic`.

    Args:
        window: Samples per window (over its segments).
        min_motion: Least peak-to-peak command in a window for it to be judged (m).
    """

    def __init__(self, window: int = 1000, min_motion: float = 1e-6) -> None:
        self.window = window
        self.min_motion = min_motion
        self._segments: list[list[tuple[np.ndarray, np.ndarray]]] = []  # segments of blocks, joined when full
        self._n = 0
        self._next = -1          # the sample the last segment continues with
        self.last_sample = -1    # the last sample of the last window evaluated
        self.ready: deque[tuple[list[np.ndarray], list[np.ndarray], int]] = deque()

    def feed(self, first: int, commands: np.ndarray, displacement: np.ndarray) -> None:
        """Append one block's samples (not held) from stream index ``first``; a gap starts a new segment."""
        c = np.array(commands, dtype=float).reshape(-1)
        x = np.array(displacement, dtype=float).reshape(-1)
        if not len(c) or not np.all(np.isfinite(x)):
            return
        if first == self._next and self._segments:
            self._segments[-1].append((c, x))
        else:
            self._segments.append([(c, x)])
        self._next = first + len(c)
        self._n += len(c)
        if self._n >= self.window:
            us = [np.concatenate([b[0] for b in seg]) for seg in self._segments]
            if max(float(np.ptp(v)) for v in us) >= self.min_motion:
                ds = [np.concatenate([b[1] for b in seg]) for seg in self._segments]
                self.ready.append((us, ds, self._next - 1))
            self._segments, self._n = [], 0

    def evaluate(self) -> list[tuple[float, float, int]]:
        """``(rho, z, last sample)`` of each complete window not yet evaluated (undecided ones left out)."""
        out = []
        while self.ready:
            u, d, last = self.ready.popleft()
            rho, z = timing_statistic(u, d)
            self.last_sample = last
            if np.isfinite(z):
                out.append((rho, z, last))
        return out
