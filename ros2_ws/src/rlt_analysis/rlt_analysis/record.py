"""A test rebuilt from its bag: per-step histories, per-cycle statistics, and the sample streams of a few
chosen cycles (pure Python, no rclpy).

The setpoint and measurement streams of a whole RLT test are tens of millions of samples, so they are not
kept: each block pair (a setpoint block and the measurement block that answers it, matched by
``sample_index``) is folded into per-cycle statistics as it is read, and only the cycles asked for
(:func:`read_run`'s ``keep``) keep their samples.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rlt_analysis.bag import BagSource
from rlt_analysis.history import StepHistory
from rlt_common.graphauth import AUTH_KEY

LOAD, RESET, WAIT = 0, 1, 2
PHASE_NAMES = {LOAD: 'load', RESET: 'reset', WAIT: 'wait'}
STATE_NAMES = {0: 'starting', 1: 'ready', 2: 'running', 3: 'finished', 4: 'aborted'}
GRAPH_NODES = ('numerical_node', 'restart_node', 'actuator_node')
_SMALL = {'/rlt/target', '/rlt/restoring_force', '/rlt/numerical_state', '/rlt/status', '/diagnostics'}
_STREAMS = {'/rlt/setpoints', '/rlt/measurements'}
#: The compensation fields of ``rlt_msgs/RestoringForce`` (docs/compensation.md), as the offline runner keeps them.
COMPENSATION_FIELDS = ('compensation', 'tracking_rms', 'desired_rms', 'tracking_samples', 'model_natural_frequency',
                       'model_damping_ratio', 'model_delay', 'fit_step', 'fit_natural_frequency',
                       'fit_natural_frequency_std', 'fit_damping_ratio', 'fit_damping_ratio_std', 'fit_delay',
                       'fit_delay_std', 'fit_confident', 'compensator_time', 'replays')


@dataclass
class CycleStats:
    """One attempt of one cycle, from its sample stream.

    Attributes:
        cycle, attempt: As in ``rlt_msgs/SetpointBlock``.
        first_sample: Test-sample index where the attempt starts.
        samples: Samples per phase ``{LOAD, RESET, WAIT}``.
        err_sq, cmd_sq: Sums over the load samples of (measured - command)^2 and command^2 (m^2).
        err_peak, cmd_peak: Largest |measured - command| and |command| over the load samples (m).
        load_samples: Load samples with a measurement.
    """

    cycle: int
    attempt: int
    first_sample: int
    samples: dict[int, int] = field(default_factory=lambda: {LOAD: 0, RESET: 0, WAIT: 0})
    err_sq: float = 0.0
    cmd_sq: float = 0.0
    err_peak: float = 0.0
    cmd_peak: float = 0.0
    load_samples: int = 0

    @property
    def tracking_nrmse_pct(self) -> float:
        return math.nan if self.cmd_sq == 0 else 100.0 * math.sqrt(self.err_sq / self.cmd_sq)

    @property
    def tracking_peak_pct(self) -> float:
        return math.nan if self.cmd_peak == 0 else 100.0 * self.err_peak / self.cmd_peak


@dataclass
class CycleSamples:
    """Samples of one kept attempt; held blocks expanded. Arrays of shape ``(n,)``.

    Attributes:
        sample_index: Test-sample index of each sample.
        phase: LOAD, RESET or WAIT per sample.
        command, displacement, velocity, force: m, m, m/s, N (NaN where a held block has no reading).
    """

    sample_index: np.ndarray
    phase: np.ndarray
    command: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    force: np.ndarray


@dataclass
class RunRecord:
    """Everything the report needs from one bag: its per-step history and what only the bag holds (the
    per-cycle statistics, kept samples, statuses, diagnostics).

    Attributes:
        bag: The bag it came from.
        config: The run-configuration document (``None`` if the bag has none).
        method, clock: From the configuration or the status messages.
        total_steps: N.
        steps: The per-step history, i = 0..N (row 0 the initial state, NaN where not reached), with the
            bag's own columns (target and compute times, model time, command) filled.
        state: Numerical-node state per step: ``d``, ``v``, ``a``, ``ag`` (N + 1,).
        cycles: Per attempt statistics, in stream order.
        kept: ``{(cycle, attempt): CycleSamples}`` for the kept cycles.
        statuses: Last ``(state, message, step, test_time)`` per node.
        aborts: ``(source, message)`` of every ABORTED status, in the order recorded.
        sample_period: s.
        total_samples: Samples streamed.
        ended: ``finished``, ``aborted``, ``damaged`` or ``truncated`` (see :func:`_ending`).
        stop: One sentence: where and why the test or the record stopped.
    """

    bag: BagSource
    config: dict[str, Any] | None
    method: str
    clock: str
    total_steps: int
    steps: StepHistory
    state: dict[str, np.ndarray]
    cycles: list[CycleStats]
    kept: dict[tuple[int, int], CycleSamples]
    statuses: dict[str, tuple[int, str, int, float]]
    aborts: list[tuple[str, str]]
    sample_period: float
    total_samples: int
    ended: str
    stop: str
    diagnostics: dict[str, list[tuple[float, dict[str, str]]]] = field(default_factory=dict)
    #: Per step: the restart window of its force (s; 0: from t = 0), its window check's error (NaN: none) and
    #: the checks that failed at it (from ``rlt/restoring_force``; bags before windows: all 0 / NaN).
    windows: dict[int, tuple[float, float, int]] = field(default_factory=dict)
    #: What the specimen went through over every streamed sample with a measurement: ``stroke_m`` (sum of
    #: |change| of the measured displacement) and ``energy_j`` (sum of force x velocity x Ts).
    exposure: dict[str, float] = field(default_factory=dict)
    #: Per step: the loads the repeatability judgment repeated (``rlt/restoring_force``'s ``repeats``);
    #: ``None`` for bags whose message has no such field (their attempts count the window checks' loads too).
    repeats: dict[int, int] | None = None
    #: Per step: the compensation fields of ``rlt/restoring_force`` (compensator, tracking against the desired
    #: path, the model in use, the latest identification); empty for bags recorded before compensation.
    compensation: dict[int, dict[str, Any]] = field(default_factory=dict)
    #: The bag segments this record was read from (one; a resumed run's, merged by
    #: :func:`rlt_analysis.segments.merge_segments`): segment, bag, step it went on after, the interruption before.
    segments: list[dict[str, Any]] = field(default_factory=list)

    @property
    def label(self) -> str:
        """The run's name (``rlt-1``; the method when the configuration names no run)."""
        return str((self.config or {}).get('run') or self.method)

    @property
    def completed_steps(self) -> int:
        return self.steps.completed_steps

    @property
    def dt(self) -> float:
        """The integration step (s): the configuration's, else the targets' model-time step."""
        return self.steps.dt


