"""Interlocks without ROS: the limit checker, the bounded stop profile, peer liveness, the core's abort."""

import dataclasses
import math
import time

import numpy as np
import pytest

from rlt_actuator_sim.playback import end_outcome
from rlt_common.errors import ConfigError, SafetyError
from rlt_common.liveness import PeerWatch
from rlt_common.safety import SETTLE_TIME, LimitChecker, ReturnToRest, SafetyLimits, stop_profile
from rlt_common.stopping import FOLLOWED
from rlt_restart_module.core import RestartLoadingCore, StreamConfig

TS = 0.001
LIMITS = SafetyLimits(stroke=0.05, velocity=0.2, acceleration=50.0, jump=0.0005, force=5000.0, sample_period=TS)


def checker() -> LimitChecker:
    return LimitChecker(LIMITS, 0.0)


@pytest.mark.parametrize('command, message', [
    ([0.0, np.nan], 'non-finite command'),
    ([0.0001 * k for k in range(1, 5)] + [0.0601], r'command 0.0601 m exceeds the stroke limit 0.05 m \(here, \+4\)'),
    (np.cumsum(np.full(40, 0.00025)), 'command velocity 0.25 m/s exceeds the velocity limit 0.2 m/s'),
    (np.cumsum(np.arange(1, 4) * 0.00006), r'command acceleration 60 m/s\^2 exceeds the acceleration limit 50'),
    ([0.0004, 0.0011], r'setpoint jump 0.0007 m exceeds the jump limit 0.0005 m \(here, \+1\)'),
])
def test_each_command_limit_refuses_with_the_value_and_the_sample(command, message):
    with pytest.raises(SafetyError, match=message):
        checker().check_commands(np.asarray(command, dtype=float), len(command), False, 'here')


def test_stroke_limit_and_continuity_across_blocks():
    c = LimitChecker(SafetyLimits(0.05, 10.0, 1e6, 0.1, 5000.0, TS), 0.0)
    with pytest.raises(SafetyError, match='command 0.06 m exceeds the stroke limit 0.05 m'):
        c.check_commands(np.array([0.06]), 1, False, 'b')
    c = LimitChecker(SafetyLimits(0.05, 0.2, 120.0, 0.0005, 5000.0, TS), 0.0)
    ramp = np.arange(1, 11) * 0.0001  # 0.1 m/s from rest (100 m/s^2 at its start), within every limit
    c.check_commands(ramp, 10, False, 'b1')
    assert c.last_command == pytest.approx(0.001) and c.last_velocity == pytest.approx(0.1)
    with pytest.raises(SafetyError, match='jump'):  # the step from the previous block's last command
        c.check_commands(np.array([0.002]), 1, False, 'b2')
    c.check_commands(np.array([0.0011]), 1000, True, 'hold')  # one more step at 0.1 m/s, then it stops
    with pytest.raises(SafetyError, match=r'acceleration 150 m/s\^2 exceeds .* \(b3, \+0\)'):  # from rest at once
        c.check_commands(np.array([0.00125]), 1, False, 'b3')


def test_measurement_limits():
    c = checker()
    c.check_measurements(np.array([0.01, -0.02]), np.array([100.0, -4999.0]), 'ok')
    with pytest.raises(SafetyError, match='measured force -5001 N exceeds the force limit 5000 N'):
        c.check_measurements(np.array([0.0]), np.array([-5001.0]), 'm')
    with pytest.raises(SafetyError, match='measured displacement 0.051 m exceeds the stroke limit'):
        c.check_measurements(np.array([0.051]), np.array([0.0]), 'm')
    with pytest.raises(SafetyError, match='non-finite measurement'):
        c.check_measurements(np.array([0.0]), np.array([math.inf]), 'm')
    with pytest.raises(ConfigError, match='safety: velocity: must be a finite number > 0'):
        SafetyLimits(0.05, 0.0, 1.0, 1.0, 1.0, TS)


