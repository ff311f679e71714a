"""The lab-time planner against runs: its test time is the run's, sample for sample, when no cycle repeats."""

import numpy as np
import pytest

from rlt_bringup.case import load_case
from rlt_bringup.offline import run_offline
from rlt_bringup.plan import _PeakScan, describe, plan_run

WINDOW = {'restart_window': 0.5, 'runup_duration': 0.5, 'window_check_every': 50, 'cycle_period': 0.0,
          'settle_time': 0.2}


@pytest.mark.parametrize('method,restart', [('rlt', {}), ('rlt', WINDOW), ('rtht', {})])
def test_the_plans_test_time_is_the_offline_runs(method, restart):
    rc = load_case('paper-simulation').run_config(method, duration=3.0, settings={'restart_node': restart})
    plan = plan_run(rc)
    run = run_offline(rc)
    assert not run.info['aborted'] and run.info['repeats'] == 0
    assert plan.test_time_s == pytest.approx(run.info['test_duration_s'], abs=1e-9)  # the same samples
    assert plan.load_s + plan.runup_s + plan.reset_s + plan.wait_s + plan.check_s == pytest.approx(plan.test_time_s)
    assert plan.steps == 300
    if restart:
        w = run.info['window']
        assert plan.window_checks == w['checks'] == 5  # cycles 100, 150, 200, 250, 300 (windows from i = 100)
        assert plan.runup_s == pytest.approx(w['runup_samples'] * 0.001)
        assert w['checks_failed'] == 0 and w['windowed_cycles'] == 201
    lines = describe(plan)
    assert len(lines) == 3 and lines[0].startswith(f'{method}: test time ')


def test_the_plan_sees_the_peak_command_rates_of_the_loads():
    rc = load_case('paper-simulation').run_config('rtht', duration=3.0)
    targets = 0.01 * np.sin(2 * np.pi * np.arange(1, 301) * 0.01)
    plan = plan_run(rc, targets)
    # the steepest step of the ramps: max |d_k - d_k-1| / dt
    steepest = float(np.max(np.abs(np.diff(np.concatenate(([0.0], targets)))))) / 0.01
    assert plan.peak_velocity == pytest.approx(steepest, rel=1e-9)


def test_the_progress_eta_follows_the_plan():
    from rlt_bringup.monitor import _clock_text, progress_line
    rc = load_case('paper-simulation').run_config('rlt', duration=3.0)
    plan = plan_run(rc)
    assert len(plan.progress) == 300 and plan.progress[-1][1] == plan.load_samples - 0  # all loaded at the end
    t100, loaded100 = plan.progress[99]
    # real time: the planned test time left; accelerated: the wall time so far scaled by the samples left
    assert plan.eta(100, 50.0, realtime=True) == pytest.approx(plan.test_time_s - t100)
    assert plan.eta(100, 5.0, realtime=False) == pytest.approx(5.0 * (plan.load_samples - loaded100) / loaded100)
    # restart cycles grow with the step: a third of the steps is far less than a third of the samples
    assert loaded100 < plan.load_samples / 5
    line = progress_line('rlt', 100, 300, 5.0, {}, 0.0, lambda s, e: plan.eta(s, e, realtime=False))
    assert f'ETA {_clock_text(plan.eta(100, 5.0, realtime=False))}' in line


class _EveryBlock:
    """The planner's scan without its shortcut: every streamed sample differentiated (the definition)."""

    def __init__(self, history, d0, sample_period):
        self._scan = _PeakScan(history, d0, sample_period)
        self.peaks = self._scan.peaks

    def block(self, sp, span):
        cmd = np.full(min(sp.count, 2), sp.command[0]) if sp.held else np.asarray(sp.command, dtype=float)
        self._scan._direct(sp.phase.name.lower(), cmd)


@pytest.mark.parametrize('restart', [{}, WINDOW, {**WINDOW, 'reset_profile': 'smooth', 'reset_duration': 0.5},
                                     {**WINDOW, 'restart_window': 0.2, 'window_check_every': 7}])