def _grow(a: np.ndarray, n: int, fill: float = math.nan) -> np.ndarray:
    if len(a) >= n:
        return a
    b = np.full(n, fill, dtype=a.dtype)
    b[:len(a)] = a
    return b


KeepRule = Callable[[StepHistory], set[int]]


def read_run(path: Path, keep: set[int] | KeepRule | None = None, keep_last: bool = True) -> RunRecord:
    """Rebuild a test from its bag.

    Args:
        path: Bag directory.
        keep: Cycles (RLT: the step loaded) whose samples to keep, every attempt of each; or a function of
            the per-step history (read first) that returns them.
        keep_last: Also keep the last cycle that was streamed (the longest for RLT).

    Raises:
        BagError: If the path is not a bag of the graph.
    """
    bag = BagSource(path)
    config = bag.run_config()
    method = str(config['method']) if config else ''
    clock = str(config['clock']) if config else ''
    total = int(config['ground_motion']['steps']) if config else 0
    dt = float(config['parameters']['numerical_node']['dt']) if config else math.nan
    steps = StepHistory.blank(str((config or {}).get('run') or method), total, dt)
    state = {k: np.full(total + 1, math.nan) for k in ('d', 'v', 'a', 'ag', 'R')}
    statuses: dict[str, tuple[int, str, int, float]] = {}
    aborts: list[tuple[str, str]] = []
    windows: dict[int, tuple[float, float, int]] = {}
    repeats: dict[int, int] | None = {}
    compensation: dict[int, dict[str, Any]] = {}
    # Pass 1: per-step topics and status.
    diagnostics: dict[str, list[tuple[float, dict[str, str]]]] = {}
    for topic, ts, m in bag.messages(_SMALL):
        if topic == '/diagnostics':
            for st in m.status:
                diagnostics.setdefault(str(st.name), []).append(
                    (ts * 1e-9, {str(kv.key): str(kv.value) for kv in st.values if kv.key != AUTH_KEY}))
            continue
        if topic == '/rlt/status':
            statuses[m.source] = (int(m.state), str(m.message), int(m.step), float(m.test_time))
            if m.state == 4:
                aborts.append((str(m.source), str(m.message)))
            method = method or m.method
            clock = clock or m.clock
            continue
        i = int(m.step)
        if i + 1 > len(steps.target):
            steps.grow(i + 1)
            for k in state:
                state[k] = _grow(state[k], i + 1)
        if topic == '/rlt/target':
            total = max(total, int(m.total_steps))
            steps.target[i] = m.displacement
            steps.target_time[i] = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
            steps.compute_time[i] = m.compute_time
            steps.step_time[i] = m.step_time
        elif topic == '/rlt/restoring_force':
            steps.record(i, m.force, m.displacement, m.velocity, m.attempts, m.repeatability_error, m.flagged,
                         m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)
            steps.command[i] = m.command
            windows[i] = (float(getattr(m, 'window', 0.0)), float(getattr(m, 'window_check_error', math.nan)),
                          int(getattr(m, 'window_checks_failed', 0)))
            if hasattr(m, 'tracking_rms'):
                compensation[i] = {k: getattr(m, k) for k in COMPENSATION_FIELDS}
            if repeats is not None:
                r = getattr(m, 'repeats', None)
                if r is None:
                    repeats = None
                else:
                    repeats[i] = int(r)
        else:
            for k, v in (('d', m.displacement), ('v', m.velocity), ('a', m.acceleration),
                         ('ag', m.ground_acceleration), ('R', m.restoring_force)):
                state[k][i] = v
    n = max(total + 1, len(steps.target))
    steps.grow(n)
    for k in state:
        state[k] = _grow(state[k], n)
    for k in ('target', 'force', 'measured_displacement', 'measured_velocity', 'target_time', 'force_test_time',
              'step_time'):
        a = getattr(steps, k)
        if math.isnan(a[0]):
            a[0] = 0.0
    steps.label = steps.label or method
    if math.isnan(steps.dt):  # no configuration: the model time of the targets tells the step
        t = steps.step_time
        steps.dt = 0.01 if len(t) < 2 else float(np.nanmedian(np.diff(t)))

    keep = set(keep(steps) if callable(keep) else (keep or ()))
    if method == 'rtht':
        # conventional RTHT streams each step once, 10 samples: keep the whole (short) stream
        keep |= set(range(len(steps.target) + 1))
    # Pass 2: the streams, block pair by block pair.
    cycles: list[CycleStats] = []
    current: dict[tuple[int, int], CycleStats] = {}
    pending: dict[int, Any] = {}
    parts: dict[tuple[int, int], list[tuple[np.ndarray, ...]]] = {}
    sample_period = float(config['parameters']['restart_node']['sample_period']) if config else math.nan
    total_samples = 0
    cur_cycle = -1
    exposure = {'stroke_m': 0.0, 'energy_j': 0.0}
    last_d: list[float] = []

    def fold(sp: Any, me: Any | None) -> None:
        nonlocal total_samples, cur_cycle
        key = (int(sp.cycle), int(sp.attempt))
        cs = current.get(key)
        if cs is None:
            cs = current[key] = CycleStats(key[0], key[1], int(sp.sample_index))
            cycles.append(cs)
        count = int(sp.sample_count)
        phase = int(sp.phase)
        cs.samples[phase] = cs.samples.get(phase, 0) + count
        total_samples = max(total_samples, int(sp.sample_index) + count)
        cmd = np.asarray(sp.command, dtype=float)
        if me is not None and phase == LOAD and not sp.held and len(me.displacement) == len(cmd):
            e = np.asarray(me.displacement) - cmd
            cs.err_sq += float(np.dot(e, e))
            cs.cmd_sq += float(np.dot(cmd, cmd))
            cs.err_peak = max(cs.err_peak, float(np.max(np.abs(e))) if len(e) else 0.0)
            cs.cmd_peak = max(cs.cmd_peak, float(np.max(np.abs(cmd))) if len(cmd) else 0.0)
            cs.load_samples += len(e)
        if me is not None and not sp.held and len(me.displacement) == len(cmd) and len(cmd):
            d = np.asarray(me.displacement, dtype=float)
            exposure['stroke_m'] += float(np.sum(np.abs(np.diff(d)))) + (abs(float(d[0]) - last_d[0]) if last_d
                                                                        else 0.0)
            exposure['energy_j'] += float(np.dot(np.asarray(me.force, dtype=float),
                                                 np.asarray(me.velocity, dtype=float))) * sample_period
            last_d[:] = [float(d[-1])]
        if key[0] != cur_cycle:
            # a new cycle: the previous one's samples go unless they were asked for
            for k in [k for k in parts if k[0] == cur_cycle and cur_cycle not in keep]:
                del parts[k]
            cur_cycle = key[0]
        if key[0] in keep or keep_last:
            idx = np.arange(int(sp.sample_index), int(sp.sample_index) + count)
            if sp.held:
                c = np.full(count, cmd[0] if len(cmd) else math.nan)
                nanv = np.full(count, math.nan)
                d, v, f = nanv.copy(), nanv.copy(), nanv.copy()
                if me is not None and len(me.displacement):
                    d[-1], v[-1], f[-1] = me.displacement[-1], me.velocity[-1], me.force[-1]
            else:
                c = cmd
                if me is not None and len(me.displacement) == count:
                    d, v, f = (np.asarray(me.displacement, float), np.asarray(me.velocity, float),
                               np.asarray(me.force, float))
                else:
                    d = v = f = np.full(count, math.nan)
            parts.setdefault(key, []).append((idx, np.full(count, phase, dtype=np.int8), c, d, v, f))

    meas_first: dict[int, Any] = {}
    for topic, _ts, m in bag.messages(_STREAMS):
        si = int(m.sample_index)
        if topic == '/rlt/setpoints':
            if math.isnan(sample_period):
                sample_period = float(m.sample_period)
            me = meas_first.pop(si, None)
            if me is not None:
                fold(m, me)
            else:
                pending[si] = m
        else:
            sp = pending.pop(si, None)
            if sp is not None:
                fold(sp, m)
            else:
                meas_first[si] = m
    for si in sorted(pending):  # setpoints never answered: the actuator stopped, or the bag was cut
        fold(pending[si], None)
    kept = {}
    for key, ps in parts.items():
        ps.sort(key=lambda p: int(p[0][0]))
        kept[key] = CycleSamples(*(np.concatenate([p[j] for p in ps]) for j in range(6)))

    rec = RunRecord(bag, config, method, clock, total, steps, state, cycles, kept, statuses, aborts,
                    sample_period, total_samples, '', '', diagnostics, windows, exposure, repeats, compensation)
    rec.ended, rec.stop = _ending(rec)
    return rec


