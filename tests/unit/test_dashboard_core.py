"""The dashboard's core without ROS or a browser (issue 19): bounded display series, the state a run's messages
build, its snapshot (size and cost for a 39-h test's worth), and the run facts, plan and token files."""

import json
import math
import os
import time
from types import SimpleNamespace as NS

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rlt_common.errors import ConfigError
from rlt_dashboard.run_facts import facts_from_config, plan_document, read_plan
from rlt_dashboard.series import StrideTrace, extreme_indices
from rlt_dashboard.state import DashboardState
from rlt_dashboard.web import dumps

S = 0x1234
TS = 1e-3  # s


def status(src, state, session=S, total=0, message=''):
    return NS(session=session, source=src, state=state, total_steps=total, message=message, method='rlt')


def block(cycle, first, n, phase=0, values=None, session=S, aborted=False, index=None, kind='setpoints'):
    v = np.asarray(values if values is not None else np.zeros(n), dtype=float)
    common = dict(session=session, cycle=cycle, attempt=1, phase=phase, sample_index=first if index is None else index,
                  cycle_sample=first, sample_count=n, held=False, aborted=aborted)
    if kind == 'setpoints':
        return NS(command=v, **common)
    return NS(displacement=v, velocity=np.zeros(n), force=1e4 * v, **common)


def force(step, f, rep=math.nan, flagged=False, repeats=0, session=S):
    return NS(session=session, step=step, force=f, displacement=0.0, command=0.0, attempts=1 + repeats,
              repeatability_error=rep, flagged=flagged, repeats=repeats, tracking_rms=1e-4, desired_rms=1e-3)


CONFIG = {'run': 'rlt-1', 'method': 'rlt', 'clock': 'realtime', 'case': {'name': 'paper-experiment'},
          'ground_motion': {'steps': 3700},
          'parameters': {'restart_node': {'sample_period': TS, 'dt': 0.01, 'repeat_tolerance': 0.02},
                         'actuator_node': {'stroke_limit': 0.25, 'velocity_limit': 0.5, 'acceleration_limit': 500.0,
                                           'jump_limit': 0.002, 'force_limit': 5e4, 'hardware': 'simulated'}}}


# -- display series -------------------------------------------------------------------------------------------
def test_stride_trace_keeps_at_most_its_capacity_and_the_exact_values_it_keeps():
    tr = StrideTrace(100)
    x = np.arange(37_000) * 1e-6
    for first in range(0, 37_000, 4096):  # a 37-s cycle in accelerated blocks
        n = min(4096, 37_000 - first)
        tr.add(first, n, command=x[first:first + n])
    idx, vals = tr.columns()
    assert 50 < len(idx) <= 100 and tr.stride == 512 and tr.received == 37_000
    assert np.all(idx % tr.stride == 0)
    np.testing.assert_array_equal(vals[:, 0], x[idx.astype(int)])  # kept samples are exact, not averaged
    assert np.all(np.isnan(vals[:, 1]))  # no measurement yet: a gap, not a zero
    tr.add(0, 37_000, displacement=2 * x, force=3.0)
    _idx, vals = tr.columns()
    np.testing.assert_array_equal(vals[:, 1], 2 * vals[:, 0])
    assert np.all(vals[:, 2] == 3.0)
    with pytest.raises(ValueError, match='capacity must be at least 2'):
        StrideTrace(1)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6) | st.just(math.nan), min_size=0, max_size=3000), st.integers(4, 500))
def test_extreme_indices_bound_the_points_and_keep_every_extreme(values, max_points):
    y = np.asarray(values, dtype=float)
    idx = extreme_indices(y, max_points)
    assert len(idx) <= max(max_points, len(y) if len(y) <= max_points else 0) or len(idx) <= max_points
    assert list(idx) == sorted(set(idx.tolist()))
    if len(y) and not np.all(np.isnan(y)):
        kept = y[idx]
        assert np.nanmax(kept) == np.nanmax(y) and np.nanmin(kept) == np.nanmin(y)  # no peak is lost
    if len(y):
        assert idx[0] == 0 and idx[-1] == len(y) - 1


