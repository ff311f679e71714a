"""The lab-time planner (pure Python, no ROS): what a run will cost before anything moves.

``rlt plan CASE`` drives each run's stream core, the one the restart node runs, through the test with the
targets of the case's pure-numerical reference (an ideal actuator) and a stand-in specimen whose force is zero,
so every repeatability check and every window check passes. Each target becomes available the numerical node's
``compute_delay`` after the force it answers, as in an accelerated run. The core counts the samples of every
phase as in a run, so the plan's test time is a run's when no cycle is repeated and no window check fails.
Repeats and widened windows cannot be foreseen: a run's summary shows them beside the plan.

The peak command velocity and acceleration are the backward differences at the sample period over every
sample streamed (as the actuator's interlocks compute them), run-ups and resets included. A full restart
streams the same history again and again (68.5 M load samples of a 37 001-sample history in the paper's case),
so the planner differentiates the history's load once and counts each part of it once: a load block whose
samples equal the history's (checked sample by sample) has the history's rates, except at its first two
samples, which are differentiated with the commands streamed before them, as are run-ups, resets and waits.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import multiprocessing.connection
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from rlt_bringup.budget import estimate_bag_bytes, human_bytes
from rlt_bringup.case import RunConfig
from rlt_common.errors import ConfigError, RltError
from rlt_common.stream import Measurements, Setpoints
from rlt_restart_module.compensation import Compensation
from rlt_restart_module.core import ForceReady, RestartLoadingCore, config_from_params, make_core
from rlt_restart_module.window import LoadSpan

#: The run-ups may use this much of the actuator's limits in the plan: a run's targets are not the reference's
#: (they carry the loading system's error, 0.4 % of the displacement in the paper's case), and a run-up that
#: would break a limit stops the test at rest when its cycle comes.
PLAN_MARGIN = 0.9


#: Samples per block of the planned stream. Accelerated, a block's size changes no sample count (waits and
#: resets go out whole, loads are sliced), so the plan streams each load in one block, not in the run's.
_PLAN_BLOCK = 1 << 22
#: Loads shorter than this are differentiated sample by sample: below it, comparing a load with the history
#: costs more than differentiating it (a windowed cycle's 1001 samples).
_SHORTCUT = 4096


@dataclass(frozen=True)
class RunPlan:
    """What one run is planned to cost.

    Attributes:
        label: The run's name.
        steps: Integration steps (targets).
        attempts: Loadings (cycles and window checks; one per step in the conventional RTHT).
        test_time_s: Test time, the streamed samples times the sample period (s).
        load_s, runup_s, reset_s, wait_s, check_s: How the test time splits (s): loads (run-ups and checks
            excluded), run-ups, resets (and the return at the end), waits at rest, the window checks' loads.
        load_samples: Samples of every load, run-ups and checks included.
        bag_bytes: Expected size of the bag (the disk check's estimate, :mod:`rlt_bringup.budget`).
        peak_velocity: Largest |command velocity| (m/s).
        peak_acceleration: Largest |command acceleration| (m/s^2).
        peaks: The same by phase: ``{'load' | 'reset' | 'wait': (m/s, m/s^2)}`` (run-ups are in the loads).
        runup_peaks: The run-ups' largest |velocity| (m/s) and |acceleration| (m/s^2), of the continuous quintic
            (what the restart node checks before it sends one).
        stopped: Why the planned test stops before its end (a reference target outside the stroke...), or ``''``.
        progress: ``(test time s, load samples so far)`` when each step's force is out, steps 1 .. N.
        window_checks: Window checks planned.
        wall_s: Time the plan took (s).
    """

    label: str
    steps: int
    attempts: int
    test_time_s: float
    load_s: float
    runup_s: float
    reset_s: float
    wait_s: float
    check_s: float
    load_samples: int
    bag_bytes: int
    peak_velocity: float
    peak_acceleration: float
    window_checks: int
    wall_s: float
    peaks: dict[str, tuple[float, float]]
    runup_peaks: tuple[float, float] = (0.0, 0.0)
    stopped: str = ''
    progress: tuple[tuple[float, int], ...] = ()

    def eta(self, step: int, elapsed: float, realtime: bool) -> float:
        """Seconds left once ``step`` forces are out after ``elapsed`` s of wall time, by the plan: in real time
        the planned test time left; accelerated, the elapsed time scaled by the load samples left (the wall
        time of an accelerated run goes with the samples it loads, not with its waits)."""
        if not self.progress or step < 1:
            return math.inf
        t, loaded = self.progress[min(step, len(self.progress)) - 1]
        if realtime:
            return max(0.0, self.test_time_s - t)
        return elapsed * (self.load_samples - loaded) / loaded if loaded else math.inf

    def check_limits(self, velocity_limit: float, acceleration_limit: float, source: str) -> None:
        """Refuse, before anything moves, a run whose commands would break the actuator's limits.

        Raises:
            ConfigError: naming the parameter that sets the offending motion.
        """
        v, a = self.runup_peaks
        if v > PLAN_MARGIN * velocity_limit or a > PLAN_MARGIN * acceleration_limit:
            raise ConfigError(source, 'runup_duration', f'{self.label}: the planned run-ups reach {v:.4g} m/s and '
                              f'{a:.4g} m/s^2, over {PLAN_MARGIN:.0%} of the actuator\'s velocity_limit '
                              f'{velocity_limit:g} m/s or acceleration_limit {acceleration_limit:g} m/s^2: lengthen '
                              'the run-up')
        for phase, (v, a) in self.peaks.items():
            if v <= velocity_limit and a <= acceleration_limit:
                continue
            key = {'load': 'numerical_node (its targets)', 'reset': 'reset_duration'}.get(phase, phase)
            raise ConfigError(source, key, f'{self.label}: the planned {phase} commands reach {v:.4g} m/s and '
                              f'{a:.4g} m/s^2, over the actuator\'s velocity_limit {velocity_limit:g} m/s or '
                              f'acceleration_limit {acceleration_limit:g} m/s^2')


class _PeakScan:
    """The largest |command velocity| and |acceleration| streamed, by phase (backward differences at Ts).

    Args:
        history: The load through the whole history d_0 .. d_N, shape ``(n N + 1,)`` (m).
        d0: The initial displacement, the two commands before the stream (m).
        sample_period: Ts (s).
    """

    def __init__(self, history: np.ndarray, d0: float, sample_period: float) -> None:
        self.history = history
        self.Ts = sample_period
        self._v = np.abs(np.diff(history)) / sample_period  # _v[h - 1]: the velocity at history sample h
        self._a = np.abs(np.diff(history, 2)) / sample_period**2  # _a[h - 2]: its acceleration
        self._covered = (0, 0)  # history samples [lo, hi) whose rates are counted in the loads' peaks
        self.prev = np.array([d0, d0])
        self.peaks: dict[str, tuple[float, float]] = {}

    def _count(self, phase: str, v: float, a: float) -> None:
        pv, pa = self.peaks.get(phase, (0.0, 0.0))
        self.peaks[phase] = (max(pv, v), max(pa, a))

    def _direct(self, phase: str, cmd: np.ndarray) -> None:
        if len(cmd) <= 2:  # a hold, or a load's first two samples: floats are 20 times cheaper than arrays here
            u0, u1 = float(self.prev[0]), float(self.prev[1])
            vmax = amax = 0.0
            for x in cmd.tolist():
                v, a = (x - u1) / self.Ts, (x - 2 * u1 + u0) / self.Ts**2
                vmax, amax, u0, u1 = max(vmax, abs(v)), max(amax, abs(a)), u1, x
            self._count(phase, vmax, amax)
            self.prev = np.array([u0, u1])
            return
        u = np.concatenate((self.prev, cmd))
        v = np.diff(u) / self.Ts
        self._count(phase, float(np.max(np.abs(v[1:]))), float(np.max(np.abs(np.diff(v)))) / self.Ts)
        self.prev = u[-2:]

    def _history(self, lo: int, hi: int) -> None:
        """Count history samples [lo, hi) (lo >= 2), each part once."""
        c_lo, c_hi = self._covered
        if c_lo <= lo <= c_hi or c_lo <= hi <= c_hi:
            parts = [(lo, min(hi, c_lo)), (max(lo, c_hi), hi)]
            self._covered = (min(lo, c_lo), max(hi, c_hi))
        else:  # disjoint from what is counted: count it all, and follow it from here
            parts = [(lo, hi)]
            self._covered = (lo, hi)
        for a, b in parts:
            if b > a:
                self._count('load', float(np.max(self._v[a - 1:b - 1])), float(np.max(self._a[a - 2:b - 2])))

    def block(self, sp: Setpoints, span: LoadSpan | None) -> None:
        """Count one streamed block; ``span``: where its load sits on the history (``None``: not known)."""
        phase = sp.phase.name.lower()
        if sp.held:
            self._direct(phase, np.full(min(sp.count, 2), sp.command[0]))
            return
        cmd = np.asarray(sp.command, dtype=float)
        k, c = len(cmd), sp.cycle_sample
        if phase != 'load' or span is None or k < _SHORTCUT:
            self._direct(phase, cmd)
            return
        m = min(k, max(span.offset + 2, c + 2) - c)  # samples whose rates need what precedes them in the stream
        h = span.start + c + m - span.offset  # the history index of block sample m
        self._direct(phase, cmd[:m])
        if m < k and h - 2 >= 0 and np.array_equal(cmd[m - 2:], self.history[h - 2:h + k - m]):
            self._history(h, h + k - m)
        elif m < k:  # not the history's samples (a load this planner does not know): differentiate them all
            self._direct(phase, cmd[m:])
        self.prev = cmd[-2:]


def plan_run(rc: RunConfig, targets: np.ndarray | None = None) -> RunPlan:
    """Plan one run.

    Args:
        rc: The validated run configuration.
        targets: d_1 .. d_N (m), shape ``(N,)``; default: the case's pure-numerical reference.
    """
    t0 = time.perf_counter()
    if targets is None:
        from rlt_bringup.results import references
        ref = references({rc.label: rc}).get(rc.label)
        if ref is None:  # a specimen without a reference: the targets of an offline run of the case
            from rlt_bringup.offline import run_offline
            ref = run_offline(rc)
        targets = np.asarray(ref.target[1:], dtype=float)
    n_steps = len(targets)
    rp = rc.restart_params
    Ts = rp.sample_period
    cfg = config_from_params(rp)
    if cfg.compensation.mode is Compensation.ILC:
        # The learning needs the specimen's measurements, which a plan has not: it plans the inverse's commands
        # (the learned corrections are small beside them), without identification (nothing measured to fit).
        cfg = dataclasses.replace(cfg, compensation=dataclasses.replace(cfg.compensation, mode=Compensation.INVERSE))
    core = make_core(rc.method, dataclasses.replace(cfg, fitting=False), paced=False)
    delay = float(rc.numerical['compute_delay'])
    stopped = ''

    def give(step: int, at: float) -> None:
        nonlocal stopped
        try:
            core.add_target(step, float(targets[step - 1]), at, n_steps)
        except RltError as exc:  # as the restart node would: the test stops there, at rest
            stopped = f'the plan stops at step {step}: {exc}'
            core.abort(str(exc))

    give(1, delay)
    progress: list[tuple[float, int]] = []
    scan = _PeakScan(core.builder.load(targets), rp.initial_displacement, Ts)
    restart = core if isinstance(core, RestartLoadingCore) else None
    zero = np.zeros(0)
    while not core.finished:
        sp = core.next_block(_PLAN_BLOCK)
        if sp is None:
            raise RuntimeError(f'{rc.label}: the planned stream stalled at sample {core.sample_clock}')
        scan.block(sp, restart.load_span if restart is not None else None)
        k = 1 if sp.held else sp.count
        if len(zero) < k:  # one read-only buffer of zeros for all blocks: no allocation per block
            zero = np.zeros(max(k, 2 * len(zero)))
            zero.flags.writeable = False
        zeros = zero[:k]
        meas = Measurements(setpoints=sp, displacement=np.asarray(sp.command, dtype=float)[-k:] if not sp.held
                            else np.full(1, sp.command[0]), velocity=zeros, force=zeros)
        for ev in core.on_measurements(meas):
            if isinstance(ev, ForceReady):
                progress.append((ev.test_time, core.stats.load_samples))
                if ev.step < n_steps:
                    give(ev.step + 1, ev.test_time + delay)
    st, peaks = core.stats, scan.peaks
    runup, check_samples = st.runup_samples, st.check_samples
    loads = st.load_samples - runup - check_samples
    return RunPlan(rc.label, n_steps, st.attempts, st.samples * Ts, loads * Ts, runup * Ts, st.reset_samples * Ts,
                   st.wait_samples * Ts, check_samples * Ts, st.load_samples, estimate_bag_bytes(rc),
                   max(v for v, _ in peaks.values()), max(a for _, a in peaks.values()), st.window_checks,
                   time.perf_counter() - t0, peaks, (st.runup_velocity, st.runup_acceleration), stopped,
                   tuple(progress))


_PLANNED: dict[str, RunConfig] = {}  # the runs a forked planner process reads (set before the fork)


def _plan_in_child(label: str, conn: Any) -> None:
    """A forked planner: plan one run, send the plan (``None`` if planning failed) and exit."""
    import signal
    # rlt's stop handlers came with the fork: a planner ends with its parent's kill, or with a terminal's Ctrl-C
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, signal.SIG_DFL)
    try:
        plan: RunPlan | None = plan_run(_PLANNED[label])
    except Exception:  # noqa: BLE001 - planned again in the parent, which raises it as it is
        plan = None
    conn.send(plan)
    conn.close()


def plan_runs(configs: Mapping[str, RunConfig]) -> dict[str, RunPlan]:
    """Plan several runs, side by side in forked processes where there are cores for them.

    Call it before ROS starts (it forks). The plans are those of :func:`plan_run`; a run whose plan fails in a
    process is planned again here, so its error is raised as :func:`plan_run` raises it.

    One process per run, each sending its plan over its own pipe and killed (``SIGKILL``) if the parent is
    interrupted. Not ``multiprocessing.Pool``: its ``terminate()`` stops workers with ``SIGTERM``, which the
    forked copies of rlt's stop handlers caught, and a loaded host once left ``rlt run`` waiting on such a worker
    for good (seen in the suite, in the planning of a case's three restart-loading runs).
    """
    labels = list(configs)
    workers = min(len(labels), os.cpu_count() or 1)
    plans: dict[str, RunPlan | None] = dict.fromkeys(labels)
    if workers > 1 and 'fork' in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context('fork')
        _PLANNED.clear()
        _PLANNED.update(configs)
        running: list[tuple[str, Any, Any]] = []
        try:
            todo = list(labels)
            while todo or running:
                while todo and len(running) < workers:
                    label = todo.pop(0)
                    receive, send = ctx.Pipe(duplex=False)
                    proc = ctx.Process(target=_plan_in_child, args=(label, send), daemon=True)
                    proc.start()
                    send.close()
                    running.append((label, proc, receive))
                ready = multiprocessing.connection.wait([r for _l, _p, r in running])
                for label, proc, receive in [x for x in running if x[2] in ready]:
                    try:
                        plans[label] = receive.recv()
                    except (EOFError, OSError):
                        plans[label] = None  # it died: planned here instead
                    receive.close()
                    proc.join()
                    running.remove((label, proc, receive))
        finally:
            for _label, proc, receive in running:  # interrupted: nothing of a planner is left
                proc.kill()
                proc.join()
                receive.close()
            _PLANNED.clear()
    return {label: plans[label] or plan_run(configs[label]) for label in labels}


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f'{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}'


def describe(p: RunPlan) -> list[str]:
    """The plan of one run as the lines ``rlt plan`` prints."""
    tt = max(p.test_time_s, 1e-12)
    split = ', '.join(f'{name} {_hms(v)} ({100 * v / tt:.1f} %)' for name, v in
                      (('load', p.load_s), ('run-up', p.runup_s), ('reset', p.reset_s), ('wait', p.wait_s),
                       ('checks', p.check_s)) if v > 0 or name in ('load', 'reset', 'wait'))
    return [f'{p.label}: test time {_hms(p.test_time_s)} ({p.test_time_s:.3f} s) for {p.steps} steps, '
            f'{p.attempts} loadings, {p.load_samples:,} load samples, bag about {human_bytes(p.bag_bytes)}',
            f'{p.label}:   {split}',
            f'{p.label}:   peak command velocity {p.peak_velocity:.4g} m/s, acceleration {p.peak_acceleration:.4g} '
            f'm/s^2; window checks {p.window_checks}'] + ([f'{p.label}:   {p.stopped}'] if p.stopped else [])


__all__ = ['RunPlan', 'describe', 'plan_run', 'plan_runs']
