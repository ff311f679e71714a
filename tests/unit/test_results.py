"""The results pipeline (issue 13, item 2): one history type, the pure-numerical reference computed once per
case and handed to the report (not recomputed there), one comparison rule, and the ground-motion file read
once per command."""

import json
import signal

import numpy as np
import pytest

from rlt_analysis.history import StepHistory
from rlt_analysis.reference import config_reference_key, reference_from_config
from rlt_analysis.run_metrics import comparisons
from rlt_bringup.case import load_case
from rlt_bringup.provenance import run_config_document
from rlt_bringup.results import references


@pytest.fixture
def reads(monkeypatch):
    """The ground-motion files read (each call of the reader that every run configuration goes through)."""
    import rlt_bringup.case as case_module
    calls = []
    real = case_module.load_ground_motion

    def counted(path, **kwargs):
        calls.append(path)
        return real(path, **kwargs)

    monkeypatch.setattr(case_module, 'load_ground_motion', counted)
    return calls


@pytest.fixture
def own_handlers(tmp_path, monkeypatch):
    """``rlt`` may install signal handlers: give pytest its own back afterwards; keep locks in tmp."""
    monkeypatch.setenv('RLT_LOCK_DIR', str(tmp_path / 'locks'))
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGUSR1,
                                               signal.SIGUSR2)}
    yield
    for s, h in saved.items():
        signal.signal(s, h)


def test_rlt_offline_reads_the_ground_motion_once(reads, tmp_path, own_handlers, capsys):
    """The case's runs (rlt, rtht, rlt-window, rlt-best), their validation, the runs and the reference: one read (there were
    9 for two runs)."""
    from rlt_bringup.cli import main
    assert main(['offline', 'paper-simulation', '--duration', '0.2', '--out', str(tmp_path / 'o'), '--quiet']) == 0
    assert len(reads) == 1, reads
    m = json.loads((tmp_path / 'o' / 'metrics.json').read_text())
    # the windowed runs against their baseline, the full restart (whose RMS normalises the errors)
    assert list(m['comparisons']) == ['rlt-best_vs_reference', 'rlt-window_vs_reference', 'rlt_vs_reference',
                                      'rlt-best_vs_rlt-window', 'rlt-best_vs_rlt', 'rlt-best_vs_rtht',
                                      'rlt-window_vs_rlt', 'rlt-window_vs_rtht', 'rlt_vs_rtht', 'rtht_vs_reference']
    assert m['derived_from'] == '' and set(m['definitions']) == {'amplitude_deviation_pct', 'nrmse_pct',
                                                                 'correlation_pct', 'signals'}
    assert 'rlt_vs_reference' in capsys.readouterr().out


def test_what_rlt_run_does_with_the_case_reads_the_ground_motion_once(reads):
    """``rlt run``'s own process, step by step: validate every run, estimate the bags, announce each run, start
    its graph (the run's total and the configuration document for its bag), then the reference: one read of
    the record for the whole command (there were 6 per run and one more for the reference: 13 for the paper's
    case). The numerical node, a process of its own, reads it once more for itself."""
    from rlt_bringup.budget import estimate_bag_bytes
    case = load_case('paper-simulation')
    configs = {m: case.run_config(m, duration=0.2) for m in case.runs}
    for rc in configs.values():
        estimate_bag_bytes(rc, 'mcap')
        assert len(rc.ground_motion().acceleration) == 20  # rlt's announcement of the run
        assert len(rc.ground_motion().acceleration) == 20  # the graph's total steps
        run_config_document(rc)
    references(configs)
    assert len(reads) == 1, reads


def test_a_changed_ground_motion_parameter_is_read_anew(reads):
    rc = load_case('paper-simulation').run_config('rlt', duration=0.2)
    assert len(rc.ground_motion().acceleration) == 20
    rc.numerical['duration'] = 0.3
    assert len(rc.ground_motion().acceleration) == 30 and len(reads) == 2
    with pytest.raises(ValueError):
        rc.ground_motion().acceleration[0] = 1.0  # shared by every user of the run: read-only


def test_one_reference_per_case_with_the_key_of_its_recorded_configuration():
    """The reference ``rlt run`` computes carries the key the report finds in each bag's configuration, so the
    report uses it; the report's own from the bag alone would be bitwise the same."""
    case = load_case('paper-simulation')
    configs = {m: case.run_config(m, duration=0.2) for m in case.runs}
    refs = references(configs)
    assert refs['rlt'] is refs['rtht']  # the RTHT's computational delay is no input of the reference
    for m, rc in configs.items():
        started = {n: dict(p) for n, p in rc.params.items()}
        started['numerical_node'].update(wait_for_start=True, session=0x1234, recorded=True)  # as the graph does
        doc = json.loads(json.dumps(run_config_document(rc, started)))  # as the bag holds it
        assert config_reference_key(doc) == refs[m].info['key']
    again = reference_from_config(doc)
    np.testing.assert_array_equal(again.target, refs['rlt'].target)
    np.testing.assert_array_equal(again.force, refs['rlt'].force)
    # An input of the reference changes its key.
    other = case.run_config('rlt', duration=0.2, settings={'actuator_node': {'damper_coefficient': 1.0e4}})
    assert references({'rlt': other})['rlt'].info['key'] != refs['rlt'].info['key']