def _ending(rec: RunRecord) -> tuple[str, str]:
    """How the test ended, from its record: ``finished``, ``aborted``, ``damaged`` (the record has parts
    that fail their CRC: what it shows is incomplete) or ``truncated`` (the record stops early)."""
    done = rec.completed_steps
    where = f'step {done}/{rec.total_steps}, test time {rec.total_samples * rec.sample_period:.3f} s'
    finished = all(rec.statuses.get(n, (0,))[0] == 3 for n in GRAPH_NODES)
    damaged = bool(rec.bag.damage)
    note = f'; THE RECORD IS DAMAGED: {rec.bag.integrity_line()}' if damaged else ''
    if rec.aborts:
        from rlt_common.stopping import root_abort
        src, msg = root_abort(rec.aborts, set(GRAPH_NODES) | {'recorder_node', 'rlt_monitor'})
        return 'aborted', f'the test was aborted at {where}: {src}: {msg}{note}'
    if finished and done == rec.total_steps and not rec.bag.truncated and not damaged:
        return 'finished', f'the test finished: {where}; the specimen was left at rest'
    if damaged and not rec.bag.truncated:
        return 'damaged', f'the record of the test is damaged ({where} read): {rec.bag.integrity_line()}'
    why = rec.bag.truncated or 'no node reported the end of the test (interrupted)'
    return 'truncated', f'the record stops at {where}: {why}{note}'
