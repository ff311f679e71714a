"""The per-step history of a run: the one history type, whoever builds it (the graph's monitor, the offline
runner, a bag's record, the pure-numerical reference), and its CSV file (pure Python, no rclpy)."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rlt_common.errors import RltError

HISTORY_COLUMNS = ('step', 'step_time', 'target', 'force', 'measured_displacement', 'measured_velocity',
                   'attempts', 'repeatability_error', 'flagged', 'force_test_time')


def _nan(n: int) -> np.ndarray:
    return np.full(n, math.nan)


@dataclass
class StepHistory:
    """Per-step record of one run, index i = 0 .. N (row 0 is the initial state; NaN where not reached).

    Attributes:
        label: The run's name (``rlt``, ``rlt-1``, ``rtht``) or ``reference``.
        dt: Integration step (s).
        target: d_i (m), shape ``(N + 1,)``.
        force: R_i (N); R_0 is the force at rest.
        measured_displacement: Displacement read with R_i (m).
        measured_velocity: Velocity read with R_i (m/s).
        attempts: Loadings needed for step i (NaN where R_i was not received: a float array, so that gaps
            in a record are not counted as steps).
        repeatability_error: e_i (-), NaN where not judged.
        flagged: 1.0 where the step was accepted after exhausting its attempts, 0.0 where not, NaN where
            R_i was not received.
        force_test_time: Test time at which R_i was measured (s).
        target_time: Test time at which d_i arrived (s); only a bag's record has it.
        compute_time: The numerical node's computation time of d_i (s); only a bag's record has it.
        step_time: The model time of d_i (s); only a bag's record has it.
        command: The command sample R_i was measured at (m); only a bag's record has it.
        info: Run facts (samples, test duration, wall time, ending) of whoever built it.
    """

    label: str
    dt: float
    target: np.ndarray
    force: np.ndarray
    measured_displacement: np.ndarray
    measured_velocity: np.ndarray
    attempts: np.ndarray
    repeatability_error: np.ndarray
    flagged: np.ndarray
    force_test_time: np.ndarray
    target_time: np.ndarray
    compute_time: np.ndarray
    step_time: np.ndarray
    command: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)

    #: The per-step arrays, in field order (every one of shape ``(N + 1,)``).
    ARRAYS = ('target', 'force', 'measured_displacement', 'measured_velocity', 'attempts', 'repeatability_error',
              'flagged', 'force_test_time', 'target_time', 'compute_time', 'step_time', 'command')

    @classmethod
    def blank(cls, label: str, total_steps: int, dt: float) -> StepHistory:
        """Every array NaN: nothing known yet, not even the initial state (a bag's record fills it)."""
        n = total_steps + 1
        return cls(label, dt, target=_nan(n), force=_nan(n), measured_displacement=_nan(n),
                   measured_velocity=_nan(n), attempts=_nan(n), repeatability_error=_nan(n), flagged=_nan(n),
                   force_test_time=_nan(n), target_time=_nan(n), compute_time=_nan(n), step_time=_nan(n),
                   command=_nan(n))

    @classmethod
    def empty(cls, label: str, total_steps: int, dt: float) -> StepHistory:
        """Nothing recorded yet but the initial state at rest (row 0: d_0 = R_0 = 0 at test time 0)."""
        h = cls.blank(label, total_steps, dt)
        for name in ('target', 'force', 'measured_displacement', 'measured_velocity', 'force_test_time'):
            getattr(h, name)[0] = 0.0
        return h

    @property
    def total_steps(self) -> int:
        """N."""
        return len(self.target) - 1

    @property
    def completed_steps(self) -> int:
        """Largest i with R_i recorded."""
        done = np.flatnonzero(~np.isnan(self.force))
        return int(done[-1]) if len(done) else 0

    def grow(self, n: int) -> None:
        """Extend every array to ``n`` rows (NaN-filled): a record with more steps than its configuration said."""
        for name in self.ARRAYS:
            a = getattr(self, name)
            if len(a) < n:
                setattr(self, name, np.concatenate([a, _nan(n - len(a))]))

    def record(self, step: int, force: float, displacement: float, velocity: float, attempts: int,
               error: float, flagged: bool, test_time: float) -> None:
        """R_i and what was measured with it (N, m, m/s; test time in s)."""
        self.force[step] = force
        self.measured_displacement[step] = displacement
        self.measured_velocity[step] = velocity
        self.attempts[step] = attempts
        self.repeatability_error[step] = error
        self.flagged[step] = float(flagged)
        self.force_test_time[step] = test_time

    def peaks(self) -> dict[str, float]:
        """Peak |d_i| (m) and |R_i| (N) over the steps reached."""
        return {'displacement_m': float(np.nanmax(np.abs(self.target))),
                'force_n': float(np.nanmax(np.abs(self.force)))}

    def write_csv(self, path: Path) -> None:
        """Write one row per step (columns :data:`HISTORY_COLUMNS`, SI units; attempts and flagged 0 where
        the step was not reached)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open('w', newline='') as fh:
            w = csv.writer(fh)
            w.writerow(HISTORY_COLUMNS)
            for i in range(len(self.target)):
                w.writerow([i, f'{i * self.dt:.10g}', repr(float(self.target[i])), repr(float(self.force[i])),
                            repr(float(self.measured_displacement[i])), repr(float(self.measured_velocity[i])),
                            _count(self.attempts[i]), repr(float(self.repeatability_error[i])),
                            _count(self.flagged[i]), repr(float(self.force_test_time[i]))])

    @classmethod
    def read_csv(cls, path: Path, label: str = '') -> StepHistory:
        """A history back from its file (:meth:`write_csv`; attempts and flagged read 0 where not reached).

        Args:
            path: The CSV file.
            label: The run's name; default the file's stem.

        Raises:
            HistoryFileError: If the file lacks a column or holds a value that is not a number.
        """
        with path.open(newline='') as fh:
            rows = list(csv.DictReader(fh))
        try:
            cols = {c: np.array([float(r[c]) for r in rows]) for c in HISTORY_COLUMNS}
        except (KeyError, TypeError, ValueError) as exc:
            raise HistoryFileError(f'{path}: not a history file of {", ".join(HISTORY_COLUMNS)} ({exc})') from None
        if len(rows) < 2:
            raise HistoryFileError(f'{path}: a history file has row 0 and at least one step, got {len(rows)} rows')
        h = cls.blank(label or path.stem, len(rows) - 1, float(cols['step_time'][1]))
        for name in HISTORY_COLUMNS[2:]:
            getattr(h, name)[:] = cols[name]
        return h


class HistoryFileError(RltError):
    """A history CSV file cannot be read back: one line naming it."""


def _count(x: float) -> int:
    """A count column's value (0 where unknown: a step not reached was loaded no times)."""
    return int(x) if math.isfinite(x) else 0