# -- the state of a run ---------------------------------------------------------------------------------------
def test_state_follows_the_newest_run_and_drops_other_sessions():
    s = DashboardState()
    s.status(status('numerical_node', 0), 0.0)  # a start-up status of a new session starts showing it
    assert s.session == S
    s.force(force(1, 10.0, session=0x999), 0.1)  # another run in the domain: not shown
    s.force(force(1, 12.0), 0.1)
    assert s.last_step() == 1 and s.forces[1][0] == 12.0
    s.status(status('restart_node', 2, total=3700), 1.0)
    s.status(status('restart_node', 0, session=0x5678), 2.0)  # the next run starts: everything is its
    assert s.session == 0x5678 and s.last_step() == 0 and s.progress(2.0)['state'] == 'starting'
    fixed = DashboardState(session=S)
    fixed.status(status('restart_node', 0, session=0x5678), 0.0)
    assert fixed.session == S and not fixed.nodes  # given a session, it shows that one only


def test_the_next_run_of_one_command_starts_afresh_and_keeps_a_configuration_that_came_first():
    s = DashboardState()
    s.run_config(json.dumps(CONFIG))  # latched: it may come before the first status
    s.status(status('restart_node', 0), 0.0)
    assert s.facts.run == 'rlt-1' and s.facts.limits['stroke_limit'] == 0.25
    s.status(status('restart_node', 2), 1.0)
    s.force(force(1, 5.0), 1.5)
    s.status(status('restart_node', 3, message='done'), 2.0)
    s.status(status('restart_node', 4), 2.5)  # a late ABORTED of the same run changes nothing
    assert s.last_step() == 1
    s.status(status('restart_node', 0), 3.0)  # the command's next run: the same session, a new start
    assert s.last_step() == 0 and s.progress(3.0)['state'] == 'starting' and not s.aborts
    assert s.facts.run == 'rlt-1'  # the configuration stays until the next run's comes


def test_a_malformed_message_is_counted_and_the_others_go_on():
    from rlt_dashboard.state import fed
    s = DashboardState(session=S)
    bad = block(1, 0, 10, values=np.zeros(3), kind='measurements')  # 10 samples announced, 3 values
    fed(s, s.measurements, bad, 0.0)
    fed(s, s.measurements, block(1, 0, 10, kind='measurements'), 0.1)
    snap = s.snapshot(1.0)
    assert snap['feed_errors']['count'] == 1 and 'carries 3 values' in snap['feed_errors']['last']
    assert snap['series']['cycle']['samples'] == 10


def test_the_streams_own_sample_period_sets_the_time_axis_and_the_rates():
    s = DashboardState(session=S)
    sp = block(1, 0, 5, values=np.arange(5) * 1e-4)
    sp.sample_period = 2e-3  # a 500-Hz stream: the configuration (absent here) would have said 1 kHz
    s.setpoints(sp, 0.0)
    c = s.snapshot(0.0)['series']['cycle']
    assert c['t'] == [0.0, 0.002, 0.004, 0.006, 0.008]
    assert s.stream._peaks.values['velocity_limit'] == pytest.approx(1e-4 / 2e-3)


