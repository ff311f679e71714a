"""The dashboard's view of the 1-kHz stream (pure Python, numpy): this cycle's command and measurement, the
previous cycle for comparison, the peaks against the actuator's limits, what the display missed, and the return
to rest after an abort.

It reads message-like objects (rclpy's messages, or ``rosbags``' from a bag): a setpoint block has ``cycle``,
``attempt``, ``phase``, ``sample_index``, ``cycle_sample``, ``sample_count``, ``held``, ``aborted``,
``command``; a measurement block the same with ``displacement`` and ``force`` instead of ``command``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rlt_dashboard.run_facts import LIMITS
from rlt_dashboard.series import FloatArray, StrideTrace

PHASE_LOAD, PHASE_RESET, PHASE_WAIT = 0, 1, 2
PHASE_NAMES = {PHASE_LOAD: 'load', PHASE_RESET: 'reset', PHASE_WAIT: 'wait'}


def _array(values: Any, count: int) -> FloatArray:
    """``count`` values: as given, or one held value repeated.

    Raises:
        ValueError: Neither (a malformed block).
    """
    a = np.asarray(values, dtype=float).reshape(-1)
    if len(a) == 1 and count > 1:
        return np.full(count, a[0])
    if len(a) < count:
        raise ValueError(f'a block of {count} samples carries {len(a)} values')
    return a[:count]


@dataclass
class Cycle:
    """One cycle's attempt as displayed."""

    cycle: int
    attempt: int
    trace: StrideTrace
    measured: bool = False  # some measurement of it has arrived
    phase: int = PHASE_LOAD


@dataclass
class _Peaks:
    """Running peaks of the commands and measurements (whole test), for the limit margins."""

    values: dict[str, float] = field(default_factory=lambda: {k: 0.0 for k, _w, _u in LIMITS})
    prev: tuple[int, float, float] | None = None  # (next sample index, last two commands)

    def commands(self, first: int, cmd: FloatArray, Ts: float) -> None:
        v = self.values
        v['stroke_limit'] = max(v['stroke_limit'], float(np.max(np.abs(cmd))))
        seq = cmd
        if self.prev is not None and self.prev[0] == first:
            seq = np.concatenate([[self.prev[1], self.prev[2]], cmd])
        if len(seq) >= 2:
            d = np.diff(seq)
            v['jump_limit'] = max(v['jump_limit'], float(np.max(np.abs(d))))
            v['velocity_limit'] = max(v['velocity_limit'], float(np.max(np.abs(d))) / Ts)
        if len(seq) >= 3:
            v['acceleration_limit'] = max(v['acceleration_limit'], float(np.max(np.abs(np.diff(seq, 2)))) / Ts ** 2)
        last2 = seq[-2:] if len(seq) >= 2 else np.array([cmd[-1], cmd[-1]])
        self.prev = (first + len(cmd), float(last2[0]), float(last2[1]))


