"""The graph through the UDP bridge and the controller emulator (separate processes), and the controlled
aborts that lost peers cause across processes, each leaving a readable bag."""

import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from rlt_analysis.bag import BagSource
from rlt_cli import RLT, node_pid, procs, rlt, run_env
from rlt_common.stopping import FOLLOWED

FAULTS = '--drop 0.03 --duplicate 0.03 --reorder 0.03 --fault-seed 7'


def _history(out: Path, run: str = 'rlt') -> dict[str, np.ndarray]:
    import csv
    rows = list(csv.DictReader((out / 'histories' / f'{run}.csv').open()))
    return {k: np.array([float(r[k]) for r in rows]) for k in ('target', 'force', 'measured_displacement')}


def test_the_paper_case_through_bridge_and_emulator_equals_the_simulated_backend(tmp_path):
    """A short record of the paper case, through the UDP bridge and the emulator process with 3 % of the
    emulator's datagrams lost, duplicated and reordered, in both loading modes: the simulated result to
    rounding, and the recording lossless."""
    base = ['run', 'paper-simulation', '--method', 'rlt', '--duration', '0.5', '--quiet']
    r = rlt(*base, '--out', str(tmp_path / 'sim'))
    assert r.returncode == 0, r.stderr
    ref = _history(tmp_path / 'sim')
    for mode in ('stream', 'upload'):
        out = tmp_path / mode
        r = rlt(*base, '--out', str(out), '--backend', 'udp', '--bridge-mode', mode, '--emulator-args', FAULTS)
        assert r.returncode == 0, r.stderr
        assert 'no loss on the topics announced by 4 nodes' in r.stderr
        got = _history(out)
        np.testing.assert_array_equal(got['target'], ref['target'])
        np.testing.assert_allclose(got['force'], ref['force'], rtol=0, atol=1e-12 * np.abs(ref['force']).max())
        log = (out / 'logs' / 'rlt-controller_emulator.log').read_text()
        assert '1 sessions' in log and '0 aborts' in log
        counts = {k: int(v) for v, k in re.findall(r'(\d+) (duplicates|nacks|resends)', log)}
        assert sum(counts.values()) > 0, log  # the injected faults were met and overcome
        info = json.loads((out / 'metrics.json').read_text())['runs']['rlt']
        assert info['controller_emulator']['exit_code'] == 0


