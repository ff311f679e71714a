"""The lab-time planner (pure Python, no ROS): what a run will cost before anything moves.

``rlt plan CASE`` drives each run's stream core, the one the restart node runs, through the test with the
targets of the case's pure-numerical reference (an ideal actuator) and a stand-in specimen whose force is zero,
so every repeatability check and every window check passes. Each target becomes available the numerical node's
``compute_delay`` after the force it answers, as in an accelerated run. The core counts the samples of every
phase as in a run, so the plan's test time is a run's when no cycle is repeated and no window check fails.
Repeats and widened windows cannot be foreseen: a run's summary shows them beside the plan.

The peak command velocity and acceleration are the backward differences at the sample period over every
sample streamed (as the actuator's interlocks compute them), run-ups and resets included.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from rlt_bringup.budget import estimate_bag_bytes, human_bytes
from rlt_bringup.case import RunConfig
from rlt_common.errors import ConfigError, RltError
from rlt_common.stream import Measurements
from rlt_restart_module.core import ForceReady, config_from_params, make_core

#: The run-ups may use this much of the actuator's limits in the plan: a run's targets are not the reference's
#: (they carry the loading system's error, 0.4 % of the displacement in the paper's case), and a run-up that
#: would break a limit stops the test at rest when its cycle comes.
PLAN_MARGIN = 0.9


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
    core = make_core(rc.method, config_from_params(rp), paced=False)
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
    prev = np.array([rp.initial_displacement, rp.initial_displacement])  # the two last commands
    peaks: dict[str, tuple[float, float]] = {}
    while not core.finished:
        sp = core.next_block(rp.block_size)
        if sp is None:
            raise RuntimeError(f'{rc.label}: the planned stream stalled at sample {core.sample_clock}')
        cmd = np.full(min(sp.count, 2), sp.command[0]) if sp.held else np.asarray(sp.command, dtype=float)
        u = np.concatenate((prev, cmd))
        v = np.diff(u) / Ts
        if len(v) > 1:
            pv, pa = peaks.get(sp.phase.name.lower(), (0.0, 0.0))
            peaks[sp.phase.name.lower()] = (max(pv, float(np.max(np.abs(v[1:])))),
                                            max(pa, float(np.max(np.abs(np.diff(v)))) / Ts))
        prev = u[-2:]
        k = 1 if sp.held else sp.count
        zeros = np.zeros(k)
        meas = Measurements(setpoints=sp, displacement=np.asarray(sp.command, dtype=float)[-k:] if not sp.held
                            else np.full(1, sp.command[0]), velocity=zeros, force=zeros)
        for ev in core.on_measurements(meas):
            if isinstance(ev, ForceReady):
                progress.append((ev.test_time, core.stats.load_samples))
                if ev.step < n_steps:
                    give(ev.step + 1, ev.test_time + delay)
    st = core.stats
    runup, check_samples = st.runup_samples, st.check_samples
    loads = st.load_samples - runup - check_samples
    return RunPlan(rc.label, n_steps, st.attempts, st.samples * Ts, loads * Ts, runup * Ts, st.reset_samples * Ts,
                   st.wait_samples * Ts, check_samples * Ts, st.load_samples, estimate_bag_bytes(rc),
                   max(v for v, _ in peaks.values()), max(a for _, a in peaks.values()), st.window_checks,
                   time.perf_counter() - t0, peaks, (st.runup_velocity, st.runup_acceleration), stopped,
                   tuple(progress))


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


__all__ = ['RunPlan', 'describe', 'plan_run']