class StreamView:
    """What the display keeps of the setpoint and measurement streams.

    Args:
        capacity: Most samples kept per cycle (:class:`~rlt_dashboard.series.StrideTrace`).
        rolling: The conventional RTHT: one trace over the whole test (by sample index), not one per cycle.

    Attributes:
        cycles: The cycles kept, oldest first (at most three: the one being measured, the one whose commands
            run ahead of it, and the one before, for comparison).
        missed: Blocks of each stream the display did not receive (its subscriptions are best effort: the
            graph never waits for the dashboard), by ``setpoints`` / ``measurements``.
        aborted: An aborted block was seen (the return to rest is under way or done).
        last_displacement: The latest measured displacement (m), NaN before any.
        test_time: Test time of the latest measured sample (s).
    """

    def __init__(self, capacity: int, rolling: bool = False) -> None:
        self.capacity = capacity
        self.rolling = rolling
        self.cycles: list[Cycle] = []
        self.missed = {'setpoints': 0, 'measurements': 0}
        self._next = {'setpoints': -1, 'measurements': -1}
        self._peaks = _Peaks()
        self.aborted = False
        self.last_displacement = math.nan
        self.test_time = 0.0
        self.version = 0
        self.sample_period = 0.0  # s, from the setpoint blocks (0: none seen yet)
        self.return_trace = StrideTrace(capacity)  # the actuator's own return after an abort (abort streams)
        self._return_first = -1

    def _cycle(self, msg: Any) -> Cycle:
        key = (0, 0) if self.rolling else (int(msg.cycle), int(msg.attempt))
        for c in self.cycles:
            if (c.cycle, c.attempt) == key:
                return c
        c = Cycle(key[0], key[1], StrideTrace(self.capacity))
        self.cycles.append(c)
        self.cycles.sort(key=lambda x: (x.cycle, x.attempt))
        while len(self.cycles) > 3:
            self.cycles.pop(0)
        return c

    def _count(self, stream: str, msg: Any) -> None:
        first, n = int(msg.sample_index), int(msg.sample_count)
        expected = self._next[stream]
        if expected >= 0 and first > expected:
            self.missed[stream] += 1  # at least one block between (their sizes are not known)
        self._next[stream] = max(expected, first + n)

    def setpoints(self, msg: Any, sample_period: float) -> None:
        """One setpoint block of ``rlt/setpoints``."""
        n = int(msg.sample_count)
        if n <= 0:
            return
        own = float(getattr(msg, 'sample_period', 0.0) or 0.0)
        self.sample_period = own if own > 0 else sample_period  # the stream's own, where it says
        self._count('setpoints', msg)
        cmd = _array(msg.command, n)
        self._peaks.commands(int(msg.sample_index), cmd, self.sample_period)
        self.aborted = self.aborted or bool(msg.aborted)
        c = self._cycle(msg)
        c.phase = int(msg.phase)
        first = int(msg.sample_index) if self.rolling else int(msg.cycle_sample)
        c.trace.add(first, n, command=cmd, load=1.0 if int(msg.phase) == PHASE_LOAD else 0.0)
        self.version += 1

    def measurements(self, msg: Any, sample_period: float) -> None:
        """One measurement block of ``rlt/measurements`` (``sample_period``: s)."""
        n = int(msg.sample_count)
        if n <= 0:
            return
        self._count('measurements', msg)
        x = _array(msg.displacement, n)
        f = _array(msg.force, n)
        p = self._peaks.values
        p['force_limit'] = max(p['force_limit'], float(np.max(np.abs(f))))
        self.aborted = self.aborted or bool(msg.aborted)
        c = self._cycle(msg)
        c.measured = True
        first = int(msg.sample_index) if self.rolling else int(msg.cycle_sample)
        c.trace.add(first, n, displacement=x, force=f, load=1.0 if int(msg.phase) == PHASE_LOAD else 0.0)
        self.last_displacement = float(x[-1])
        self.test_time = (int(msg.sample_index) + n) * (self.sample_period or sample_period)
        self.version += 1

    def abort_block(self, msg: Any, measured: bool) -> None:
        """One block of the actuator's own return to rest (``rlt/abort_setpoints`` or ``abort_measurements``)."""
        n = int(msg.sample_count)
        if n <= 0:
            return
        self.aborted = True
        if self._return_first < 0:
            self._return_first = int(msg.sample_index)
        first = int(msg.sample_index) - self._return_first
        if measured:
            x = _array(msg.displacement, n)
            self.return_trace.add(first, n, displacement=x, force=_array(msg.force, n))
            self.last_displacement = float(x[-1])
        else:
            self.return_trace.add(first, n, command=_array(msg.command, n))
        self.version += 1

    def current(self) -> tuple[Cycle | None, Cycle | None]:
        """``(this cycle, the previous one)``: the latest cycle measured (else the latest commanded), and the one
        before it."""
        measured = [c for c in self.cycles if c.measured]
        cur = measured[-1] if measured else (self.cycles[-1] if self.cycles else None)
        if cur is None:
            return None, None
        i = self.cycles.index(cur)
        return cur, (self.cycles[i - 1] if i > 0 else None)

    def margins(self, limits: dict[str, float]) -> list[dict[str, Any]]:
        """Each known limit with the peak so far and its margin (fraction of the limit left)."""
        out = []
        for key, what, unit in LIMITS:
            lim = limits.get(key, math.nan)
            if not math.isfinite(lim) or lim <= 0:
                continue
            peak = self._peaks.values[key]
            out.append({'limit': key, 'what': what, 'unit': unit, 'value': lim, 'peak': peak,
                        'margin': 1.0 - peak / lim})
        return out
