"""The lab-time planner against runs: its test time is the run's, sample for sample, when no cycle repeats."""

import numpy as np
import pytest

from rlt_bringup.case import load_case
from rlt_bringup.offline import run_offline
from rlt_bringup.plan import describe, plan_run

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
