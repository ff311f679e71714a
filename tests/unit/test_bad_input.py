"""Bad input the hostile-operator probes found (issue 7): every case gives one line on stderr naming the file,
key or value, and exit code 2, before anything starts; nothing else is raised."""

import json
import os
import signal
from pathlib import Path

import pytest
import yaml

from rlt_bringup.cli import main

SRC = Path(__file__).resolve().parents[2] / 'ros2_ws' / 'src'
CASE = SRC / 'rlt_bringup' / 'cases' / 'paper-simulation.yaml'
RECORD = SRC / 'rlt_numerical' / 'ground_motions' / 'RSN6_IMPVALL.I_I-ELC180.AT2'


@pytest.fixture(autouse=True)
def own_handlers(tmp_path, monkeypatch):
    """``rlt run`` installs its signal handlers: give pytest its own back afterwards; keep locks in tmp."""
    monkeypatch.setenv('RLT_LOCK_DIR', str(tmp_path / 'locks'))
    monkeypatch.chdir(tmp_path)
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGUSR1,
                                               signal.SIGUSR2)}
    yield
    for s, h in saved.items():
        signal.signal(s, h)


def one_line_error(capsys, argv, *fragments):
    code = main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith('rlt')]
    errors = [ln for ln in lines if 'error' in ln]
    assert code == 2, err
    assert len(errors) == 1 and len(err.strip().splitlines()) == 1, err
    for f in fragments:
        assert f in errors[0], (f, errors[0])
    assert 'Traceback' not in err
    return errors[0]


def case_with(tmp_path, mutate, name='case.yaml') -> Path:
    data = yaml.safe_load(CASE.read_text())
    mutate(data)
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def at2_with_dt(tmp_path, dt: str) -> Path:
    lines = RECORD.read_text().splitlines()
    lines[3] = f'NPTS=  5372, DT= {dt} SEC'
    p = tmp_path / 'bad.AT2'
    p.write_text('\n'.join(lines) + '\n')
    return p


@pytest.mark.parametrize('dt', ['.01.0', '-', 'x', '.', '1e', '0', 'nan'])
def test_an_at2_with_a_bad_dt(tmp_path, capsys, dt):
    at2 = at2_with_dt(tmp_path, dt)
    case = case_with(tmp_path, lambda d: d['nodes']['numerical_node']['ros__parameters'].update(
        ground_motion_file=str(at2)))
    one_line_error(capsys, ['run', str(case), '--out', str(tmp_path / 'o')], str(at2), 'DT')


def test_a_duration_shorter_than_a_step(tmp_path, capsys):
    one_line_error(capsys, ['run', 'paper-simulation', '--duration', '0.0001', '--out', str(tmp_path / 'o')],
                   'duration 0.0001 s is less than one step')


@pytest.mark.parametrize('content, fragment', [
    (os.urandom(300) + b'\xff\xfe', 'not a text file'),
    (b'', 'empty case file'),
    (b'\n# only a comment\n', 'empty case file'),
    (b'name: x\n', 'nodes: missing'),
    (b'- a\n- list\n', 'must be a mapping, got list'),
    (b'nodes: {numerical_node: {ros__parameters: {dt: 2001-13-45}}}\n', 'invalid value'),
    (b'a\x00b: 1\n', 'not a text file'),
])
def test_a_case_file_that_is_not_a_case(tmp_path, capsys, content, fragment):
    p = tmp_path / 'c.yaml'
    p.write_bytes(content)
    one_line_error(capsys, ['run', str(p), '--out', str(tmp_path / 'o')], str(p), fragment)


def test_set_and_duration_both_naming_the_duration(tmp_path, capsys):
    one_line_error(capsys, ['run', 'paper-simulation', '--set', 'numerical_node.duration=heavy', '--duration', '2',
                            '--out', str(tmp_path / 'o')], 'numerical_node.duration=heavy', '--duration 2.0')
    one_line_error(capsys, ['run', 'paper-simulation', '--set', 'numerical_node.duration=heavy',
                            '--out', str(tmp_path / 'o')], 'duration', "'heavy'")


@pytest.mark.parametrize('text, fragment', [("--drop 'x", 'cannot be split'),
                                            ('--drop 2', '--drop: must be in [0, 1), got 2.0'),
                                            ('--drop x', "--drop: invalid float value: 'x'"),
                                            ('--frobnicate', 'unrecognized arguments: --frobnicate'),
                                            ('--port 99999', '--port')])