@pytest.mark.parametrize('seed', range(4))
def test_stop_profile_never_exceeds_its_bounds_and_ends_at_rest_on_target(seed):
    rng = np.random.default_rng(seed)
    for _ in range(300):
        p, v = rng.uniform(-0.05, 0.05), rng.uniform(-0.3, 0.3) * (rng.random() < 0.7)
        vmax, amax, target = rng.uniform(0.005, 0.2), rng.uniform(0.1, 20.0), rng.uniform(-0.01, 0.01)
        u = stop_profile(p, v, target, vmax, amax, TS)
        seq = np.concatenate(([p - v * TS, p], u, [target, target]))
        vel = np.diff(seq) / TS
        acc = np.diff(vel) / TS
        assert u[-1] == target
        # second differences average the piecewise-constant acceleration, so they keep its bound (to rounding)
        assert np.abs(acc).max() <= amax * (1 + 1e-6) + 1e-9
        assert np.abs(vel[1:]).max() <= max(vmax, abs(v)) * (1 + 1e-9) + 1e-12


def test_stop_profile_durations():
    # from rest, 20 mm at 0.05 m/s and 1 m/s^2: accelerate 0.05 s, cruise 0.35 s, brake 0.05 s
    assert len(stop_profile(0.02, 0.0, 0.0, 0.05, 1.0, TS)) == 450
    # moving away at 0.1 m/s: brake first (0.1 s, 5 mm further), then return the 25 mm
    u = stop_profile(0.02, 0.1, 0.0, 0.05, 1.0, TS)
    assert u.max() == pytest.approx(0.025, abs=1e-6) and len(u) == 100 + 550
    assert np.array_equal(stop_profile(0.0, 0.0, 0.0, 0.05, 1.0, TS), [0.0])  # already at rest there
    with pytest.raises(ValueError, match='max_velocity must be finite and > 0'):
        stop_profile(0.0, 0.0, 0.0, 0.0, 1.0, TS)


def test_the_return_to_rest_is_the_bounded_profile_then_the_settle_hold():
    Ts, v_max, a_max = 1e-3, 0.05, 10.0
    rest = ReturnToRest(0.001, v_max, a_max, Ts)
    assert rest.settle_time == SETTLE_TIME == 0.2 and rest.settle_samples == 200
    last, before = 0.012, 0.01195  # moving at 0.05 m/s away from d_0
    u = rest(last, before)
    profile = rest.profile(last, before)
    np.testing.assert_array_equal(u, np.concatenate((profile, np.full(200, 0.001))))
    np.testing.assert_array_equal(profile, stop_profile(last, (last - before) / Ts, 0.001, v_max, a_max, Ts))
    seq = np.concatenate(([before, last], u))
    v = np.diff(seq) / Ts
    # the motion under way is braked, never carried on: velocity and acceleration within their bounds
    assert np.abs(v).max() <= v_max * (1 + 1e-9) and np.abs(np.diff(v) / Ts).max() <= a_max * (1 + 1e-9)
    assert u[-201:].tolist() == [0.001] * 201  # the profile's last sample is d_0, then 200 held
    # No hold asked: the profile alone; a hold shorter than a sample is still one sample.
    np.testing.assert_array_equal(ReturnToRest(0.001, v_max, a_max, Ts, 0.0)(last, before), profile)
    assert ReturnToRest(0.0, v_max, a_max, Ts, 1e-4).settle_samples == 1


@pytest.mark.parametrize('field, value', [('max_velocity', 0.0), ('max_acceleration', -1.0),
                                          ('sample_period', math.nan), ('settle_time', -0.1)])
def test_a_return_to_rest_with_a_bad_bound_is_refused_naming_it(field, value):
    kw = dict(target=0.0, max_velocity=0.05, max_acceleration=10.0, sample_period=1e-3, settle_time=0.2)
    kw[field] = value
    with pytest.raises(ConfigError, match=field):
        ReturnToRest(**kw)


def _run(w, until, step=0.1, start=0.0, beats=('me',), gaps=()):
    """Tick ``w`` every ``step`` s from ``start`` to ``until``, the watcher's own heartbeat (and each name of
    ``beats``) arriving at every tick; no event at all within a ``(t0, t1)`` of ``gaps`` (the host stopped).
    Returns ``{t: lost}`` of the ticks where something was lost."""
    out = {}
    for t in np.arange(start, until + 1e-9, step):
        if any(t0 < t < t1 for t0, t1 in gaps):
            continue
        for name in beats:
            w.observe(name, t)
        lost = w.lost(t)
        if lost:
            out[round(float(t), 6)] = lost
    return out


