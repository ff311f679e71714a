"""The point a restart-loading test resumes from (``rlt resume``), and its file, pure Python.

Every restart cycle starts from the specimen at rest at d_0, and the numerical state at step i is a
deterministic function of the recorded forces R_1 .. R_i and the ground motion: the bag is the checkpoint.
``rlt resume`` reads the bag of an interrupted run, finds its last accepted step i and writes a
:class:`ResumePoint`; the numerical node re-integrates with R_1 .. R_i (checking every target it computes
against the recorded one) and the restart node restores its core at the end of cycle i's reset
(:mod:`rlt_restart_module.resume`). The continuation is a new bag segment of the same run.

The file is an ``.npz`` of plain arrays and one JSON header (no pickles: a results folder may come from
elsewhere), written to a temporary name and renamed, so a resume never reads half a file.
"""

from __future__ import annotations

import json
import math
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rlt_common.errors import ResumeError

FORMAT = 'rlt.resume'
VERSION = 1
_ARRAYS = ('targets', 'available_at', 'forces', 'previous_force', 'previous_command')


@dataclass(frozen=True)
class ResumePoint:
    """Where a test goes on: the end of cycle i's reset, i its last accepted step.

    Attributes:
        step: i, the last accepted step (>= 1).
        total_steps: N of the test.
        targets: d_1 .. d_i (m), shape ``(i,)``, as recorded.
        available_at: The test time each target became available (s), shape ``(i,)``.
        forces: R_1 .. R_i (N), shape ``(i,)``, as recorded.
        force_time: Test time of R_i (s): d_{i+1} becomes available from it plus the computation.
        attempt: The number of cycle i's last load (its reset's and the wait's after it).
        sample_offset: The test's sample index at the end of cycle i's reset: the new segment's stream starts
            there (its own sample indices count from 0).
        cycle_used: Samples of cycle i's last attempt, load and reset.
        previous_force: The force (N) of the load the judgment compares the next one with, shape ``(m,)``.
        previous_command: Its commands (m), shape ``(m,)``.
        last_command: The last command of cycle i's last load (m): a compensated load's reset starts there.
        window_steps: The restart window W / dt in force (0: full restarts).
        windowed_accepted: Windowed cycles accepted since the window last changed (every K-th is checked).
        counts: Loads so far: ``attempts``, ``repeats``, ``flagged`` (for the progress and the summary).
        segment: The segment the continuation writes (2 for the first resume).
        source: The bag it was read from (for messages).
    """

    step: int
    total_steps: int
    targets: np.ndarray
    available_at: np.ndarray
    forces: np.ndarray
    force_time: float
    attempt: int
    sample_offset: int
    cycle_used: int
    previous_force: np.ndarray
    previous_command: np.ndarray
    last_command: float
    window_steps: int = 0
    windowed_accepted: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    segment: int = 2
    source: str = ''

    def __post_init__(self) -> None:
        i = self.step
        where = self.source or 'resume point'
        if not 1 <= i < self.total_steps:
            raise ResumeError(where, f'step {i} cannot be resumed from in a test of {self.total_steps} steps')
        for name in ('targets', 'available_at', 'forces'):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (i,):
                raise ResumeError(where, f'{name} has shape {a.shape}, expected ({i},) for step {i}')
            if not np.all(np.isfinite(a)):
                raise ResumeError(where, f'{name} holds a value that is not finite')
            object.__setattr__(self, name, a)
        pf, pc = (np.asarray(self.previous_force, dtype=float), np.asarray(self.previous_command, dtype=float))
        if pf.ndim != 1 or pf.shape != pc.shape or not len(pf):
            raise ResumeError(where, f'the previous load has {pf.shape} forces for {pc.shape} commands')
        object.__setattr__(self, 'previous_force', pf)
        object.__setattr__(self, 'previous_command', pc)
        if not (self.sample_offset > 0 and self.cycle_used > 0 and self.attempt >= 1 and self.segment >= 2
                and math.isfinite(self.force_time) and math.isfinite(self.last_command)):
            raise ResumeError(where, f'inconsistent stream position (sample {self.sample_offset}, cycle samples '
                                     f'{self.cycle_used}, attempt {self.attempt}, segment {self.segment})')

    @property
    def test_time(self) -> float:
        """Test time of R_i (s)."""
        return self.force_time

    def header(self) -> dict[str, Any]:
        """The scalars, as the file's JSON header holds them."""
        return {'format': FORMAT, 'version': VERSION, 'step': self.step, 'total_steps': self.total_steps,
                'force_time': self.force_time, 'attempt': self.attempt, 'sample_offset': self.sample_offset,
                'cycle_used': self.cycle_used, 'last_command': self.last_command, 'window_steps': self.window_steps,
                'windowed_accepted': self.windowed_accepted, 'counts': dict(self.counts), 'segment': self.segment,
                'source': self.source}

    def write(self, path: Path) -> None:
        """Write the file (a temporary name, fsynced, then renamed: never half a file under ``path``)."""
        tmp = path.with_name(f'.{path.name}.tmp')
        arrays: dict[str, Any] = {k: np.asarray(getattr(self, k), dtype=float) for k in _ARRAYS}
        arrays['header'] = np.array(json.dumps(self.header()))
        with open(tmp, 'wb') as f:
            np.savez(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)

    @classmethod
    def read(cls, path: Path) -> ResumePoint:
        """Read a file :meth:`write` wrote.

        Raises:
            ResumeError: If it is missing, not such a file, or inconsistent (one line naming it).
        """
        try:
            with np.load(path, allow_pickle=False) as z:
                head = json.loads(str(z['header']))
                arrays = {k: np.array(z[k], dtype=float) for k in _ARRAYS}
        except FileNotFoundError:
            raise ResumeError(str(path), 'no such resume file') from None
        except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
            raise ResumeError(str(path), f'not a resume file of rlt ({type(exc).__name__}: {exc})') from None
        if not isinstance(head, dict) or head.get('format') != FORMAT:
            raise ResumeError(str(path), f'not a resume file of rlt (format {head.get("format")!r})'
                              if isinstance(head, dict) else 'not a resume file of rlt')
        if head.get('version') != VERSION:
            raise ResumeError(str(path), f'resume file version {head.get("version")!r}; this rlt reads {VERSION}')
        try:
            return cls(step=int(head['step']), total_steps=int(head['total_steps']),
                       force_time=float(head['force_time']), attempt=int(head['attempt']),
                       sample_offset=int(head['sample_offset']), cycle_used=int(head['cycle_used']),
                       last_command=float(head['last_command']), window_steps=int(head['window_steps']),
                       windowed_accepted=int(head['windowed_accepted']),
                       counts={str(k): int(v) for k, v in dict(head['counts']).items()},
                       segment=int(head['segment']), source=str(head.get('source') or path), **arrays)
        except (KeyError, TypeError, ValueError) as exc:
            raise ResumeError(str(path), f'resume file header: {type(exc).__name__}: {exc}') from None
