"""Offline runner: the same cores as the graph (numerical integrator, restart-loading stream, hardware
interface) driven in one process without ROS, for parameter studies and as the graph's check.

The driver reproduces the graph's accelerated test clock exactly: a target computed from the force read at
test time t is available at ``t + compute_delay``; blocks are cut at the same ``block_size``. The graph and
this runner therefore give the same histories (to rounding).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable

from rlt_actuator_sim.backends import create_hardware
from rlt_actuator_sim.hardware import play_block
from rlt_analysis.compensation_metrics import compensation_metrics
from rlt_analysis.history import StepHistory
from rlt_bringup.case import RunConfig
from rlt_common.errors import ProtocolError, ResumeError, RltError
from rlt_common.resume import ResumePoint
from rlt_common.stream import Measurements, Setpoints
from rlt_numerical.substructure import replay_to
from rlt_restart_module.core import ForceReady, RestartLoadingCore, TestEnded, config_from_params, make_core
from rlt_restart_module.resume import restore

Progress = Callable[[int, int], None]
Observer = Callable[[Setpoints, Measurements], None]


def run_offline(rc: RunConfig, progress: Progress | None = None, resume: ResumePoint | None = None,
                observer: Observer | None = None) -> StepHistory:
    """Run one method of a case in-process.

    Args:
        rc: Validated run configuration (its clock is treated as accelerated).
        progress: Called with ``(step, total_steps)`` after each accepted step.
        resume: Go on from this point (as ``rlt resume`` does): the substructure re-integrated with its forces,
            the core restored, the hardware armed from rest; the history holds the point's steps too.
        observer: Called with every block's setpoints and measurements, in stream order.

    Returns:
        The per-step history; ``info['aborted']`` and ``info['reason']`` tell how the test ended.
    """
    t0 = time.perf_counter()
    num, rst = rc.numerical, rc.restart
    cd = rc.substructure()
    n_steps = cd.total_steps
    hist = StepHistory.empty(rc.label, n_steps, num['dt'])
    hw = create_hardware(rc.actuator_params)
    hw.activate()
    core = make_core(rc.method, config_from_params(rc.restart_params), paced=False)
    if resume is not None:
        if not isinstance(core, RestartLoadingCore):
            raise ResumeError('offline', f'method {rc.method} cannot resume')
        restore(core, resume)
    delay = num['compute_delay']
    block = rst['block_size']
    compute_times: list[float] = []
    windows: list[float] = []  # W of each step's force (s; 0: a full restart)
    compensation: dict[int, dict[str, object]] = {}  # the restoring-force message's compensation fields, per step
    compensator = core.compensator if isinstance(core, RestartLoadingCore) else None

    def timed(fn: Callable[[], float]) -> tuple[float, float]:
        """The target and the test time the step took (as the node stamps it, see numerical_node)."""
        t = time.perf_counter()
        d = fn()
        took = time.perf_counter() - t
        compute_times.append(took)
        return d, (max(delay, took) if num['delay_includes_compute'] else delay)

    def give_target(step: int, d: float, t_avail: float) -> None:
        hist.target[step] = d
        try:
            core.add_target(step, d, t_avail, n_steps)
        except RltError as exc:
            core.abort(str(exc))

    try:
        if resume is None:
            d1, took = timed(cd.start)
            give_target(1, d1, took)
        else:
            for k in range(1, resume.step + 1):
                hist.target[k] = resume.targets[k - 1]
                hist.record(k, float(resume.forces[k - 1]), math.nan, math.nan, 0, math.nan, False, math.nan)
            hist.force_test_time[resume.step] = resume.force_time
            d_next, took = timed(functools.partial(replay_to, cd, resume.forces, resume.targets))
            give_target(resume.step + 1, d_next, resume.force_time + took)
    except RltError as exc:
        core.abort(str(exc))
    while not core.finished:
        sp = core.next_block(block)
        if sp is None:
            raise ProtocolError('offline stream stalled: no block to send and no target pending')
        try:
            meas = play_block(hw, sp)
        except RltError as exc:
            core.abort(str(exc))
            continue
        if observer is not None:
            observer(sp, meas)
        for ev in core.on_measurements(meas):
            if isinstance(ev, ForceReady):
                windows.append(ev.window)
                if compensator is not None:
                    compensation[ev.step] = core.compensation_fields(ev)
                hist.record(ev.step, ev.force, ev.displacement, ev.velocity, ev.attempts, ev.repeatability_error,
                            ev.flagged, ev.test_time)
                if progress is not None:
                    progress(ev.step, n_steps)
                try:
                    if ev.step < n_steps:
                        d_next, took = timed(functools.partial(cd.step, ev.force))
                        give_target(ev.step + 1, d_next, ev.test_time + took)
                    else:
                        cd.finish(ev.force)
                except RltError as exc:
                    core.abort(str(exc))
            elif isinstance(ev, TestEnded):
                break
    hw.deactivate()
    ended = core.ended
    hist.info.update({
        'aborted': bool(ended and ended.aborted), 'reason': ended.reason if ended else '',
        'samples': core.stats.samples, 'blocks': core.stats.blocks,
        'test_duration_s': core.stats.samples * rst['sample_period'],
        'wait_samples': core.stats.wait_samples, 'attempts': core.stats.attempts, 'repeats': core.stats.repeats,
        'flagged': core.stats.flagged, 'wall_time_s': time.perf_counter() - t0, 'mode': 'offline',
        'compute_time_mean_s': float(sum(compute_times) / max(len(compute_times), 1)),
        'compute_time_max_s': max(compute_times, default=0.0),
    })
    if compensator is not None:
        summary = compensation_metrics(compensation, n_steps)
        if summary is not None:
            summary.update({'fits': len(compensator.fits), 'fallback': compensator.fallback,
                            'replays_total': core.stats.replays})
        hist.info['compensation'] = summary
        hist.info['compensation_per_step'] = compensation
    if rc.method == 'rlt' and rst['restart_window'] > 0:
        st = core.stats
        hist.info['window'] = {
            'window_s': rst['restart_window'], 'runup_duration_s': rst['runup_duration'],
            'windowed_cycles': st.windowed, 'runup_samples': st.runup_samples, 'checks': st.window_checks,
            'checks_failed': st.window_checks_failed, 'check_samples': st.check_samples,
            'final_window_s': windows[-1] if windows else rst['restart_window'],
            'per_step_window_s': windows,
            'check_log': [dataclasses.asdict(c) for c in getattr(core, 'window_history', [])]}
    return hist