def test_peer_watch_loses_a_silent_peer_only_after_the_timeout():
    w = PeerWatch(('restart_node',), timeout=1.0)
    assert w.lost(0.0) == []              # never seen: not its business
    w.observe('restart_node', 0.0)
    w.observe('stranger', 0.0)            # not watched
    lost = _run(w, 1.4, start=0.1)        # its own heartbeats keep arriving: the restart node's alone stopped
    assert min(lost) == pytest.approx(1.1) and lost[min(lost)] == [('restart_node', pytest.approx(1.1))]
    w.observe('restart_node', 1.5, finished=True)  # its last heartbeat says it ended: no longer watched
    assert _run(w, 3.0, start=1.6) == {}


def test_a_watcher_that_stalled_does_not_count_its_own_stall():
    w = PeerWatch(('numerical_node',), timeout=1.0)
    w.observe('numerical_node', 0.0)
    assert w.lost(0.1) == []
    assert w.lost(5.0) == []              # this node stalled 4.9 s: heartbeats may be queued; max_gap is credited
    # credited: up to max_gap (0.25 s) after the newest heartbeat it heard, the peer's at 0
    assert w.silence('numerical_node') == pytest.approx(0.25)
    lost = _run(w, 6.5, start=5.1)        # from then on it runs and hears its own: the peer's silence counts
    assert min(lost) == pytest.approx(5.9)  # 0.25 s + 0.8 s (5.1 .. 5.9): over one timeout of counted silence


def test_a_whole_host_stall_of_any_length_is_no_lost_node():
    """Every process stopped together (SIGSTOP of the host's processes, a swap storm): every heartbeat is late,
    the watcher's own among them; when they resume, no peer has been silent for more than max_gap extra."""
    for stall in (0.5, 3.0, 60.0):
        w = PeerWatch(('restart_node', 'recorder_node'), timeout=1.0)
        assert _run(w, 10.0 + stall, beats=('me', 'restart_node', 'recorder_node'),
                    gaps=[(2.0, 2.0 + stall)]) == {}, stall
        assert w.credit < 10.0 + 0.25 + 0.1


def test_when_every_heartbeat_stops_arriving_nothing_is_lost_but_the_first_to_stop_is():
    """The watcher runs but hears nobody, its own heartbeats included (its transport stalled): no peer is lost.
    A peer that stopped before, while the rest were heard, is still found once the rest are heard again."""
    w = PeerWatch(('actuator_node', 'numerical_node'), timeout=1.0)
    _run(w, 1.0, beats=('me', 'actuator_node', 'numerical_node'))
    assert _run(w, 3.0, start=1.1, beats=()) == {}  # 2 s in which nothing at all arrived
    # the actuator stopped (its process SIGSTOPped); the numerical node and the watcher's own go on
    lost = _run(w, 4.5, start=3.1, beats=('me', 'numerical_node'))
    first = min(lost)
    assert lost[first][0][0] == 'actuator_node' and 3.1 < first <= 4.5
    assert all(name == 'actuator_node' for _n in lost.values() for name, _s in _n)


def test_of_two_silent_peers_the_one_silent_longest_comes_first():
    w = PeerWatch(('numerical_node', 'actuator_node'), timeout=1.0)
    _run(w, 1.0, beats=('me', 'numerical_node', 'actuator_node'))
    _run(w, 1.5, start=1.1, beats=('me', 'numerical_node'))  # the actuator stops first
    lost = _run(w, 3.0, start=1.6)  # then the numerical node falls silent too
    assert [n for n, _s in lost[max(lost)]] == ['actuator_node', 'numerical_node']


def test_an_excused_peer_may_be_silent_longer_and_only_while_excused():
    # the numerical node computing a step with a model that holds the GIL (10 s here) cannot heartbeat
    w = PeerWatch(('numerical_node',), timeout=1.0)
    w.observe('numerical_node', 0.0)
    w.excuse('numerical_node', 10.0)
    lost = _run(w, 11.5, start=0.1)
    assert min(lost) == pytest.approx(11.1)  # a hang is still found, 1 + 10 s after its last heartbeat
    w.observe('numerical_node', 11.6)
    w.excuse('numerical_node', 0.0)  # its target arrived: the plain timeout again
    lost = _run(w, 13.0, start=11.7)
    assert min(lost) == pytest.approx(12.7)