def _history(label, d, r):
    h = StepHistory.empty(label, len(d) - 1, 0.01)
    h.target[:] = d
    for i in range(1, len(d)):
        h.record(i, r[i], d[i], 0.0, 1, np.nan, False, i * 0.1)
    return h


def test_one_comparison_rule_for_every_command():
    """Restart-loading runs against the reference, every pair (restart loading first), the conventional runs
    against the reference; over the steps both reached."""
    t = np.linspace(0.0, 1.0, 11)
    ref = _history('reference', np.sin(t), np.cos(t))
    a = _history('rlt-1', np.sin(t), np.cos(t))
    b = _history('rlt-2', 1.01 * np.sin(t), np.cos(t))
    c = _history('rtht', np.sin(t), 1.02 * np.cos(t))
    c.force[6:] = np.nan  # stopped at step 5
    runs = [('rtht', 'rtht', c), ('rlt-2', 'rlt', b), ('rlt-1', 'rlt', a)]
    comps = comparisons(runs, {'rlt-1': ref, 'rlt-2': ref, 'rtht': ref}, ())
    assert list(comps) == ['rlt-1_vs_reference', 'rlt-2_vs_reference', 'rlt-1_vs_rlt-2', 'rlt-1_vs_rtht',
                           'rlt-2_vs_rtht', 'rtht_vs_reference']
    # a windowed restart run comes first: its baseline is the full restart
    comps = comparisons(runs, {'rlt-1': ref, 'rlt-2': ref, 'rtht': ref}, {'rlt-2'})
    assert list(comps) == ['rlt-2_vs_reference', 'rlt-1_vs_reference', 'rlt-2_vs_rlt-1', 'rlt-2_vs_rtht',
                           'rlt-1_vs_rtht', 'rtht_vs_reference']
    assert comps['rlt-2_vs_rlt-1']['displacement']['amplitude_deviation_pct'] == pytest.approx(1.0)
    assert comps['rlt-1_vs_reference']['displacement']['nrmse_pct'] == 0.0
    assert comps['rlt-2_vs_reference']['displacement']['amplitude_deviation_pct'] == pytest.approx(1.0)
    assert comps['rtht_vs_reference']['steps_compared'] == 5
    assert comps['rtht_vs_reference']['force']['amplitude_deviation_pct'] == pytest.approx(2.0)


def test_the_history_file_keeps_its_columns():
    """A step not reached is written with 0 attempts and not flagged, NaN elsewhere (as before issue 13)."""
    h = StepHistory.empty('rlt', 2, 0.01)
    h.target[1] = 0.5
    h.record(1, 2.0, 0.25, -0.125, 2, 0.001, True, 1.5)
    import tempfile
    from pathlib import Path
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'h.csv'
        h.write_csv(path)
        assert path.read_text().splitlines() == [
            'step,step_time,target,force,measured_displacement,measured_velocity,attempts,repeatability_error,'
            'flagged,force_test_time',
            '0,0,0.0,0.0,0.0,0.0,0,nan,0,0.0',
            '1,0.01,0.5,2.0,0.25,-0.125,2,0.001,1,1.5',
            '2,0.02,nan,nan,nan,nan,0,nan,0,nan']
    assert h.completed_steps == 1 and h.total_steps == 2


def test_the_report_uses_the_reference_it_is_handed(tmp_path, monkeypatch):
    """A bag of a run (stopped before its stream): handed the case's reference, the report computes none."""
    from test_recording import RELIABLE, find_msg

    import rlt_analysis.run_metrics as run_metrics
    from rlt_analysis.report import make_report
    from rlt_recorder.recording import Recording
    rc = load_case('paper-simulation').run_config('rlt', duration=0.1)
    rec = Recording(tmp_path / 'bag', 'mcap', find_msg)
    assert rec.add_topic('/rlt/status', 'rlt_msgs/msg/TestStatus', [RELIABLE])
    rec.set_custom('rlt.run_config', json.dumps(run_config_document(rc)))
    rec.close('SIGINT')
    refs = references({'rlt': rc})

    def recomputed(cfg):
        raise AssertionError('the report recomputed the reference it was handed')

    with monkeypatch.context() as mp:
        mp.setattr(run_metrics, 'reference_from_config', recomputed)
        m = make_report([tmp_path / 'bag'], tmp_path / 'rep', references=refs.values())
    assert m['report']['reference'] == {'rlt': 'given'}
    # From the bag alone, the report computes it from the recorded configuration.
    m = make_report([tmp_path / 'bag'], tmp_path / 'rep2')
    assert m['report']['reference'] == {'rlt': 'computed from the recorded configuration'}


def test_a_history_file_reads_back(tmp_path):
    h = _history('rlt', np.linspace(0.0, 1.0, 6), np.linspace(1.0, 2.0, 6))
    h.write_csv(tmp_path / 'rlt.csv')
    back = StepHistory.read_csv(tmp_path / 'rlt.csv')
    assert back.label == 'rlt' and back.dt == 0.01 and back.total_steps == 5
    for name in ('target', 'force', 'measured_displacement', 'force_test_time', 'attempts'):
        np.testing.assert_array_equal(getattr(back, name)[1:], getattr(h, name)[1:])
    (tmp_path / 'bad.csv').write_text('step,target\n0,0.0\n')
    from rlt_analysis.history import HistoryFileError
    with pytest.raises(HistoryFileError, match=r'bad.csv: not a history file of step, step_time'):
        StepHistory.read_csv(tmp_path / 'bad.csv')
