"""The controller protocol as a contract, as a lab meets it: the conformance kit and the key as programs, a
controller guessing the feedback timing wrong caught in the first cycles of a test, a hostile link's datagrams
refused and counted in metrics.json with the results of a clean run, and a refused arming that leaves no
traceback."""

import json
import re
import socket
import stat
import subprocess
import time
from pathlib import Path

import numpy as np

from rlt_cli import RLT, rlt, run_env

BASE = ['run', 'paper-simulation', '--method', 'rlt', '--quiet']


def _emulator(tmp_path: Path, *args: str) -> tuple[subprocess.Popen, int]:
    port_file = tmp_path / f'port-{time.monotonic_ns()}'
    emu = subprocess.Popen([str(RLT), 'emulator', '--port', '0', '--port-file', str(port_file), *args],
                           stderr=subprocess.PIPE, text=True, env=run_env())
    deadline = time.monotonic() + 30
    while not (port_file.exists() and port_file.read_text().strip()):
        assert emu.poll() is None and time.monotonic() < deadline, emu.communicate()
        time.sleep(0.05)
    return emu, int(port_file.read_text())


def _stop(emu: subprocess.Popen) -> str:
    emu.terminate()
    return emu.communicate(timeout=30)[1]


def test_keygen_and_the_conformance_kit_pass_the_emulator_and_fail_a_broken_one(tmp_path):
    key = tmp_path / 'lab.key'
    r = rlt('keygen', str(key))
    assert r.returncode == 0 and stat.S_IMODE(key.stat().st_mode) == 0o600, r.stderr
    r = rlt('keygen', str(key))
    assert r.returncode == 2 and r.stderr.strip() == f'rlt keygen: error: {key}: exists; a key is never overwritten ' \
                                                     '(remove it first, or --force)'
    for defect, want in (('none', 0), ('hold-first-sample', 1)):
        emu, port = _emulator(tmp_path, '--key-file', str(key), '--defect', defect)
        try:
            r = rlt('controller-test', f'127.0.0.1:{port}', '--key-file', str(key), timeout=120)
        finally:
            _stop(emu)
        assert r.returncode == want, r.stdout + r.stderr
        last = r.stdout.strip().splitlines()[-1]
        if want == 0:
            assert last == 'rlt controller-test: 20 of 20 requirements passed', r.stdout
            assert re.search(r'^R12 +3\.2 +pass', r.stdout, re.M) and 'protocol version 2' in r.stdout
        else:
            assert last == 'rlt controller-test: 19 of 20 requirements passed; R10 (7.3) FAIL', r.stdout
    r = rlt('controller-test', '127.0.0.1:99999')
    assert r.returncode == 2 and "rlt controller-test: error: controller-test: HOST:PORT: '127.0.0.1:99999'" in r.stderr


def test_a_controller_that_measures_after_the_command_is_caught_in_the_first_cycles_and_stops_at_rest(tmp_path):
    out = tmp_path / 'late'
    r = rlt(*BASE, '--duration', '2', '--out', str(out), '--backend', 'udp', '--emulator-args',
            '--defect feedback-after-command')
    assert r.returncode == 1, r.stderr
    why = 'its feedback answers the command of the same sample'
    m = re.search(r'the test was aborted at step (\d+)/200, .*actuator_node: controller 127\.0\.0\.1:\d+: ' + why, r.stderr)
    assert m and int(m.group(1)) <= 30, r.stderr  # two 1000-sample windows: the first cycles of a full restart
    assert 'not before as it declared (docs/controller_protocol.md section 3)' in r.stderr
    assert 'the controller returns the specimen to the initial state itself' in r.stderr
    link = json.loads((out / 'metrics.json').read_text())['controller_link']['rlt']
    assert link['timing_suspect'] >= 2 and link['timing_rho'] > 0.2 and link['protocol_version'] == 2
    log = (out / 'logs' / 'rlt-actuator_node.log').read_text()
    assert 'warning: controller' in log and why in log  # warned on the first window, aborted on the second


def _history(out: Path) -> dict[str, np.ndarray]:
    import csv
    rows = list(csv.DictReader((out / 'histories' / 'rlt.csv').open()))
    return {k: np.array([float(r[k]) for r in rows]) for k in ('target', 'force')}


