"""Per-step histories of a run, their files, and the comparison metrics of a results folder."""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rlt_analysis.metrics import compare

HISTORY_COLUMNS = ('step', 'step_time', 'target', 'force', 'measured_displacement', 'measured_velocity',
                   'attempts', 'repeatability_error', 'flagged', 'force_test_time')


@dataclass
class MethodHistory:
    """Per-step record of one method's run, index i = 0 .. N (row 0 is the initial state).

    Attributes:
        method: ``rlt``, ``rtht`` or ``reference``.
        dt: Integration step (s).
        target: d_i (m), shape ``(N + 1,)``.
        force: R_i (N), shape ``(N + 1,)``; R_0 is the force at rest.
        measured_displacement: Displacement read with R_i (m).
        measured_velocity: Velocity read with R_i (m/s).
        attempts: Loadings needed for step i.
        repeatability_error: e_i (-), NaN where not judged.
        flagged: Step accepted after exhausting attempts.
        force_test_time: Test time at which R_i was measured (s).
        info: Run facts (samples, test duration, wall time, ending).
    """

    method: str
    dt: float
    target: np.ndarray
    force: np.ndarray
    measured_displacement: np.ndarray
    measured_velocity: np.ndarray
    attempts: np.ndarray
    repeatability_error: np.ndarray
    flagged: np.ndarray
    force_test_time: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def empty(cls, method: str, total_steps: int, dt: float) -> MethodHistory:
        n = total_steps + 1
        nan = np.full(n, np.nan)
        h = cls(method, dt, nan.copy(), nan.copy(), nan.copy(), nan.copy(), np.zeros(n, dtype=int), nan.copy(),
                np.zeros(n, dtype=bool), nan.copy())
        h.target[0] = 0.0
        h.force[0] = 0.0
        h.measured_displacement[0] = 0.0
        h.measured_velocity[0] = 0.0
        h.force_test_time[0] = 0.0
        return h

    @property
    def total_steps(self) -> int:
        return len(self.target) - 1

    @property
    def completed_steps(self) -> int:
        """Largest i with R_i recorded."""
        done = np.flatnonzero(~np.isnan(self.force))
        return int(done[-1]) if len(done) else 0

    def record(self, step: int, force: float, displacement: float, velocity: float, attempts: int,
               error: float, flagged: bool, test_time: float) -> None:
        self.force[step] = force
        self.measured_displacement[step] = displacement
        self.measured_velocity[step] = velocity
        self.attempts[step] = attempts
        self.repeatability_error[step] = error
        self.flagged[step] = flagged
        self.force_test_time[step] = test_time

    def write_csv(self, path: Path) -> None:
        """Write one row per step (columns :data:`HISTORY_COLUMNS`, SI units)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open('w', newline='') as fh:
            w = csv.writer(fh)
            w.writerow(HISTORY_COLUMNS)
            for i in range(len(self.target)):
                w.writerow([i, f'{i * self.dt:.10g}', repr(float(self.target[i])), repr(float(self.force[i])),
                            repr(float(self.measured_displacement[i])), repr(float(self.measured_velocity[i])),
                            int(self.attempts[i]), repr(float(self.repeatability_error[i])), int(self.flagged[i]),
                            repr(float(self.force_test_time[i]))])


def comparisons(histories: dict[str, MethodHistory],
                methods: dict[str, str] | None = None) -> dict[str, dict[str, Any]]:
    """Metrics of every restart-loading run against the reference and against each conventional run, and
    of each conventional run against the reference, for displacement and damper force.

    Args:
        histories: By run name; ``reference`` is the pure-numerical reference.
        methods: Method of each run (``rlt`` or ``rtht``); by default a run's name is its method.

    Signals are compared over steps 1 .. n, n being the last step both runs completed.
    """
    methods = methods or {}
    kind = {name: methods.get(name, name) for name in histories}
    rlt = [n for n in histories if kind[n] == 'rlt']
    rtht = [n for n in histories if kind[n] == 'rtht']
    pairs = ([(a, 'reference') for a in rlt] + [(a, b) for a in rlt for b in rtht]
             + [(b, 'reference') for b in rtht])
    out: dict[str, dict[str, Any]] = {}
    for a, b in pairs:
        if a not in histories or b not in histories:
            continue
        ha, hb = histories[a], histories[b]
        n = min(ha.completed_steps, hb.completed_steps)
        if n < 2:
            continue
        out[f'{a}_vs_{b}'] = {
            'displacement': compare(ha.target[1:n + 1], hb.target[1:n + 1]),
            'force': compare(ha.force[1:n + 1], hb.force[1:n + 1]),
            'steps_compared': n,
        }
    return out


def summary_table(metrics: dict[str, dict[str, Any]]) -> str:
    """A fixed-width table of the comparisons, for the terminal."""
    lines = [f'{"comparison":<20} {"signal":<13} {"ampl. dev. %":>13} {"NRMSE %":>10} {"corr. %":>10}']
    for name, sig in metrics.items():
        for signal in ('displacement', 'force'):
            m = sig[signal]
            lines.append(f'{name:<20} {signal:<13} {m["amplitude_deviation_pct"]:>13.3f} {m["nrmse_pct"]:>10.3f} '
                         f'{m["correlation_pct"]:>10.3f}')
    return '\n'.join(lines)