def test_a_local_process_state_is_read_from_proc():
    import os
    import signal
    import subprocess
    import sys

    from rlt_common.liveness import process_start, process_state
    assert process_state(os.getpid(), process_start()) == 'running'
    assert process_state(os.getpid(), process_start() + 1) == 'exited'  # the pid names another process now
    assert process_state(0, 0) is None and process_state(os.getpid(), 0) is None
    child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(30)'])
    try:
        start = process_start(child.pid)
        os.kill(child.pid, signal.SIGSTOP)
        deadline = time.monotonic() + 5.0
        while process_state(child.pid, start) != 'stopped':
            assert time.monotonic() < deadline, process_state(child.pid, start)
            time.sleep(0.01)
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=5)
        assert process_state(child.pid, start) == 'exited'
    finally:
        if child.poll() is None:
            child.kill()


def test_a_starved_process_waits_for_a_cpu_and_a_hung_one_does_not():
    """The evidence that tells a peer starved of CPU from a hung one (rlt_common.liveness.RunQueueWatch): a busy
    process at SCHED_IDLE beside a spinner on the same core waits in the run queue for most of the time (it gets
    the core only when the spinner leaves it), a process blocked on a pipe (a deadlock) waits for nothing, and a
    SIGSTOPped one neither."""
    import os
    import signal
    import subprocess
    import sys

    from rlt_common.liveness import RunQueueWatch, run_queue_wait
    core = min(os.sched_getaffinity(0))
    spin = 'import os, sys; os.sched_setaffinity(0, {int(sys.argv[1])})\nwhile True: pass'
    starved = ('import os, sys; os.sched_setaffinity(0, {int(sys.argv[1])}); '
               'os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))\nwhile True: pass')
    kids = [subprocess.Popen([sys.executable, '-c', spin, str(core)]),
            subprocess.Popen([sys.executable, '-c', starved, str(core)]),
            subprocess.Popen([sys.executable, '-c', 'import sys; sys.stdin.read()'], stdin=subprocess.PIPE),
            subprocess.Popen([sys.executable, '-c', 'while True: pass'])]
    try:
        _spinner, hungry, blocked, stopped = kids
        time.sleep(0.5)  # each child has started and reached its loop or its read
        os.kill(stopped.pid, signal.SIGSTOP)
        watch = RunQueueWatch()
        for name, child in (('hungry', hungry), ('blocked', blocked), ('stopped', stopped)):
            assert run_queue_wait(child.pid) is not None
            watch.start(name, child.pid)
        t0 = time.monotonic()
        deadline = t0 + 10.0
        while time.monotonic() - t0 < 1.0 or watch.waited('hungry') < 0.5 * (time.monotonic() - t0):
            assert time.monotonic() < deadline, watch.waited('hungry')
            time.sleep(0.05)
        elapsed = time.monotonic() - t0
        # a blocked or stopped process is not runnable: a few ms at most (its start, its wake-ups)
        assert watch.waited('blocked') < 0.05 * elapsed and watch.waited('stopped') < 0.05 * elapsed
        assert watch.waited('hungry') <= elapsed + 0.01  # never more than the wall time (threads do not add up)
        watch.clear('hungry')  # heard: no baseline until the next silence
        assert watch.waited('hungry') == 0.0
        assert run_queue_wait(2 ** 22 + 12345) is None  # no such process
    finally:
        for child in kids:
            child.kill()
            child.wait(timeout=5)


def test_a_starved_peer_is_not_lost_until_its_cap_a_hung_one_on_time():
    """The rule the watchers apply (Heartbeats passes its RunQueueWatch to PeerWatch.lost): a peer's silence, less
    the time its process waited for a CPU (at most STARVED_CAP timeouts), is what counts against the timeout."""
    from rlt_common.liveness import STARVED_CAP, RunQueueWatch
    now = [0.0]
    waits = {1: 0, 2: 0}
    rq = RunQueueWatch(read=lambda pid: waits[pid], clock=lambda: now[0])
    w = PeerWatch(('starved', 'hung', 'other'), timeout=1.0)
    for t in np.arange(0.0, 1.0, 0.1):  # everyone beats for a second
        for name in w.peers:
            w.observe(name, t)
    rq.start('starved', 1)
    rq.start('hung', 2)
    t = 1.0
    while t < 3.0:  # then only 'other' (and so the delivery path is up): the other two fall silent
        t += 0.1
        now[0] = t - 0.9
        waits[1] = int(0.95 * now[0] * 1e9)  # runnable, waiting for a CPU 95 % of the time
        w.observe('other', t)
        lost = dict(w.lost(t, rq.waited))
        if t < 1.85:  # the last beats were at 0.9 s: nobody is lost before 1.9 s
            assert not lost
    assert 'hung' in lost and 'starved' not in lost, lost  # the hung one on time, the starved one kept
    assert dict(w.lost(t))['starved'] > 1.0  # without the evidence it would have been lost
    assert rq.waited('starved') == pytest.approx(0.95 * now[0])
    waits[1] = int(9e9)  # more waits than wall time (several threads): counted once
    assert rq.waited('starved') == pytest.approx(now[0])
    while t < 1.0 + STARVED_CAP + 1.5:  # starved beyond the cap: lost whatever the evidence
        t += 0.1
        now[0] = t - 0.9
        waits[1] = int(now[0] * 1e9)
        w.observe('other', t)
    assert 'starved' in dict(w.lost(t, rq.waited))