def test_snapshot_of_a_run_progress_limits_errors_and_the_return_to_rest():
    s = DashboardState(session=S)
    s.run_config(json.dumps(CONFIG))
    s.status(status('restart_node', 2, total=3700), 10.0)
    s.heartbeat(NS(session=S, source='restart_node'), 14.5)
    for i in range(1, 11):
        s.target(NS(session=S, step=i, displacement=-1e-4 * i), 10.0 + i)
        s.force(force(i, -100.0 * i, rep=0.001 * i, flagged=i == 7, repeats=1 if i == 4 else 0), 10.0 + i)
    # cycle 11: commands 0..0.01 m over 1000 samples, then a block lost on the display's best-effort reader
    cmd = np.linspace(0.0, 0.01, 1000)
    s.setpoints(block(11, 0, 500, values=cmd[:500]), 21.0)
    s.setpoints(block(11, 500, 500, values=cmd[500:]), 21.1)
    s.measurements(block(11, 0, 400, values=cmd[:400], kind='measurements'), 21.2)
    s.measurements(block(11, 600, 400, values=cmd[600:], kind='measurements'), 21.3)
    snap = json.loads(dumps(s.snapshot(20.0)))
    p = snap['progress']
    assert (p['step'], p['total'], p['cycle'], p['attempt'], p['state']) == (10, 3700, 11, 1, 'running')
    assert p['elapsed_s'] == pytest.approx(10.0) and p['left_s'] == pytest.approx(3690 * 1.0)  # extrapolated
    assert snap['display_missed'] == {'setpoints': 0, 'measurements': 1}
    health = {n['node']: n for n in snap['nodes']}
    assert health['restart_node']['heartbeat_age_s'] == pytest.approx(5.5)
    limits = {m['limit']: m for m in snap['limits']}
    assert limits['stroke_limit']['peak'] == pytest.approx(0.01) and limits['stroke_limit']['margin'] == pytest.approx(0.96)
    step = 0.01 / 999  # m per sample, across the block boundary too
    assert limits['velocity_limit']['peak'] == pytest.approx(step / TS, rel=1e-9)
    assert limits['jump_limit']['peak'] == pytest.approx(step, rel=1e-9)
    assert limits['force_limit']['peak'] == pytest.approx(100.0)  # 1e4 N/m x 0.01 m
    h = snap['series']['history']
    assert h['forces'] == 10 and h['force'][-1] == -1000.0 and h['flagged'] == [7] and h['repeated'] == [4]
    assert h['repeatability'][2] == pytest.approx(0.003) and h['tracking_pct'][0] == pytest.approx(10.0)
    c = snap['series']['cycle']
    assert c['cycle'] == 11 and len(c['t']) == 1000 and c['command'][999] == pytest.approx(0.01)
    assert c['displacement'][450] is None and c['displacement'][999] == pytest.approx(0.01)  # the gap shows
    assert snap['tolerance'] == 0.02 and snap['abort']['aborted'] is False
    # an operator stop: the streamed return, then the actuator's ABORTED at rest
    s.setpoints(block(11, 1000, 100, values=np.linspace(0.01, 0.0, 100), aborted=True), 22.0)
    assert s.snapshot(22.0)['abort']['returning'] is True
    s.status(status('restart_node', 4, message='operator stop (rlt/stop)'), 22.1)
    s.measurements(block(11, 1000, 100, values=np.linspace(0.01, 0.0, 100), aborted=True, kind='measurements'), 22.2)
    s.status(status('actuator_node', 4, message="followed the restart node's stop: returned to rest"), 22.3)
    ab = s.snapshot(23.0)['abort']
    assert ab['at_rest'] and not ab['returning'] and ab['displacement_m'] == 0.0
    assert ab['cause'] == 'restart_node: operator stop (rlt/stop)'  # the cause, not the follower


def test_a_39_hour_tests_worth_stays_small_and_cheap():
    """The paper's simulation case in real time: 3700 steps, the last cycle 37 s at 1 kHz (in 10-sample blocks as
    the real-time stream sends them). The page is sent a bounded snapshot, whatever the test's length."""
    s = DashboardState(session=S)
    s.run_config(json.dumps(CONFIG))
    s.status(status('restart_node', 2, total=3700), 0.0)
    rng = np.random.default_rng(1)
    for i in range(1, 3701):
        s.target(NS(session=S, step=i, displacement=1e-3 * np.sin(i / 50)), i)
        s.force(force(i, 800 * np.sin(i / 50) + rng.normal(), rep=abs(rng.normal(0, 0.005))), i)
    x = 1e-3 * np.sin(np.arange(37_000) / 500)
    t0 = time.process_time()
    for first in range(0, 37_000, 10):
        s.setpoints(block(3700, first, 10, values=x[first:first + 10]), 3700.0)
        s.measurements(block(3700, first, 10, values=x[first:first + 10], kind='measurements'), 3700.0)
    per_block = (time.process_time() - t0) / 7400
    assert per_block < 1e-3  # s of CPU per block: 100 blocks/s of each stream cost the dashboard under 20 %
    t0 = time.perf_counter()
    text = dumps(s.snapshot(3700.0))
    took = time.perf_counter() - t0
    snap = json.loads(text)
    assert snap['series']['history']['forces'] == 3700 and snap['series']['history']['shown'] <= 2000
    assert 1000 <= len(snap['series']['cycle']['t']) <= 2000 and snap['series']['cycle']['samples'] == 37_000
    assert len(text) < 400_000, len(text)  # bytes per full update (later updates send only what changed)
    assert took < 1.0, took


