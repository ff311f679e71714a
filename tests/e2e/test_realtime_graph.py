"""Real-time runs of the three-process graph: the look-ahead stream rides out a stalled restart node and
gives the accelerated result; a stream starved past the limit makes the actuator abort safely by itself."""

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np

from rlt_analysis.bag import BagSource
from rlt_cli import RLT, node_pid, rlt, run_domain, run_env

# Five cycles of a 1.4-s fixed period: each cycle's load (<= 51 ms) + reset (1.2 s) covers the 1-s lead
# plus the 23-ms computation, so the waits are the period's, as when accelerated.
PERIOD_SETTINGS = ['--set', 'restart_node.cycle_period=1.4', '--set', 'restart_node.reset_duration=1.2',
                   '--set', 'restart_node.stream_lead=1.0', '--set', 'restart_node.hold_lead=1.0',
                   '--set', 'actuator_node.buffer_depth=1.2']
DURATION = ['--duration', '0.05']
STALL_S = 0.4  # the restart node is stopped this long (SIGSTOP): the host stalls seen here are 0.065-0.56 s


def _start(out: Path, *extra: str, figures: bool = False) -> subprocess.Popen:
    return subprocess.Popen([str(RLT), 'run', 'paper-simulation', '--method', 'rlt', '--clock', 'realtime',
                             *DURATION, '--quiet', '--out', str(out), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=run_env(RLT_REPORT_FIGURES='1' if figures else '0'))


def _wait_streaming(proc: subprocess.Popen, out: Path, samples: int = 1500, timeout: float = 60.0) -> None:
    """Until the actuator's /diagnostics report ``samples`` played (the stream is in its steady state)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.experimental import EventsExecutor

    from rlt_common import qos, topics
    played = [0]

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == 'actuator_node: playback':
                played[0] = max(played[0], int(next(kv.value for kv in st.values if kv.key == 'samples_played')))
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=run_domain(out, proc))
    node = rclpy.create_node('probe', context=ctx)
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag, qos.DIAGNOSTICS)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    deadline = time.monotonic() + timeout
    try:
        while played[0] < samples:
            ex.spin_once(timeout_sec=0.05)
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, 'the stream did not start'
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _stall(pid: int, seconds: float) -> None:
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(seconds)  # the stimulus: a process that does not run for this long
    finally:
        os.kill(pid, signal.SIGCONT)


def _diagnostics(bag: Path) -> dict[str, list[dict[str, str]]]:
    out: dict[str, list[dict[str, str]]] = {}
    for _topic, _ts, m in BagSource(bag).messages({'/diagnostics'}):
        for st in m.status:
            level = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
            out.setdefault(st.name, []).append({kv.key: kv.value for kv in st.values} | {'level': level})
    return out


def test_realtime_run_rides_out_a_stalled_restart_node_and_equals_accelerated(tmp_path):
    out = tmp_path / 'rt'
    p = _start(out, *PERIOD_SETTINGS, figures=True)  # its real-time timing figure is checked
    pid = node_pid('rlt_restart_module/restart_node', str(out), p)
    _wait_streaming(p, out)
    _stall(pid, STALL_S)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    bag = out / 'bags' / 'rlt'
    # Every setpoint and measurement block recorded, sample indices contiguous from 0 to the end.
    src = BagSource(bag)
    for topic in ('/rlt/setpoints', '/rlt/measurements'):
        idx = np.array([(m.sample_index, m.sample_count) for _t, _ts, m in src.messages({topic})])
        assert idx[0, 0] == 0 and np.array_equal(idx[1:, 0], np.cumsum(idx[:-1, 1])), topic
    diag = _diagnostics(bag)
    stream, play = diag['restart_node: setpoint stream'][-1], diag['actuator_node: playback'][-1]
    assert len(diag['actuator_node: playback']) >= 5  # published during the run, once a second
    # The stall reached the stream thread (a tick STALL_S late) and drained the buffer by about as much,
    # but never emptied it: no underrun, the specimen never knew.
    assert float(stream['lateness_max_s']) >= 0.9 * STALL_S
    assert int(play['underruns']) == 0 and play['level'] == 0
    # drained by about the stall from the level the buffer had reached: the 1-s lead or more (its depth is 1.2 s;
    # beside a CPU hog one run's minimum was 750 samples, which a drain measured from 1000 alone failed)
    lo, hi = float(play['buffer_level_min_samples']), float(play['buffer_level_max_samples'])
    assert hi >= 0.9 * 1000 and lo <= hi - 0.8 * STALL_S * 1000, (lo, hi)
    assert int(play['samples_played']) == int(stream['samples_sent'])
    rep = json.loads((out / 'report' / 'metrics.json').read_text())['runs']['rlt']
    assert rep['realtime']['playback']['underruns'] == 0 and rep['ended'] == 'finished'
    assert (out / 'report' / 'realtime_timing.png').stat().st_size > 10_000
    # With no underrun and the period's waits, real time and accelerated run the same samples: the
    # histories agree to rounding.
    o = rlt('offline', 'paper-simulation', '--method', 'rlt', *DURATION, *PERIOD_SETTINGS, '--out', str(tmp_path / 'o'))
    assert o.returncode == 0, o.stderr
    a = np.genfromtxt(out / 'histories' / 'rlt.csv', delimiter=',', names=True)
    b = np.genfromtxt(tmp_path / 'o' / 'histories' / 'rlt.csv', delimiter=',', names=True)
    # Not bitwise: the real-time playback evaluates the damper sample by sample, the accelerated one in blocks,
    # so forces differ in their last bits (1e-13 N seen) and targets by that over the frame's stiffness.
    assert np.max(np.abs(a['target'] - b['target'])) <= 1e-12 * np.max(np.abs(b['target']))
    assert np.max(np.abs(a['force'] - b['force'])) <= 1e-9 * np.max(np.abs(b['force']))
    np.testing.assert_allclose(np.diff(a['force_test_time'][1:]), np.diff(b['force_test_time'][1:]), atol=1e-9)


def test_starved_stream_makes_the_actuator_abort_safely(tmp_path):
    out = tmp_path / 'st'
    lead, limit = 0.2, 0.3
    p = _start(out, *PERIOD_SETTINGS, '--set', f'restart_node.stream_lead={lead}', '--set',
               f'restart_node.hold_lead={lead}', '--set', f'actuator_node.starvation_limit={limit}')
    pid = node_pid('rlt_restart_module/restart_node', str(out), p)
    _wait_streaming(p, out)
    _stall(pid, lead + limit + 1.0)  # longer than the lead plus the starvation limit
    _, err = p.communicate(timeout=120)
    assert p.returncode == 1 and 'setpoint stream starved for 300 ticks' in err, err
    bag = out / 'bags' / 'rlt'
    play = _diagnostics(bag)['actuator_node: playback'][-1]
    assert play['level'] == 2  # ERROR
    assert int(play['underruns']) >= 300 and int(play['longest_starvation_samples']) == 300
    assert float(play['command_m']) == 0.0  # returned to the initial state along the abort ramp
    rep = json.loads((out / 'report' / 'metrics.json').read_text())['runs']['rlt']
    assert rep['ended'] == 'aborted' and 'starved' in rep['stop']
    assert rep['recording']['messages'] > 100
