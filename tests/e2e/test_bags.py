"""Bags of multi-process runs: every topic without loss, readable by independent readers, closed cleanly
however the run stops, and a report made from the bags alone that agrees with the live run."""

import html
import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from rlt_cli import CASE, RLT, rlt, run_env

GRAPH_TOPICS = {'/rlt/target', '/rlt/setpoints', '/rlt/measurements', '/rlt/restoring_force',
                '/rlt/numerical_state', '/rlt/status', '/rlt/publication_counts', '/rlt/run_config',
                '/rosout', '/parameter_events'}


def metadata(bag):
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def account(bag):
    return json.loads(metadata(bag)['custom_data']['rlt.recording'])


def flat(obj, prefix=''):
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            out.update(flat(v, f'{prefix}.{k}' if prefix else k))
        return out
    return {prefix: obj}


def test_run_records_every_topic_without_loss_and_reports_from_the_bags(tmp_path):
    out = tmp_path / 'run'
    r = rlt('run', 'paper-simulation', '--duration', '0.5', '--out', str(out), '--quiet',
            env=run_env(RLT_REPORT_FIGURES='1'))  # the report's figures too
    assert r.returncode == 0, r.stderr
    assert r.stderr.count('no loss on the topics announced by 4 nodes') == 4
    for method in ('rlt', 'rtht', 'rlt-window', 'rlt-best'):
        bag = out / 'bags' / method
        meta = metadata(bag)
        counts = {t['topic_metadata']['name']: t['message_count'] for t in meta['topics_with_message_count']}
        expected = GRAPH_TOPICS | ({'/clock'} if method != 'rtht' else set())
        assert expected <= set(counts), expected - set(counts)
        acc = account(bag)
        assert acc['lossless'] and acc['lost_messages'] == 0 and acc['stopped_by'] == 'test ended'
        assert acc['nodes_announced'] == ['/actuator_node', '/numerical_node', '/recorder_node', '/restart_node']
        for topic in ('/rlt/target', '/rlt/restoring_force', '/rlt/setpoints', '/rlt/measurements', '/rlt/status'):
            assert acc['topics'][topic]['recorded'] == acc['topics'][topic]['published'] > 0, topic
        assert counts['/rlt/target'] == counts['/rlt/restoring_force'] == 50
        assert counts['/rlt/setpoints'] == counts['/rlt/measurements']
        # The arming is in the bag too (the actuator is armed once the recorder has subscribed to its topics).
        from rlt_analysis.bag import BagSource
        arming = [m.goal_state.label for _t, _ts, m in BagSource(bag).messages({'/actuator_node/transition_event'})]
        assert arming == ['configuring', 'inactive', 'activating', 'active'], arming

        # Every message decodes in the independent mcap reader and in rosbags' AnyReader.
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory
        with (bag / f'{method}.mcap').open('rb') as f:
            n = sum(1 for _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
        assert n == meta['message_count']
        from rosbags.highlevel import AnyReader
        with AnyReader([bag]) as rd:
            assert sum(1 for c, _, raw in rd.messages() if rd.deserialize(raw, c.msgtype) is not None) == n

        # The configuration in the bag re-creates the run: parameters, excitation, provenance.
        cfg = json.loads(meta['custom_data']['rlt.run_config'])
        assert cfg['method'] == method.split('-')[0] and cfg['clock'] == 'accelerated'
        assert set(cfg['parameters']) == {'numerical_node', 'restart_node', 'actuator_node'}
        assert cfg['ground_motion']['sha256'].startswith('8d790c83') and cfg['ground_motion']['steps'] == 50
        assert len(cfg['ground_motion']['acceleration_m_s2']) == 50
        assert cfg['software']['rosbags'] == '0.11.9'
        # Its session is in every message of the bag and in the configuration; nothing foreign was recorded.
        session = int(cfg['parameters']['restart_node']['session'])
        assert session > 0 and not acc['foreign_messages']
        from rlt_analysis.bag import BagSource
        src = BagSource(bag)
        assert all(m.session == session for _t, _ts, m in src.messages({'/rlt/setpoints', '/rlt/status'}))
        # Every chunk verified; the pre-start space estimate bounds the bag (within its 4-MB fixed part).
        assert src.integrity['verified'] and not src.damage
        from rlt_bringup.budget import FIXED_BYTES, estimate_bag_bytes
        from rlt_bringup.case import load_case
        est = estimate_bag_bytes(load_case('paper-simulation').run_config(method, duration=0.5))
        size = (bag / f'{method}.mcap').stat().st_size
        assert size < est < 1.3 * size + FIXED_BYTES, (size, est)

    # The report, from the bags alone, agrees with the live run's metrics and with its own HTML.
    rep = out / 'report'
    m = json.loads((rep / 'metrics.json').read_text())
    live = json.loads((out / 'metrics.json').read_text())
    for name, comp in live['comparisons'].items():
        for sig in ('displacement', 'force'):
            for k, v in comp[sig].items():
                assert m['comparisons'][name][sig][k] == pytest.approx(v, rel=1e-12, abs=1e-12), (name, sig, k)
    # One pipeline: rlt run's metrics.json is derived from the report's, made with the reference rlt computed
    # once; the monitor's own histories, compared by the same rule, give the report's numbers.
    assert live['derived_from'] == 'report/metrics.json' and live['comparisons'] == m['comparisons']
    assert m['report']['reference'] == {'rlt': 'given', 'rtht': 'given', 'rlt-window': 'given', 'rlt-best': 'given'}
    from rlt_analysis.history import StepHistory
    from rlt_analysis.run_metrics import comparisons
    runs = {'rlt': 'rlt', 'rtht': 'rtht', 'rlt-window': 'rlt', 'rlt-best': 'rlt'}
    h = {n: StepHistory.read_csv(out / 'histories' / f'{n}.csv') for n in (*runs, 'reference')}
    monitor = comparisons([(n, m, h[n]) for n, m in runs.items()], {n: h['reference'] for n in runs},
                          {'rlt-window', 'rlt-best'})
    assert list(monitor) == list(m['comparisons'])
    for name, comp in monitor.items():
        for sig in ('displacement', 'force'):
            for k, v in comp[sig].items():
                assert m['comparisons'][name][sig][k] == pytest.approx(v, rel=1e-12, abs=1e-12), (name, sig, k)
    for f in m['report']['figures']:
        data = (rep / f).read_bytes()
        assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 5000, f
    assert set(m['report']['figures']) == {'fig5_restart_period.png', 'fig6_command_stream.png',
                                           'fig7_displacement.png', 'fig11_hysteresis.png', 'repeatability.png',
                                           'tracking.png', 'compute_time.png', 'compensation.png',
                                           'frequency_response.png'}
    page = (rep / 'report.html').read_text()
    cells = re.findall(r'data-key="([^"]+)" data-value="([^"]*)"', page)
    values = flat(m)
    assert len(cells) > 60
    for key, text in cells:
        key = html.unescape(key)
        assert key in values, key
        want = values[key]
        got = html.unescape(text)
        assert got == repr(want), (key, got, want)
    run = m['runs']['rlt']
    assert run['ended'] == 'finished' and run['completed_steps'] == 50
    # Actuator G(s) = wn^2/(s^2 + 2 zeta wn s + wn^2) lags a slow command by 2 zeta / wn = 16 ms; the
    # estimate is in whole samples and a measurement is read before its sample's command acts (+1 sample).
    assert run['tracking']['delay_s'] == pytest.approx(2 * 0.8 / 100.0 + 0.0005, abs=0.0015)
    assert m['runs']['rtht']['tracking']['delay_s'] == pytest.approx(2 * 0.8 / 100.0 + 0.0005, abs=0.0015)
    # Cycle i loads 10 i + 1 samples (the whole history from the initial state) and resets for 1 s; the
    # 38-s period fixes the cycle starts, so the test lasts at least 49 periods plus the last load + reset.
    t = run['timing']
    assert t['load_time_s'] == pytest.approx(sum(10 * i + 1 for i in range(1, 51)) * 1e-3, abs=1e-9)
    assert t['reset_time_s'] == pytest.approx(50 * 1.0, abs=1e-9) and t['loadings'] == 50
    assert 49 * 38.0 + 0.501 + 1.0 <= t['test_duration_s'] <= 49 * 38.0 + 0.501 + 1.0 + 2.0
    assert t['wait_time_s'] == pytest.approx(t['test_duration_s'] - t['load_time_s'] - t['reset_time_s'], abs=1e-9)
    assert t['time_factor'] == pytest.approx(t['test_duration_s'] / 0.5)
    assert run['repeatability']['judged_cycles'] == 49 and run['repeatability']['repeats'] == 0
    # Per-loading table: the initial wait (cycle 0, the first target's 23-ms computation), then cycles 1..50
    # starting exactly one 38-s period apart.
    import csv
    rows = list(csv.DictReader((rep / 'cycles_rlt.csv').open()))
    assert [int(r['cycle']) for r in rows] == list(range(51))
    assert float(rows[0]['wait_s']) == pytest.approx(0.023, abs=1e-9)
    starts = np.array([float(r['start_s']) for r in rows[1:]])
    np.testing.assert_allclose(np.diff(starts), 38.0, atol=1e-9)
    assert float(rows[50]['load_s']) == pytest.approx(0.501, abs=1e-9)


def _start_long_run(tmp_path, method='rlt'):
    out = tmp_path / 'long'
    p = subprocess.Popen([str(RLT), 'run', 'paper-simulation', '--method', method, '--out', str(out), '--quiet',
                          '--duration', '6'],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                         env=run_env())
    mcap = out / 'bags' / method / f'{method}.mcap'
    deadline = time.monotonic() + 90
    while not (mcap.exists() and mcap.stat().st_size > 4_000_000):
        assert p.poll() is None, p.communicate()
        assert time.monotonic() < deadline, 'the run did not start recording within 90 s'
        time.sleep(0.1)
    return p, out


def _cmdline_has(proc, *parts):
    try:
        cmd = (proc / 'cmdline').read_bytes().replace(b'\0', b' ').decode(errors='replace')
    except OSError:
        return False
    return all(p in cmd for p in parts)


def _report_of(bag, out):
    r = rlt('report', str(bag), '--out', str(out))
    assert r.returncode == 0, r.stderr
    return json.loads((out / 'metrics.json').read_text())['runs']['rlt']


def test_bag_is_closed_and_reported_after_a_node_crash(tmp_path):
    p, out = _start_long_run(tmp_path)
    pid = [p.name for p in Path('/proc').iterdir() if p.name.isdigit() and _cmdline_has(
        p, 'rlt_actuator_sim/actuator_node', str(out))]
    assert len(pid) == 1
    os.kill(int(pid[0]), signal.SIGKILL)
    _, err = p.communicate(timeout=90)
    assert p.returncode == 1 and 'actuator_node exited with code -9' in err
    bag = out / 'bags' / 'rlt'
    acc = account(bag)
    assert acc['stopped_by'] in ('graph ended', 'test ended') and acc['messages'] > 100
    run = _report_of(bag, tmp_path / 'rep')
    assert run['ended'] == 'aborted'
    # The monitor's status comes first; a restart node relaying it ("rlt_monitor aborted: ...") may precede it.
    assert re.match(r'the test was aborted at step \d+/600, .*rlt_monitor( aborted)?: actuator_node exited with '
                    r'code -9', run['stop']), run['stop']


def test_aborted_test_leaves_a_complete_bag(tmp_path):
    # A restart-node stroke limit of 2 mm refuses the 2.2-mm target of step 150 (El Centro at 30 gal).
    case = tmp_path / 'abort.yaml'
    case.write_text(CASE.read_text().replace('stroke_limit: 0.25        # m\n      block_size',
                                             'stroke_limit: 0.002       # m\n      block_size'))
    r = rlt('run', str(case), '--method', 'rlt', '--duration', '2.0', '--quiet', '--out', str(tmp_path / 'a'))
    assert r.returncode == 1, r.stderr
    bag = tmp_path / 'a' / 'bags' / 'rlt'
    acc = account(bag)
    assert acc['lossless'] and acc['stopped_by'] == 'test ended'
    run = json.loads((tmp_path / 'a' / 'report' / 'metrics.json').read_text())['runs']['rlt']
    assert run['ended'] == 'aborted' and 'outside the stroke limit' in run['stop']
    assert 0 < run['completed_steps'] < 200


def test_report_refuses_what_is_not_a_bag(tmp_path):
    (tmp_path / 'nobag').mkdir()
    r = rlt('report', str(tmp_path / 'nobag'), '--out', str(tmp_path / 'rep'))
    assert r.returncode == 2
    assert r.stderr.strip() == f'rlt report: error: {tmp_path / "nobag"}: not a rosbag2 bag (no metadata.yaml and no .mcap file)'