# -- run facts, plan, token -----------------------------------------------------------------------------------
def test_facts_plan_and_their_errors(tmp_path):
    f = facts_from_config(CONFIG)
    assert (f.run, f.case, f.method, f.total_steps, f.repeat_tolerance) == ('rlt-1', 'paper-experiment', 'rlt', 3700,
                                                                          0.02)
    assert f.limits['force_limit'] == 5e4 and facts_from_config({}).total_steps == 0
    path = tmp_path / 'p.json'
    path.write_text(json.dumps(plan_document(100.0, 1000, True, ((10.0, 100), (30.0, 400)))))
    p = read_plan(path)
    assert p.left(1, 5.0) == 90.0 and p.planned_left(2) == 70.0 and p.planned_left(0) == 100.0
    acc = plan_document(100.0, 1000, False, ((10.0, 100), (30.0, 400)))
    path.write_text(json.dumps(acc))
    assert read_plan(path).left(2, 8.0) == pytest.approx(8.0 * 600 / 400)  # wall time scales with the samples left
    for text, why in (('{', 'not JSON'), ('[]', 'not a dashboard plan'),
                      ('{"format": "rlt.dashboard_plan"}', 'malformed plan')):
        path.write_text(text)
        with pytest.raises(ConfigError, match=why) as e:
            read_plan(path)
        assert str(path) in str(e.value) and '\n' not in str(e.value)


def test_token_file_is_checked(tmp_path):
    from rlt_dashboard.dashboard_node import read_token
    t = tmp_path / 'token'
    t.write_text('abcdefghij\n')
    os.chmod(t, 0o644)
    with pytest.raises(ConfigError, match='open to other users'):
        read_token(str(t))
    os.chmod(t, 0o600)
    assert read_token(str(t)) == 'abcdefghij'
    t.write_text('two words\n')
    with pytest.raises(ConfigError, match='not a token'):
        read_token(str(t))
    with pytest.raises(ConfigError, match='cannot read'):
        read_token(str(tmp_path / 'missing'))


def test_dashboard_address_argument():
    from rlt_bringup.dashboard_run import parse_address
    assert parse_address('8765') == ('127.0.0.1', 8765)
    assert parse_address('0.0.0.0:0') == ('0.0.0.0', 0) and parse_address('[::1]:9000') == ('::1', 9000)
    for bad in ('', 'x', '70000', ':80'):
        with pytest.raises(ConfigError, match='expected \\[ADDRESS:\\]PORT'):
            parse_address(bad)


def test_the_dashboard_leaves_the_idle_class_once_the_graph_has_stopped():
    """rlt raises every thread of the run's dashboard to the normal class before it stops it, so a dashboard the
    busy host left behind catches up with the end (the return to rest) and pushes it to its pages."""
    import subprocess
    import sys

    from rlt_bringup.dashboard_run import normal_priority
    code = ('import os, threading, time; [os.sched_setscheduler(int(t), os.SCHED_IDLE, os.sched_param(0)) '
            'for t in os.listdir("/proc/self/task")]; threading.Thread(target=time.sleep, args=(30,)).start(); '
            'print(flush=True); time.sleep(30)')
    p = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE)
    try:
        assert p.stdout is not None and p.stdout.readline() == b'\n'  # both threads are up, in the idle class
        tids = [int(t) for t in os.listdir(f'/proc/{p.pid}/task')]
        assert len(tids) == 2 and {os.sched_getscheduler(t) for t in tids} == {os.SCHED_IDLE}
        assert normal_priority(p.pid)
        assert {os.sched_getscheduler(t) for t in tids} == {os.SCHED_OTHER}
    finally:
        p.kill()
        p.wait()
    assert not normal_priority(p.pid)  # a process that has gone: nothing to change, no error