def test_a_hostile_links_datagrams_are_refused_counted_in_metrics_and_change_nothing(tmp_path):
    r = rlt(*BASE, '--duration', '1', '--out', str(tmp_path / 'clean'), '--backend', 'udp')
    assert r.returncode == 0, r.stderr
    out = tmp_path / 'hostile'
    r = rlt(*BASE, '--duration', '1', '--out', str(out), '--backend', 'udp', '--emulator-args', '--hostile 0.02')
    assert r.returncode == 0, r.stderr
    assert re.search(r'^rlt: rlt: controller link, protocol version 2: \d+ datagrams accepted, \d+ refused \(bad_tag '
                     r'\d+, length \d+, non_finite \d+, replayed \d+\); feedback timing: 0 of \d+ windows suspect$',
                     r.stderr, re.M), r.stderr
    clean, got = _history(tmp_path / 'clean'), _history(out)
    np.testing.assert_array_equal(got['target'], clean['target'])
    np.testing.assert_array_equal(got['force'], clean['force'])
    link = json.loads((out / 'metrics.json').read_text())['controller_link']['rlt']
    for reason in ('bad_tag', 'replayed', 'length', 'non_finite'):
        assert link[f'refused_{reason}'] > 0, link
    assert link['refused'] == sum(link[f'refused_{k}'] for k in ('bad_tag', 'replayed', 'length', 'non_finite'))
    clean_link = json.loads((tmp_path / 'clean' / 'metrics.json').read_text())['controller_link']['rlt']
    assert clean_link['refused'] == 0 and clean_link['protocol_version'] == 2
    report = json.loads((out / 'report' / 'metrics.json').read_text())['runs']['rlt']['controller_link']
    assert report['refused_bad_tag'] == link['refused_bad_tag']  # the report shows them too
    log = (out / 'logs' / 'rlt-actuator_node.log').read_text()
    assert 'refused a datagram (bad_tag)' in log and log.count('refused a datagram (bad_tag)') < link['refused_bad_tag']
    r = rlt(*BASE, '--duration', '1', '--out', str(tmp_path / 'flood'), '--backend', 'udp', '--emulator-args',
            '--hostile 0.6')
    assert r.returncode == 1 and re.search(r'datagrams refused \(limit 50%\), most for \w+', r.stderr), r.stderr


def _displace(port: int, by: float = 1e-3) -> None:
    """Open a version 1 session on the controller at ``port`` and move it ``by`` (m), then leave it there."""
    from rlt_actuator_sim import protocol as pr
    from rlt_actuator_sim.protocol import Datagram, MessageType
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(('127.0.0.1', 0))
        s.settimeout(5.0)
        s.sendto(pr.encode(Datagram(MessageType.HELLO, 1, values=np.array([1e-3]))), ('127.0.0.1', port))
        assert pr.decode(s.recv(65535)).type is MessageType.WELCOME
        s.sendto(pr.encode(Datagram(MessageType.COMMAND, 2, 0, 50, values=np.full(50, by))), ('127.0.0.1', port))
        assert pr.decode(s.recv(65535)).type is MessageType.FEEDBACK


def test_a_controller_not_at_rest_is_refused_with_one_line_and_no_traceback(tmp_path):
    emu, port = _emulator(tmp_path, '--heartbeat-timeout', '3600', '--stop-grace', '0.5')  # stays displaced
    try:
        _displace(port)
        out = tmp_path / 'x'
        r = rlt(*BASE, '--duration', '0.1', '--out', str(out), '--backend', 'udp', '--controller', f'127.0.0.1:{port}')
    finally:
        _stop(emu)
    assert r.returncode == 2, r.stderr
    err = [line for line in r.stderr.splitlines() if 'error' in line]
    assert err == [f'rlt: error: actuator_node: cannot arm: controller 127.0.0.1:{port} refused the session: not at '
                   'rest (the actuator is not at rest at its initial position); status 0x0100'], r.stderr
    log = (out / 'logs' / 'rlt-actuator_node.log').read_text()
    assert log.count('cannot arm:') == 1, log
    for f in (out / 'logs').glob('*.log'):
        text = f.read_text(errors='replace')
        assert 'Traceback' not in text and 'RCLError' not in text, f'{f}:\n{text[-3000:]}'
