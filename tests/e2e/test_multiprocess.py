"""The node executables as separate processes over DDS, through the rlt command, against offline."""

import json
import re
import subprocess

import numpy as np
import pytest

from rlt_cli import CASE, rlt


def test_graph_over_dds_equals_offline(tmp_path):
    # 1.5 s: rlt-window's cycles from step 100 on are windowed (0.5-s run-up + 0.5-s window), and its first
    # window check (against a full restart) is at step 100.
    g = rlt('run', 'paper-simulation', '--duration', '1.5', '--out', str(tmp_path / 'g'), '--quiet')
    assert g.returncode == 0, g.stderr
    o = rlt('offline', 'paper-simulation', '--duration', '1.5', '--out', str(tmp_path / 'o'))
    assert o.returncode == 0, o.stderr
    for method in ('rlt', 'rtht', 'rlt-window', 'rlt-best'):
        a = np.genfromtxt(tmp_path / 'g' / 'histories' / f'{method}.csv', delimiter=',', names=True)
        b = np.genfromtxt(tmp_path / 'o' / 'histories' / f'{method}.csv', delimiter=',', names=True)
        assert len(a) == 151
        for col in ('target', 'force', 'measured_velocity'):
            scale = np.max(np.abs(b[col]))
            assert scale > 0 and np.max(np.abs(a[col] - b[col])) <= 1e-9 * scale, (method, col)
    m = json.loads((tmp_path / 'g' / 'metrics.json').read_text())
    for key in ('rlt_vs_reference', 'rlt_vs_rtht', 'rtht_vs_reference', 'rlt-window_vs_rlt', 'rlt-window_vs_reference'):
        for sig in ('displacement', 'force'):
            assert set(m['comparisons'][key][sig]) == {'amplitude_deviation_pct', 'nrmse_pct', 'correlation_pct'}
    assert m['wall_time_s'] > 0 and m['runs']['rlt']['exit_codes'] == {
        'actuator_node': 0, 'restart_node': 0, 'numerical_node': 0}
    assert 'rlt_vs_reference' in g.stdout
    # rlt run printed each restart-loading run's plan before it started: its test time is the bag's
    report = json.loads((tmp_path / 'g' / 'report' / 'metrics.json').read_text())
    for run in ('rlt', 'rlt-window'):
        planned = re.search(rf'rlt: {run}: test time \S+ \(([0-9.]+) s\)', g.stderr)
        assert planned, g.stderr
        assert float(planned.group(1)) == pytest.approx(report['runs'][run]['timing']['test_duration_s'], abs=1e-3)
    assert re.search(r'^rlt-window +0:0\d:\d\d\.\d{3} ', g.stdout, re.M)  # the summary's test-time table
    # the window check at step 100 is a load of its own, not a repeat: no load was repeated
    win = report['runs']['rlt-window']
    assert win['window']['checks'] == 1 and win['repeatability']['repeats'] == 0
    assert win['repeatability']['attempts_total'] == win['completed_steps'] + win['window']['checks'] == 151
    # rlt-best: the compensator, its tracking and the identified model, from the bag and offline alike
    best, off = report['runs']['rlt-best']['compensation'], json.loads(
        (tmp_path / 'o' / 'metrics.json').read_text())['runs']['rlt-best']['compensation']
    assert best['compensator'] == best['final_compensator'] == 'ilc' and best['identified_model']['confident']
    for k in ('tracking_nrms_pct', 'replays'):
        assert best[k] == pytest.approx(off[k], rel=1e-9), k
    assert best['identified_model']['natural_frequency_rad_s'] == pytest.approx(100.0, rel=1e-3)
    assert best['tracking_nrms_pct'] < 0.1 * report['runs']['rlt-window']['compensation']['tracking_nrms_pct']
    assert m['compensation']['rlt-best']['compensator'] == 'ilc'
    assert re.search(r'^rlt-best +0:\d\d:\d\d\.\d{3} +\S+ +\S+ +\S+ +ilc ', g.stdout, re.M)


def test_missing_ground_motion_is_one_line_error(tmp_path):
    case = tmp_path / 'bad.yaml'
    src = CASE.read_text()
    case.write_text(src.replace('package://rlt_numerical/ground_motions/RSN6_IMPVALL.I_I-ELC180.AT2',
                                str(tmp_path / 'missing.AT2')))
    r = rlt('run', str(case), '--out', str(tmp_path / 'out'))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert lines == [f'rlt: error: {tmp_path / "missing.AT2"}: file not found']


def test_node_executable_rejects_bad_parameter():
    from rlt_bringup.graph import executable
    exe = executable('rlt_numerical', 'numerical_node')
    r = subprocess.run([str(exe), '--ros-args', '-p', 'mass:=-1.0'], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1] == '[numerical_node] error: numerical_node: mass: must be > 0.0 kg, got -1.0'
    assert 'Traceback' not in r.stderr


def test_named_runs_go_through_the_graph_under_their_names(tmp_path):
    """paper-experiment's rlt-2 (8-s period) and rtht, accelerated: files, bags and report are named after
    the runs, and the graph equals the offline run."""
    g = rlt('run', 'paper-experiment', '--method', 'rlt-2', '--clock', 'accelerated', '--duration', '0.3', '--quiet',
            '--out', str(tmp_path / 'g'))
    assert g.returncode == 0, g.stderr
    o = rlt('offline', 'paper-experiment', '--method', 'rlt-2', '--duration', '0.3', '--out', str(tmp_path / 'o'))
    assert o.returncode == 0, o.stderr
    a = np.genfromtxt(tmp_path / 'g' / 'histories' / 'rlt-2.csv', delimiter=',', names=True)
    b = np.genfromtxt(tmp_path / 'o' / 'histories' / 'rlt-2.csv', delimiter=',', names=True)
    assert len(a) == 31 and np.max(np.abs(a['force'] - b['force'])) <= 1e-9 * np.max(np.abs(b['force']))
    rep = json.loads((tmp_path / 'g' / 'report' / 'metrics.json').read_text())
    run = rep['runs']['rlt-2']
    assert run['method'] == 'rlt' and run['ended'] == 'finished' and run['realtime'] is None
    # 30 cycles of the fixed 8-s period, the first after the 23-ms wait for target 1.
    assert run['timing']['test_duration_s'] == pytest.approx(0.023 + 29 * 8.0 + 0.301 + 1.0 + 1.0, abs=1e-9)
    assert (tmp_path / 'g' / 'bags' / 'rlt-2' / 'metadata.yaml').is_file()