def test_the_plans_peak_rates_are_those_of_every_sample_streamed(restart, monkeypatch):
    import rlt_bringup.plan as plan
    # 6 s: the full restarts' loads grow past the shortcut's 4096 samples
    rc = load_case('paper-simulation').run_config('rlt', duration=6.0, settings={'restart_node': restart})
    counted = []
    history = _PeakScan._history
    monkeypatch.setattr(_PeakScan, '_history', lambda self, lo, hi: (counted.append(hi - lo), history(self, lo, hi)))
    fast = plan_run(rc)
    assert bool(counted) == (not restart)  # the shortcut serves the long loads of full restarts only
    monkeypatch.setattr(plan, '_PeakScan', _EveryBlock)
    slow = plan_run(rc)
    assert fast.peaks.keys() == slow.peaks.keys() and 'load' in fast.peaks
    for phase, (v, a) in slow.peaks.items():  # the same differences of the same samples: equal to rounding
        assert fast.peaks[phase] == pytest.approx((v, a), rel=1e-12, abs=0.0), phase
    assert (fast.test_time_s, fast.load_samples) == (slow.test_time_s, slow.load_samples)


def test_a_load_the_history_does_not_give_is_differentiated_sample_by_sample():
    from rlt_common.stream import Phase, Setpoints
    from rlt_restart_module.window import LoadSpan
    history = np.linspace(0.0, 0.5, 5001)  # 1e-4 m per 1-ms sample: 0.1 m/s, no acceleration inside
    scan = _PeakScan(history, 0.0, 0.001)
    odd = history.copy()
    odd[50] += 1e-4  # one sample off the history: 0.2 m/s into it, and 2e-4 m / Ts^2 = 200 m/s^2 after it
    # (the start from rest is 100 m/s^2: 0.1 m/s in one sample)
    scan.block(Setpoints(cycle=1, attempt=1, phase=Phase.LOAD, sample_index=0, cycle_sample=0, count=5001,
                         command=odd), LoadSpan(0, 0, 5000))
    v, a = scan.peaks['load']
    assert v == pytest.approx(0.2, rel=1e-9) and a == pytest.approx(200.0, rel=1e-9)


PLANNER = r'''
import multiprocessing, os, signal, sys, time
from rlt_bringup.case import load_case
from rlt_bringup.plan import plan_run, plan_runs
from rlt_common.stopping import StopSignals
StopSignals(prog='rlt', interrupt_after=1).install()  # as rlt run has them when it plans
case = load_case('paper-simulation')
configs = {m: case.run_config(m, duration=float(sys.argv[1])) for m in ('rlt', 'rlt-window', 'rlt-best')}
if sys.argv[2] == 'plan':
    plans = plan_runs(configs)
    assert [p.test_time_s for p in plans.values()] == [plan_run(c).test_time_s for c in configs.values()]
    print('children', len(multiprocessing.active_children()), flush=True)
else:  # SIGINT once the planners are at work: rlt's handler interrupts, and no planner is left
    import threading
    threading.Timer(1.0, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
    try:
        plan_runs(configs)
        print('not interrupted', flush=True)
    except KeyboardInterrupt:
        time.sleep(0.2)
        print('children', len(multiprocessing.active_children()), flush=True)
'''


@pytest.mark.parametrize('how', ['plan', 'interrupt'])
def test_parallel_planning_leaves_no_planner_behind(how):
    """rlt run plans its restart runs in forked processes, under rlt's stop handlers: it completes (the plans are
    the serial ones) and leaves no process, and a Ctrl-C while planning leaves none either. (With
    multiprocessing.Pool, whose terminate() sends SIGTERM, a forked copy of the handlers kept one alive, and
    rlt run waited on it for good.)"""
    import subprocess
    import sys
    r = subprocess.run([sys.executable, '-c', PLANNER, '3' if how == 'plan' else '30', how], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0 and r.stdout.strip().splitlines()[-1] == 'children 0', (r.stdout, r.stderr[-2000:])
