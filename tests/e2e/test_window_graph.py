"""A windowed run through the graph: the bag shows the run-ups and the window checks, the forces are the
offline run's, and the plan printed before the start is the bag's test time."""

import json
import math
import re

import numpy as np
import pytest

from rlt_cli import rlt, run_env


def test_a_windowed_run_records_its_run_ups_and_checks_and_equals_offline(tmp_path):
    g = rlt('run', 'viscoelastic-damper', '--method', 'rlt-window', '--out', str(tmp_path / 'g'), '--quiet',
            env=run_env(RLT_REPORT_FIGURES='1'))  # its restart-window figure is checked
    assert g.returncode == 0, g.stderr
    o = rlt('offline', 'viscoelastic-damper', '--method', 'rlt-window', '--out', str(tmp_path / 'o'), '--quiet')
    assert o.returncode == 0, o.stderr
    a = np.genfromtxt(tmp_path / 'g' / 'histories' / 'rlt-window.csv', delimiter=',', names=True)
    b = np.genfromtxt(tmp_path / 'o' / 'histories' / 'rlt-window.csv', delimiter=',', names=True)
    for col in ('target', 'force'):
        assert np.max(np.abs(a[col] - b[col])) <= 1e-9 * np.max(np.abs(b[col])), col

    from rlt_analysis.bag import BagSource
    bag = BagSource(tmp_path / 'g' / 'bags' / 'rlt-window')
    forces = [m for _t, _ts, m in bag.messages({'/rlt/restoring_force'})]
    assert len(forces) == 800
    windows = [m.window for m in forces]
    assert windows[0] == 0.0 and windows[-1] > 0.2  # full restarts first; the window widened from 0.2 s
    checked = [m for m in forces if not math.isnan(m.window_check_error)]
    assert checked and sum(m.window_checks_failed for m in forces) >= 1
    offline = json.loads((tmp_path / 'o' / 'metrics.json').read_text())['runs']['rlt-window']['window']
    assert sum(m.window_checks_failed for m in forces) == offline['checks_failed']

    # The last cycle's loadings: each windowed one starts at rest at d_0 (the run-up), and has the run-up's
    # 500 samples, the window's and one more.
    last = forces[-1].step
    loads: dict[int, list] = {}
    for _t, _ts, sp in bag.messages({'/rlt/setpoints'}):
        if sp.cycle == last and sp.phase == sp.PHASE_LOAD:
            loads.setdefault(sp.attempt, []).append(sp)
    w = round(forces[-1].window / 0.01)
    first = loads[forces[-1].attempts]
    assert first[0].command[0] == 0.0 and first[0].cycle_sample == 0
    assert sum(sp.sample_count for sp in first) == 500 + 10 * w + 1

    planned = re.search(r'rlt: rlt-window: test time \S+ \(([0-9.]+) s\)', g.stderr)
    assert planned
    report = json.loads((tmp_path / 'g' / 'report' / 'metrics.json').read_text())
    measured = report['runs']['rlt-window']['timing']['test_duration_s']
    # the plan assumes every check passes: the widened window's reloads come on top of it
    assert float(planned.group(1)) == pytest.approx(measured, rel=0.5) and float(planned.group(1)) <= measured
    assert 'restart_window.png' in report['report']['figures']  # W per step, the checks marked
    win = report['runs']['rlt-window']
    assert win['window']['checks_failed'] == offline['checks_failed'] and win['window']['final_window_s'] > 0.2
    assert win['window']['checks'] >= 1
    ex = win['exposure']
    assert ex['loadings'] == win['timing']['loadings'] and ex['stroke_ratio'] > 10 and ex['energy_ratio'] > 1
    assert report['report']['reference'] == {'rlt-window': 'none: the maxwell specimen has no pure-numerical reference'}
