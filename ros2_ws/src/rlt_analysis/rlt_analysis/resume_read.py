"""What a resume needs from a run's bag segments: the accepted steps and the loads of the last cycles, pure
Python (no rclpy).

One pass over each segment reads the targets, the forces and the status, and keeps the load blocks of the last
few cycles only (a test's stream is tens of millions of samples). A segment cut short by a power cut is read to
its last intact chunk; the last accepted step is the last one whose force, target and loads are all in the
record, and what was lost after it is said.

A segment's stream counts its samples from its own start: its run configuration's ``resume.sample_offset`` (0
for the first segment) makes them the test's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rlt_analysis.bag import BagSource

LOAD, RESET = 0, 1
#: Cycles whose load blocks are kept while a segment is read (the last accepted one and the two before it).
KEEP_CYCLES = 3


@dataclass
class StepRow:
    """One accepted step as recorded (``rlt/restoring_force`` and ``rlt/target``)."""

    force: float = math.nan
    force_time: float = math.nan
    displacement: float = math.nan
    velocity: float = math.nan
    error: float = math.nan
    command: float = math.nan
    attempts: int = 0
    window: float = 0.0
    checks_failed: int = 0
    repeats: int = 0
    flagged: bool = False
    target: float = math.nan
    target_time: float = math.nan


@dataclass
class LoadBlocks:
    """The recorded blocks of one attempt of one cycle: ``{cycle_sample: (command, force)}`` of its load, and
    whether its reset began (then the load is whole)."""

    attempt: int
    first_sample: int = -1  # the test's sample index of the load's first sample (-1: not recorded)
    parts: dict[int, tuple[np.ndarray, np.ndarray | None]] = field(default_factory=dict)
    reset_seen: bool = False

    def whole(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The load's commands and forces if every block and its measurement are in the record."""
        if not self.reset_seen or self.first_sample < 0:
            return None
        at, cmds, forces = 0, [], []
        for start in sorted(self.parts):
            cmd, force = self.parts[start]
            if start != at or force is None or len(force) != len(cmd):
                return None
            cmds.append(cmd)
            forces.append(force)
            at += len(cmd)
        if not cmds:
            return None
        return np.concatenate(cmds), np.concatenate(forces)


@dataclass
class SegmentRead:
    """What the resume read of a run's segments."""

    config: dict[str, Any] | None  # the first segment's run configuration (the command that made the run)
    last_config: dict[str, Any] | None  # the last segment's (the parameters the test runs with now)
    steps: dict[int, StepRow]
    cycles: dict[int, dict[int, LoadBlocks]]
    finished: bool
    aborts: list[tuple[str, str]]  # the last segment's
    truncated: list[str]  # the last segment's
    damage: list[str]  # the last segment's
    last_sample: int  # the test's sample index after the last measured block (the last segment's)
    return_samples: int = 0  # samples of the actuator's own return to rest after it (the abort topics)


def read_segments(bags: list[Path]) -> SegmentRead:
    """Read the segments of one run, in order.

    Raises:
        BagError: A bag that cannot be read as a bag of the graph (one line naming it).
    """
    steps: dict[int, StepRow] = {}
    cycles: dict[int, dict[int, LoadBlocks]] = {}
    config: dict[str, Any] | None = None
    last_config: dict[str, Any] | None = None
    statuses: dict[str, int] = {}
    aborts: list[tuple[str, str]] = []
    truncated: list[str] = []
    damage: list[str] = []
    last_sample = 0
    for path in bags:
        bag = BagSource(path)
        doc = bag.run_config()
        config = config or doc
        last_config = doc
        offset = int(((doc or {}).get('resume') or {}).get('sample_offset', 0))
        statuses, aborts, truncated, damage = {}, [], [], []
        returned = 0
        if bag.truncated:
            truncated.append(f'{path}: {bag.truncated}')
        damage += [f'{path}: {d}' for d in bag.damage]
        pending: dict[int, Any] = {}
        answers: dict[int, Any] = {}
        for topic, _ts, m in bag.messages({'/rlt/target', '/rlt/restoring_force', '/rlt/status', '/rlt/setpoints',
                                           '/rlt/measurements', '/rlt/abort_measurements'}):
            if topic == '/rlt/abort_measurements':
                returned += int(m.sample_count)
            elif topic == '/rlt/status':
                statuses[str(m.source)] = int(m.state)
                if m.state == 4:
                    aborts.append((str(m.source), str(m.message)))
            elif topic == '/rlt/target':
                row = steps.setdefault(int(m.step), StepRow())
                row.target, row.target_time = float(m.displacement), _seconds(m.header.stamp)
            elif topic == '/rlt/restoring_force':
                row = steps.setdefault(int(m.step), StepRow())
                row.force, row.force_time = float(m.force), _seconds(m.header.stamp)
                row.displacement, row.velocity = float(m.displacement), float(m.velocity)
                row.command, row.error = float(m.command), float(m.repeatability_error)
                row.attempts, row.flagged = int(m.attempts), bool(m.flagged)
                row.window, row.checks_failed = float(m.window), int(m.window_checks_failed)
                row.repeats = int(m.repeats)
            elif topic == '/rlt/setpoints':
                si = int(m.sample_index)
                if int(m.phase) in (LOAD, RESET) and not m.aborted:
                    me = answers.pop(si, None)
                    _take(cycles, m, me, offset)
                    if int(m.phase) == LOAD and me is None:
                        pending[si] = m
                continue
            if topic != '/rlt/measurements':
                continue
            last_sample = max(last_sample, offset + int(m.sample_index) + int(m.sample_count))
            if int(m.phase) == LOAD and not m.aborted:
                sp = pending.pop(int(m.sample_index), None)
                if sp is not None:
                    _take(cycles, sp, m, offset)
                else:
                    answers[int(m.sample_index)] = m
    finished = bool(statuses) and all(statuses.get(n) == 3 for n in ('numerical_node', 'restart_node'))
    return SegmentRead(config, last_config, steps, cycles, finished, aborts, truncated, damage, last_sample, returned)


def _take(cycles: dict[int, dict[int, LoadBlocks]], sp: Any, me: Any | None, offset: int) -> None:
    """File a load or reset block (with its measurement, if read) under its cycle; forget old cycles."""
    c, a = int(sp.cycle), int(sp.attempt)
    if c not in cycles:
        cycles[c] = {}
        for old in [k for k in cycles if k <= c - KEEP_CYCLES]:
            del cycles[old]
    lb = cycles[c].setdefault(a, LoadBlocks(a))
    if int(sp.phase) == RESET:
        lb.reset_seen = True
        return
    cs = int(sp.cycle_sample)
    if cs == 0:
        lb.first_sample = offset + int(sp.sample_index)
    cmd = np.asarray(sp.command, dtype=float)
    force = np.asarray(me.force, dtype=float) if me is not None else None
    held = lb.parts.get(cs)
    if held is None or held[1] is None:
        lb.parts[cs] = (cmd, force)


def _seconds(stamp: Any) -> float:
    return int(stamp.sec) + int(stamp.nanosec) * 1e-9