def test_a_stopped_peer_is_charged_the_wall_time_between_checks_that_saw_it_stopped():
    """rlt_common.liveness.StoppedWatch: a watcher that runs late (checks 1.9 s apart on a loaded host) still
    charges a SIGSTOPped peer the time between two checks that both saw it stopped; a glimpse of it stopped at one
    check only (the end of a whole-host stall, the peer resumed just after the watcher) charges nothing."""
    from rlt_common.liveness import StoppedWatch
    w = StoppedWatch()
    for t, stopped in ((0.0, False), (0.5, True), (2.4, True), (4.3, True)):
        w.check('restart_node', stopped, t)
    assert w.charged['restart_node'] == pytest.approx(3.8)
    w.clear('restart_node')  # heard again
    assert 'restart_node' not in w.charged
    stall = StoppedWatch()
    for t, stopped in ((0.0, False), (3.0, True), (3.1, False), (3.2, False)):
        stall.check('actuator_node', stopped, t)
    assert stall.charged.get('actuator_node', 0.0) == 0.0


def test_core_abort_returns_within_its_bounds_from_a_moving_load():
    cfg = StreamConfig(reset_duration=0.05, abort_velocity=0.02, abort_acceleration=3.0)
    core = RestartLoadingCore(cfg, paced=False)
    for i in range(1, 4):
        core.add_target(i, 0.004 * i, 0.0, 10)
    sent = []
    while len(sent) < 25:  # part-way through the load of the first cycle (0 -> 4 mm in 10 samples)
        sent.extend(core.next_block(1).command)
    core.abort('operator stop')
    rest = []
    while (sp := core.next_block(64)) is not None:
        rest.extend(sp.command)
    u = np.array(sent[-2:] + rest)
    v = np.diff(u) / TS
    a = np.diff(v) / TS
    assert rest[-1] == 0.0 and core.abort_reason == 'operator stop'
    assert np.abs(a).max() <= 3.0 * (1 + 1e-6) and np.abs(v[1:]).max() <= max(0.02, abs(v[0])) * (1 + 1e-9)


def test_the_return_to_rest_after_an_abort_says_so():
    """A stream that reaches its end block after an abort ended an aborted test: every block from the abort on
    carries ``aborted``, so the actuator never calls it the end of the test."""
    core = RestartLoadingCore(StreamConfig(reset_duration=0.05, abort_velocity=0.02, abort_acceleration=3.0),
                              paced=False)
    core.add_target(1, 0.004, 0.0, 10)
    before = [core.next_block(3) for _ in range(3)]
    core.abort('recorder_node aborted: disk full')
    after = []
    while (sp := core.next_block(64)) is not None:
        after.append(sp)
    assert not any(b.aborted for b in before)
    assert after and all(b.aborted for b in after) and after[-1].end_of_test
    ok, why = end_outcome(after[-1], '123 samples', 'operator stop (rlt/stop)')
    # an aborted test, whose cause the restart node gave: the actuator followed it (issue 9)
    assert not ok and why.startswith(f'{FOLLOWED} (operator stop (rlt/stop))')
    assert why.endswith('returned to the initial state and at rest')
    ok, why = end_outcome(after[-1], '123 samples')
    assert not ok and 'its status gives the cause' in why
    ok, why = end_outcome(dataclasses.replace(after[-1], aborted=False), '123 samples')
    assert ok and why == 'end of test after 123 samples; specimen at rest'