def test_emulator_arguments_the_emulator_refuses(tmp_path, capsys, text, fragment):
    one_line_error(capsys, ['run', 'paper-simulation', '--backend', 'udp', f'--emulator-args={text}',
                            '--out', str(tmp_path / 'o')], '--emulator-args', fragment)


@pytest.mark.parametrize('key, value, limit', [('abort_velocity', 0.05, 'velocity_limit'),
                                               ('abort_acceleration', 10.0, 'acceleration_limit')])
def test_an_abort_return_faster_than_the_limits_it_protects(tmp_path, capsys, key, value, limit):
    small = {'velocity_limit': 0.01, 'acceleration_limit': 5.0}[limit]
    one_line_error(capsys, ['run', 'paper-simulation', '--set', f'actuator_node.{limit}={small}',
                            '--out', str(tmp_path / 'o')], f'nodes.actuator_node.{key}', f'exceeds {limit}')


def test_a_restart_return_faster_than_the_actuator_limits(tmp_path, capsys):
    one_line_error(capsys, ['run', 'paper-simulation', '--set', 'actuator_node.velocity_limit=0.04',
                            '--set', 'actuator_node.abort_velocity=0.03', '--out', str(tmp_path / 'o')],
                   'nodes.restart_node.abort_velocity', "actuator's velocity_limit 0.04")


def test_metadata_of_random_bytes(tmp_path, capsys):
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'metadata.yaml').write_bytes(os.urandom(500) + b'\xff')
    (bag / 'bag.mcap').write_bytes(b'x')
    from rlt_analysis.report import main as report_main
    assert report_main([str(bag), '--out', str(tmp_path / 'rep')], prog='rlt report') == 2
    err = capsys.readouterr().err
    assert err.strip() == f'rlt report: error: {bag / "metadata.yaml"}: not rosbag2 metadata (not text: byte ' \
                          f'{err.split("byte ")[1].split(" ")[0]} is not UTF-8)'


def test_a_bag_that_ends_before_the_start_gate_is_reported(tmp_path, capsys):
    """No stream topic was ever recorded (stopped during start-up): the report says so, no stray exception."""
    from test_recording import RELIABLE, find_msg

    from rlt_analysis.report import main as report_main
    from rlt_bringup.case import load_case
    from rlt_bringup.provenance import run_config_document
    from rlt_recorder.recording import Recording
    rec = Recording(tmp_path / 'early', 'mcap', find_msg)
    assert rec.add_topic('/rlt/status', 'rlt_msgs/msg/TestStatus', [RELIABLE])
    rec.set_custom('rlt.run_config', json.dumps(run_config_document(
        load_case('paper-simulation').run_config('rlt', duration=0.1))))
    rec.close('SIGINT')
    assert report_main([str(tmp_path / 'early'), '--out', str(tmp_path / 'rep')], prog='rlt report') == 0
    err = capsys.readouterr().err
    assert 'the record stops at step 0/10' in err
    m = json.loads((tmp_path / 'rep' / 'metrics.json').read_text())
    assert m['runs']['rlt']['ended'] == 'truncated' and m['runs']['rlt']['completed_steps'] == 0


@pytest.mark.parametrize('setting,fragment', [
    ('restart_node.restart_window=-0.5', 'restart_window'),
    ('restart_node.restart_window=0.015', 'restart_window'),  # not a multiple of dt = 0.01 s
    ('restart_node.window_check_every=0', 'window_check_every'),
    ('restart_node.runup_duration=0.05', 'runup_duration'),  # the run-ups would need over 90 % of 0.5 m/s
])
def test_a_bad_restart_window_is_refused_naming_the_parameter_before_anything_starts(tmp_path, capsys, setting,
                                                                                      fragment):
    one_line_error(capsys, ['run', 'paper-simulation', '--method', 'rlt-window', '--set', setting, '--out',
                            str(tmp_path / 'o')], fragment)
    assert not (tmp_path / 'o' / 'bags').exists()  # nothing started


@pytest.mark.parametrize('value', ['yes', '2', 'off', ' 0x'])
def test_a_bad_report_figures_setting_is_one_line_before_anything_runs(tmp_path, capsys, monkeypatch, value):
    monkeypatch.setenv('RLT_REPORT_FIGURES', value)
    out = tmp_path / 'o'
    one_line_error(capsys, ['run', 'paper-simulation', '--out', str(out)], 'RLT_REPORT_FIGURES', repr(value))
    assert not out.exists()  # refused before the folder, the domain or any node