def _start(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([str(RLT), 'run', 'paper-simulation', '--method', 'rlt', '--duration', '8', '--quiet',
                             '--out', str(out), *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=run_env())


def _wait_bag(out: Path, proc: subprocess.Popen, size: int = 2_000_000) -> None:
    mcap = out / 'bags' / 'rlt' / 'rlt.mcap'
    deadline = time.monotonic() + 90
    while not (mcap.exists() and mcap.stat().st_size > size):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, 'the run did not start recording'
        time.sleep(0.05)


def _statuses(bag: Path) -> list:
    return [m for _t, _ts, m in BagSource(bag).messages({'/rlt/status'})]


def _hang_run(out: Path, exe: str, *settings: str) -> None:
    """A run during which the node ``exe`` hangs for 3 s (SIGSTOP: alive for DDS, silent for its peers);
    it must end as aborted (exit code 1)."""
    p = _start(out, *settings)
    pid = node_pid(exe, str(out), p)
    _wait_bag(out, p)
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(3.0)
    finally:
        os.kill(pid, signal.SIGCONT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 1, err


def test_a_hung_numerical_node_is_lost_by_heartbeat_and_the_test_stops_at_rest(tmp_path):
    out = tmp_path / 'hang'
    _hang_run(out, 'rlt_numerical/numerical_node', '--set', 'restart_node.heartbeat_timeout=1.0')
    bag = out / 'bags' / 'rlt'
    st = _statuses(bag)  # the bag is readable and holds the whole story
    restart = [s for s in st if s.source == 'restart_node' and s.state == 4]
    assert restart and 'numerical_node lost: no heartbeat for' in restart[-1].message
    act = [s for s in st if s.source == 'actuator_node']
    # the actuator played the return and the end block: at rest at d_0, ABORTED as it followed that stop
    assert act[-1].state == 4 and act[-1].message.startswith(FOLLOWED), act[-1].message
    assert act[-1].message.endswith('returned to the initial state and at rest'), act[-1].message
    beats = [m for _t, _ts, m in BagSource(bag).messages({'/rlt/heartbeat'})]
    assert {m.source for m in beats} == {'numerical_node', 'restart_node', 'actuator_node', 'recorder_node'}
    run = json.loads((out / 'report' / 'metrics.json').read_text())['runs']['rlt']
    assert run['ended'] == 'aborted' and 0 < run['completed_steps'] < 800


@pytest.mark.parametrize('how', ['kill', 'hang'])
def test_a_lost_controller_aborts_the_test_and_the_bag_is_closed(tmp_path, how):
    out = tmp_path / how
    p = _start(out, '--backend', 'udp', '--set', 'actuator_node.controller_heartbeat_timeout=0.5')
    pid = node_pid('controller_emulator', str(out), p)  # this run's: its --params-file is under out
    _wait_bag(out, p)
    os.kill(pid, signal.SIGKILL if how == 'kill' else signal.SIGSTOP)
    try:
        _, err = p.communicate(timeout=120)
    finally:
        if how == 'hang':
            try:
                os.kill(pid, signal.SIGCONT)
            except ProcessLookupError:
                pass  # the runner has stopped it already (SIGINT, then SIGKILL after its grace)
    assert p.returncode == 1, err
    st = _statuses(out / 'bags' / 'rlt')
    act = [s for s in st if s.source == 'actuator_node' and s.state == 4]
    assert act, [s.message for s in st]
    msg = act[-1].message
    assert ('silent for' in msg or 'did not answer' in msg) and 'controller 127.0.0.1:' in msg, msg
    assert 'return' in msg  # the controller was told to return to rest on its own
    restart = [s for s in st if s.source == 'restart_node' and s.state == 4]
    assert restart and 'actuator' in restart[-1].message


@pytest.mark.parametrize('node, watchers', [
    ('rlt_actuator_sim/actuator_node', {'restart_node': 'actuator_node lost: no heartbeat for'}),
    ('rlt_restart_module/restart_node', {'actuator_node': 'restart_node lost: no heartbeat for',
                                         'numerical_node': 'restart_node lost: no heartbeat for'}),
], ids=['actuator', 'restart'])
def test_a_hung_node_is_lost_by_the_heartbeats_of_its_watchers(tmp_path, node, watchers):
    out = tmp_path / 'hang'
    _hang_run(out, node, *(f'--set={n}.heartbeat_timeout=1.0' for n in ('restart_node', 'actuator_node',
                                                                         'numerical_node')))
    st = _statuses(out / 'bags' / 'rlt')
    for watcher, text in watchers.items():
        aborted = [s for s in st if s.source == watcher and s.state == 4]
        assert aborted and text in aborted[-1].message, [s.message for s in st if s.source == watcher]
    if 'actuator_node' in watchers:  # it returned to rest on its own, within the bounds, and recorded it
        ret = [m for _t, _ts, m in BagSource(out / 'bags' / 'rlt').messages({'/rlt/abort_setpoints'})]
        u = np.array(ret[-1].command)
        assert u[-1] == 0.0 and np.abs(np.diff(u, 2)).max() / 1e-6 <= 10.0 * (1 + 1e-6)


def test_a_whole_host_stall_is_no_lost_node(tmp_path):
    """Every process of the run stopped together for 3 s (SIGSTOP: a host that froze, a paused VM, a swap storm),
    then resumed, under a 1-s heartbeat timeout: every heartbeat was late, the watchers' own among them, so no
    node is lost (rlt_common.liveness); the test goes on and finishes every step, nothing aborted."""
    out = tmp_path / 'stall'
    p = _start(out, *(f'--set={n}.heartbeat_timeout=1.0' for n in ('restart_node', 'actuator_node', 'numerical_node')))
    node_pid('rlt_recorder/recorder_node', str(out), p)
    _wait_bag(out, p)
    pids = set(procs(str(out))) | {p.pid}  # rlt, the three nodes and the recorder
    assert len(pids) >= 5, pids
    for pid in pids:
        os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(3.0)
    finally:
        for pid in pids:
            os.kill(pid, signal.SIGCONT)
    _, err = p.communicate(timeout=180)
    assert p.returncode == 0, err
    st = _statuses(out / 'bags' / 'rlt')
    assert not [s.message for s in st if s.state == 4]  # nobody aborted
    assert {s.source for s in st if s.state == 3} >= {'numerical_node', 'restart_node', 'actuator_node'}
    run = json.loads((out / 'report' / 'metrics.json').read_text())['runs']['rlt']
    assert run['ended'] == 'finished' and run['completed_steps'] == 800, run


def test_a_realtime_graph_uploading_to_the_controller_clock_equals_the_accelerated_run(tmp_path):
    """Real time with the controller's clock playing (upload mode): each 10-ms block forwarded as a trajectory
    as it arrives, the emulator playing them from its queue at 1 kHz; no underrun, so the histories are the
    accelerated simulated run's to rounding."""
    settings = ['--set', 'restart_node.cycle_period=1.4', '--set', 'restart_node.reset_duration=1.2',
                '--set', 'restart_node.stream_lead=1.0', '--set', 'restart_node.hold_lead=1.0',
                '--set', 'actuator_node.buffer_depth=1.2']
    base = ['run', 'paper-simulation', '--method', 'rlt', '--duration', '0.05', '--quiet', *settings]
    r = rlt(*base, '--out', str(tmp_path / 'acc'), '--clock', 'accelerated')
    assert r.returncode == 0, r.stderr
    out = tmp_path / 'rt'
    r = rlt(*base, '--out', str(out), '--clock', 'realtime', '--backend', 'udp', '--bridge-mode', 'upload')
    assert r.returncode == 0, r.stderr
    ref, got = _history(tmp_path / 'acc'), _history(out)
    np.testing.assert_allclose(got['force'], ref['force'], rtol=0, atol=1e-9 * np.abs(ref['force']).max())
    play = json.loads((out / 'report' / 'metrics.json').read_text())['runs']['rlt']['realtime']['playback']
    assert play['underruns'] == 0 and play['samples_played'] > 9000 and play['buffer_level_min_s'] > 0.5
    log = (out / 'logs' / 'rlt-controller_emulator.log').read_text()
    assert 'clock realtime' in log and ' 0 aborts' in log
    assert int(re.search(r'(\d+) trajectories', log).group(1)) > 900  # one per 10-ms block


def test_no_controller_is_a_one_line_error_and_nothing_moves(tmp_path):
    from rlt_bringup.graph import free_udp_port
    port = free_udp_port()  # nobody listens there
    r = rlt('run', 'paper-simulation', '--method', 'rlt', '--duration', '0.1', '--quiet', '--out', str(tmp_path / 'x'),
            '--controller', f'127.0.0.1:{port}', '--set', 'actuator_node.bridge_retries=3')
    assert r.returncode == 2, r.stderr
    err = [line for line in r.stderr.splitlines() if 'error' in line]
    assert err == [f'rlt: error: actuator_node: cannot arm: no controller answers at 127.0.0.1:{port} '
                   '(HELLO version 1 sent 4 times); start it first (rlt emulator, or the lab controller)'], r.stderr


def test_rlt_emulator_takes_its_own_options(tmp_path):
    """``rlt emulator`` passes every option to the emulator; a bad one is its one-line error."""
    r = rlt('emulator', '--port', '0', '--params-file', str(tmp_path / 'missing.yaml'))
    assert r.returncode == 2 and r.stderr.strip().startswith('rlt emulator: error: ') and 'missing.yaml' in r.stderr
    r = rlt('emulator', '--help')
    assert r.returncode == 0 and r.stdout.startswith('usage: rlt emulator') and '--reorder' in r.stdout
