"""The three real nodes in one process on one executor, against the offline run of the same cores."""

import math
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter

from rlt_actuator_sim.actuator_node import ActuatorNode, arm
from rlt_bringup.case import load_case
from rlt_bringup.offline import run_offline
from rlt_common import qos, topics
from rlt_common.safety import SETTLE_TIME, stop_profile
from rlt_common.stopping import FOLLOWED
from rlt_msgs.msg import LoadingTarget, MeasurementBlock, RestoringForce, TestStatus
from rlt_numerical.numerical_node import NumericalNode
from rlt_restart_module.restart_node import RestartNode

CASE = Path(__file__).resolve().parents[2] / 'ros2_ws/src/rlt_bringup/cases/paper-simulation.yaml'
SETTLE = round(SETTLE_TIME / 0.001)  # samples held at d_0 after an abort's return (1 kHz)


def ArmedActuator(**kwargs) -> ActuatorNode:
    """The actuator node, configured and activated (armed) as rlt run does over its lifecycle services."""
    node = ActuatorNode(**kwargs)
    assert arm(node), 'the actuator did not arm'
    return node


def overrides(rc, node):
    return [Parameter(k, value=v) for k, v in rc.params[node].items()]


def run_in_process(rc, deadline_s=60.0, bad_target_at=None):
    """Spin the three nodes (and a probe node) until the restart node ends; return what the probe saw."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nodes = [ArmedActuator(context=ctx, parameter_overrides=overrides(rc, 'actuator_node')),
             RestartNode(context=ctx, parameter_overrides=overrides(rc, 'restart_node'))]
    if bad_target_at is None:
        nodes.append(NumericalNode(context=ctx, parameter_overrides=overrides(rc, 'numerical_node')))
    probe = rclpy.create_node('probe', context=ctx)
    seen = {'force': [], 'meas': 0, 'samples': 0, 'status': {}}
    probe.create_subscription(RestoringForce, topics.RESTORING_FORCE, lambda m: seen['force'].append(m), qos.LOCKSTEP)

    def on_meas(m):
        seen['meas'] += 1
        seen['samples'] += m.sample_count
    probe.create_subscription(MeasurementBlock, topics.MEASUREMENTS, on_meas, qos.STREAM)
    probe.create_subscription(TestStatus, topics.STATUS, lambda m: seen['status'].__setitem__(m.source, m), qos.STATUS)
    pub = probe.create_publisher(LoadingTarget, topics.TARGET, qos.LOCKSTEP)
    ex = EventsExecutor(context=ctx)
    for n in nodes + [probe]:
        ex.add_node(n)
    restart = nodes[1]
    t_end = time.monotonic() + deadline_s
    sent = 0
    try:
        while not restart.done.done() and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.01)
            if bad_target_at is not None and restart._connected:
                # Play the numerical node: good targets, then a bad one.
                while sent < len(seen['force']) + 1 and sent < bad_target_at:
                    sent += 1
                    msg = LoadingTarget(step=sent, total_steps=10, displacement=0.001 * sent)
                    pub.publish(msg)
                if sent == bad_target_at and len(seen['force']) == bad_target_at:
                    pub.publish(LoadingTarget(step=sent + 1, total_steps=10, displacement=math.nan))
                    sent += 1
        t_stop = time.monotonic() + 2.0
        def ended():
            st = seen['status']
            return len(st) >= len(nodes) and all(m.state >= TestStatus.STATE_FINISHED for m in st.values())
        while time.monotonic() < t_stop and not ended():
            ex.spin_once(timeout_sec=0.01)
        ex.spin_once(timeout_sec=0.05)
    finally:
        ex.shutdown()
        for n in nodes + [probe]:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert restart.done.done(), 'the test did not end before the deadline'
    return seen, restart


@pytest.mark.parametrize('method', ['rlt', 'rtht'])
def test_graph_in_one_process_equals_offline(method):
    case = load_case(str(CASE))
    rc = case.run_config(method, duration=1.0)
    rc.restart['cycle_period'] = 0.0 if method == 'rlt' else rc.restart['cycle_period']
    rc.restart['reset_duration'] = 0.2
    # Without the fixed period the actuator must settle before a reload: the sqrt damper turns even a
    # 1e-8 m/s residual velocity into 0.4 N, which the judgment (rightly) sees as poor repeatability.
    rc.restart['settle_time'] = 0.3
    rc.restart['block_size'] = 37  # many blocks per cycle: exercises the credit window
    seen, restart = run_in_process(rc)
    offline = run_offline(rc)
    forces = seen['force']
    assert [m.step for m in forces] == list(range(1, 101))
    f = np.array([m.force for m in forces])
    assert np.allclose(f, offline.force[1:], rtol=1e-9, atol=1e-9 * np.max(np.abs(f)))
    assert np.max(np.abs(f)) > 10.0  # the damper really worked
    assert seen['samples'] == offline.info['samples'] == restart.core.stats.samples
    assert seen['meas'] == restart.core.stats.blocks
    assert seen['status']['restart_node'].state == TestStatus.STATE_FINISHED
    assert seen['status']['numerical_node'].state == TestStatus.STATE_FINISHED
    if method == 'rlt':
        # 100 cycles of load (10 i + 1 samples) and reset (200 samples), final hold of one reset.
        assert restart.core.stats.load_samples == sum(10 * i + 1 for i in range(1, 101))
        assert restart.core.stats.reset_samples == 100 * 200
        # 23 samples for the first target (0.023 s delay), 99 settles, the final hold of max(reset, settle).
        assert restart.core.stats.wait_samples == 23 + 99 * 300 + 300
        assert all(m.attempts == 1 for m in forces)


@pytest.mark.parametrize('case_name', ['frame-mdof', 'frame-opensees-nonlinear'])
def test_refined_model_in_the_node_equals_offline(case_name):
    """The numerical node carrying the CR shear building / the OpenSees fibre frame, in one process with the
    other two: the forces equal the offline run's; with delay_includes_compute the stamps charge each step
    its real computation, so the test clock (not the histories) depends on the host."""
    rc = load_case(str(CASE.with_name(f'{case_name}.yaml'))).run_config('rlt', duration=0.5)
    rc.restart.update(cycle_period=0.0, settle_time=0.3)  # the case's 1-s reset: a 0.2-s one would exceed 0.5 m/s
    seen, restart = run_in_process(rc)
    offline = run_offline(rc)
    f = np.array([m.force for m in seen['force']])
    assert [m.step for m in seen['force']] == list(range(1, 51))
    assert np.allclose(f, offline.force[1:], rtol=1e-9, atol=1e-9 * np.max(np.abs(f)))
    assert np.max(np.abs(f)) > 1.0 and seen['status']['numerical_node'].state == TestStatus.STATE_FINISHED


def test_bad_target_aborts_and_leaves_the_specimen_at_rest():
    rc = load_case(str(CASE)).run_config('rlt', duration=0.1)
    rc.restart['cycle_period'] = 0.0
    rc.restart['reset_duration'] = 0.1
    rc.restart['settle_time'] = 0.3
    seen, restart = run_in_process(rc, deadline_s=20.0, bad_target_at=3)
    st = seen['status']['restart_node']
    assert st.state == TestStatus.STATE_ABORTED
    assert 'target d_4 is not finite' in st.message and '\n' not in st.message
    assert [m.step for m in seen['force']] == [1, 2, 3]
    act = seen['status']['actuator_node']
    # it played the restart node's return and the end-of-test block, at rest: ABORTED, following that stop
    assert act.state == TestStatus.STATE_ABORTED and act.message.startswith(FOLLOWED), act.message
    assert 'target d_4 is not finite' in act.message and act.message.endswith('at rest'), act.message


def test_recorder_in_process_records_the_graph_without_loss(tmp_path):
    """The recorder node discovers the three nodes' topics, records them raw, and accounts for every message."""
    from rlt_analysis.bag import BagSource
    from rlt_recorder.recorder_node import RecorderNode
    rc = load_case(str(CASE)).run_config('rlt', duration=0.1)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    ex = EventsExecutor(context=ctx)
    rec = RecorderNode(context=ctx, parameter_overrides=[Parameter('bag_path', value=str(tmp_path / 'bag')),
                                                          Parameter('discovery_period', value=0.02)])
    ex.add_node(rec)
    num_params = dict(rc.params['numerical_node'], wait_for_start=True)
    nodes = [ArmedActuator(context=ctx, parameter_overrides=overrides(rc, 'actuator_node')),
             RestartNode(context=ctx, parameter_overrides=overrides(rc, 'restart_node')),
             NumericalNode(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in num_params.items()])]
    for n in nodes:
        ex.add_node(n)
    wanted = {'/rlt/target', '/rlt/setpoints', '/rlt/measurements', '/rlt/restoring_force', '/rlt/numerical_state'}
    try:
        t_end = time.monotonic() + 20.0
        while not wanted <= set(rec.recorded_topics()):  # start only once the recorder subscribed to all
            assert time.monotonic() < t_end, set(rec.recorded_topics())
            ex.spin_once(timeout_sec=0.01)
        assert nodes[2]._on_start('test')[0]  # as the start service, for a proved request
        while not nodes[1].done.done():
            assert time.monotonic() < t_end, 'the test did not end'
            ex.spin_once(timeout_sec=0.01)
        while not all(n.done.done() for n in nodes):
            assert time.monotonic() < t_end
            ex.spin_once(timeout_sec=0.01)
        for n in nodes:  # as run_node does before destroying a node
            assert n.ledger.announce(timeout=2.0)
        while not rec.stop_reason or rec.quiet_for() < 0.2:
            assert time.monotonic() < t_end
            if len(rec.rec.announcements) == 3:
                rec.request_stop('test ended')
            ex.spin_once(timeout_sec=0.01)
        acc = rec.close()
    finally:
        ex.shutdown()
        for n in nodes + [rec]:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)
    # the actuator was armed in-process as it was made, before the recorder had discovered its topics: its four
    # transition events (configure and activate, two each) are usually in no bag (beside a CPU hog the recorder
    # once matched their writer first and got all four); whichever, the account says what the bag holds
    src = BagSource(tmp_path / 'bag')
    got = sum(1 for _ in src.messages({'/actuator_node/transition_event'}))
    arming = acc['topics']['/actuator_node/transition_event']
    assert (arming['published'], arming['recorded'], arming['lost']) == (4, got, 4 - got), acc
    assert acc['lost_messages'] == 4 - got and acc['lossless'] == (got == 4)
    assert {t: v['lost'] for t, v in acc['topics'].items() if v['lost']} == (
        {'/actuator_node/transition_event': 4 - got} if got < 4 else {})
    assert acc['topics']['/rlt/target']['recorded'] == acc['topics']['/rlt/restoring_force']['recorded'] == 10
    assert acc['topics']['/rlt/setpoints']['recorded'] == acc['topics']['/rlt/setpoints']['published'] > 10
    forces = [m.force for _, _, m in src.messages({'/rlt/restoring_force'})]
    off = run_offline(rc)
    np.testing.assert_allclose(forces, off.force[1:11], rtol=1e-12, atol=1e-12 * np.max(np.abs(off.force)))


def test_restart_node_waits_for_a_slow_recorder():
    """With record_window = 3 the stream never runs more than 3 blocks ahead of the recorder's progress."""
    from rlt_msgs.msg import RecordProgress, SetpointBlock
    rc = load_case(str(CASE)).run_config('rlt', duration=0.05)
    rs = dict(rc.params['restart_node'], record_window=3, block_size=64)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    nodes = [ArmedActuator(context=ctx, parameter_overrides=overrides(rc, 'actuator_node')),
             RestartNode(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in rs.items()]),
             NumericalNode(context=ctx, parameter_overrides=overrides(rc, 'numerical_node'))]
    probe = rclpy.create_node('probe', context=ctx)
    seen = {'sp': 0, 'me': 0}
    probe.create_subscription(SetpointBlock, topics.SETPOINTS, lambda m: seen.__setitem__('sp', seen['sp'] + 1),
                              qos.STREAM)
    probe.create_subscription(MeasurementBlock, topics.MEASUREMENTS,
                              lambda m: seen.__setitem__('me', seen['me'] + 1), qos.STREAM)
    progress = probe.create_publisher(RecordProgress, topics.RECORD_PROGRESS, qos.PROGRESS)
    ex = EventsExecutor(context=ctx)
    for n in nodes + [probe]:
        ex.add_node(n)
    restart = nodes[1]

    def report(sp, me):
        progress.publish(RecordProgress(topics=['/rlt/setpoints', '/rlt/measurements'], recorded=[sp, me]))

    try:
        t_end = time.monotonic() + 20.0
        quiet_until = None
        while True:  # no progress reported: the stream stops after 3 blocks
            ex.spin_once(timeout_sec=0.01)
            if seen['sp'] and quiet_until is None:
                quiet_until = time.monotonic() + 0.5
            if quiet_until is not None and time.monotonic() > quiet_until:
                break
            assert time.monotonic() < t_end
        assert seen['sp'] == 3 and not restart.done.done()
        report(1, 1)  # the recorder wrote one of each: one more block may go
        quiet_until = time.monotonic() + 0.5
        while time.monotonic() < quiet_until:
            ex.spin_once(timeout_sec=0.01)
        assert seen['sp'] == 4
        while not restart.done.done():  # a recorder that keeps up: the test runs to its end
            report(seen['sp'], seen['me'])
            for _ in range(5):
                ex.spin_once(timeout_sec=0.005)
            assert time.monotonic() < t_end, 'the test did not end'
    finally:
        ex.shutdown()
        for n in nodes + [probe]:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert restart.exit_code == 0 and seen['sp'] > 10


def _actuator_params(**extra):
    rc = load_case(str(CASE)).run_config('rlt', clock='realtime')
    # These streams step to 10 mm in one sample, beyond the default interlocks (jump, velocity, acceleration).
    relaxed = {'jump_limit': 0.05, 'velocity_limit': 20.0, 'acceleration_limit': 1.0e5}
    p = dict(rc.params['actuator_node'], **relaxed, **extra)
    return [Parameter(k, value=v) for k, v in p.items()]


def test_starved_actuator_holds_counts_and_returns_to_rest_by_itself():
    """A stream that stops (its publisher stalled): the player holds, counts underruns, and after
    starvation_limit aborts along its ramp to the initial state, with everything on /diagnostics."""
    from diagnostic_msgs.msg import DiagnosticArray

    from rlt_msgs.msg import SetpointBlock
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    act = ArmedActuator(context=ctx, parameter_overrides=_actuator_params(
        starvation_limit=0.2, start_depth=0.0, diagnostics_period=0.1))
    probe = rclpy.create_node('probe', context=ctx)
    seen = {'meas': [], 'status': [], 'diag': []}
    probe.create_subscription(MeasurementBlock, topics.MEASUREMENTS, lambda m: seen['meas'].append(m),
                              qos.STREAM_REALTIME)
    probe.create_subscription(TestStatus, topics.STATUS, lambda m: seen['status'].append(m), qos.STATUS)
    probe.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, lambda m: seen['diag'].append(m), qos.DIAGNOSTICS)
    pub = probe.create_publisher(SetpointBlock, topics.SETPOINTS, qos.STREAM_REALTIME)
    ex = EventsExecutor(context=ctx)
    ex.add_node(act)
    ex.add_node(probe)
    d = 0.01
    try:
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() == 0:
            ex.spin_once(timeout_sec=0.01)
            assert time.monotonic() < deadline, 'the actuator did not subscribe'
        _stream_blocks(pub, 20, d)  # 200 ms of stream at 10 mm, then the publisher stalls for good
        deadline = time.monotonic() + 15.0
        while not act.done.done():
            ex.spin_once(timeout_sec=0.01)
            assert time.monotonic() < deadline, 'the starved actuator did not abort'
        for _ in range(20):
            ex.spin_once(timeout_sec=0.01)
    finally:
        ex.shutdown()
        act.destroy_node()
        probe.destroy_node()
        rclpy.try_shutdown(context=ctx)
    st = act.driver.player.stats
    assert act.exit_code == 1 and act.driver.player.stopped
    assert st.samples == 200 and st.underruns == 200 and st.longest_starvation == 200  # 0.2 s at 1 kHz
    # back at d_0 and held there 0.2 s (SETTLE_TIME): the actuator (zeta wn = 80 1/s) at rest to a micrometre
    assert act.driver.player.last_command == 0.0 and abs(act.hw.actuator.state[0]) < 1e-6
    assert len(seen['meas']) == 20 and all(m.underruns == 0 for m in seen['meas'])
    aborted = [s for s in seen['status'] if s.state == TestStatus.STATE_ABORTED]
    assert aborted and 'starved for 200 ticks' in aborted[-1].message
    last = {kv.key: kv.value for kv in seen['diag'][-1].status[0].values}
    assert seen['diag'][-1].status[0].level == bytes([2])  # ERROR
    assert int(last['underruns']) == 200 and float(last['command_m']) == 0.0
    ramp = len(stop_profile(d, 0.0, 0.0, 0.05, 10.0, 0.001))  # from rest at d: 0.205 s
    assert int(last['ticks']) == 200 + 200 + ramp + SETTLE  # stream, holds, abort ramp, the hold at d_0


def test_realtime_graph_in_one_process_equals_offline():
    """Real time on one executor: a fixed period longer than each cycle's load + lead, so every wait is
    the period's, exactly as accelerated: the per-step histories agree to rounding."""
    case = load_case(str(CASE))
    # A 1-s lead rides out the host stalls seen here (up to 0.56 s); the reset (1.2 s) covers the lead plus
    # the 23-ms computation, so each cycle is exactly the 1.4-s period.
    settings = {'restart_node': {'cycle_period': 1.4, 'reset_duration': 1.2, 'stream_lead': 1.0, 'hold_lead': 1.0},
                'actuator_node': {'buffer_depth': 1.2}}
    rc = case.run_config('rlt', duration=0.05, clock='realtime', settings=settings)
    seen, restart = run_in_process(rc, deadline_s=30.0)
    off = run_offline(case.run_config('rlt', duration=0.05, settings=settings))
    assert restart.exit_code == 0 and restart.core.stats.underruns == 0
    f = np.array([m.force for m in seen['force']])
    np.testing.assert_allclose(f, off.force[1:], rtol=0, atol=1e-9 * np.max(np.abs(off.force[1:])))
    t = np.array([from_stamp(m.header.stamp) for m in seen['force']])
    # Same cycle timing (the period's); only the wait for the first target is on the wall clock.
    np.testing.assert_allclose(np.diff(t), np.diff(off.force_test_time[1:]), atol=1e-9)
    assert restart.loop_stats.ticks > 0 and restart.latency.ticks == restart._sent_blocks


def from_stamp(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def _stream_blocks(pub, n_blocks, d):
    from rlt_msgs.msg import SetpointBlock
    for k in range(n_blocks):
        m = SetpointBlock(cycle=1, attempt=1, phase=0, sample_index=10 * k, cycle_sample=10 * k, sample_count=10,
                          sample_period=0.001)
        m.command = [d] * 10
        pub.publish(m)


@pytest.mark.parametrize('how', ['peer_aborted', 'node_destroyed'])
def test_abort_skips_the_buffered_stream_and_ramps_to_rest_at_once(how):
    """Another node's ABORTED status, or the actuator node being stopped (Ctrl-C), returns the specimen to
    d_0 from where it is now: the second of stream still buffered is dropped, not played first."""
    from rlt_msgs.msg import SetpointBlock
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    act = ArmedActuator(context=ctx, parameter_overrides=_actuator_params(
        start_depth=0.0, buffer_depth=2.0))
    probe = rclpy.create_node('probe', context=ctx)
    pub = probe.create_publisher(SetpointBlock, topics.SETPOINTS, qos.STREAM_REALTIME)
    status = probe.create_publisher(TestStatus, topics.STATUS, qos.STATUS)
    ex = EventsExecutor(context=ctx)
    ex.add_node(act)
    ex.add_node(probe)
    destroyed = False
    try:
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() == 0:
            ex.spin_once(timeout_sec=0.01)
            assert time.monotonic() < deadline, 'the actuator did not subscribe'
        _stream_blocks(pub, 150, 0.01)  # 1.5 s of stream at 10 mm
        deadline = time.monotonic() + 10.0
        while act.driver.player.stats.samples < 100:  # playing, with about 1.4 s still buffered
            ex.spin_once(timeout_sec=0.01)
            assert time.monotonic() < deadline, 'the playback did not start'
        if how == 'peer_aborted':
            status.publish(TestStatus(source='numerical_node', state=TestStatus.STATE_ABORTED, message='diverged'))
            deadline = time.monotonic() + 10.0
            while not act.done.done():
                ex.spin_once(timeout_sec=0.01)
                assert time.monotonic() < deadline, 'the actuator did not abort'
        else:
            ex.remove_node(act)
            act.destroy_node()  # as run_node does after Ctrl-C: it ramps to rest before it returns
            destroyed = True
    finally:
        ex.shutdown()
        if not destroyed:
            act.destroy_node()
        probe.destroy_node()
        rclpy.try_shutdown(context=ctx)
    st = act.driver.player.stats
    assert act.driver.player.stopped and act.driver.player.last_command == 0.0
    ramp = len(stop_profile(0.01, 0.0, 0.0, 0.05, 10.0, 0.001))  # from rest at 10 mm, within the bounds
    # the ramp right after, then the hold at d_0 (SETTLE_TIME) in which the actuator comes to rest
    assert st.samples < 1000 and st.ticks == st.samples + st.underruns + ramp + SETTLE
    if how == 'peer_aborted':
        assert act.exit_code == 1 and act.driver.player.abort_reason == 'numerical_node aborted: diverged'
    else:
        assert act.driver.player.abort_reason == 'actuator_node stopped (interrupted)'


def test_windowed_graph_in_one_process_equals_offline():
    """rlt-window (0.5-s window after a 0.5-s run-up, the check at the first windowed cycle) in one executor:
    the forces are the offline run's, the windows and the check are on rlt/restoring_force, and the check is a
    load of its own, not a repeat."""
    rc = load_case(str(CASE)).run_config('rlt-window', duration=1.2)
    rc.restart['block_size'] = 257  # a run-up and its window split over blocks
    seen, restart = run_in_process(rc)
    offline = run_offline(rc)
    forces = seen['force']
    assert [m.step for m in forces] == list(range(1, 121))
    f = np.array([m.force for m in forces])
    assert np.allclose(f, offline.force[1:], rtol=1e-9, atol=1e-9 * np.max(np.abs(f)))
    assert np.max(np.abs(f)) > 10.0
    # from step 100 on (10 i >= 500 + 500 samples) the forces come from the 0.5-s window
    assert [m.window for m in forces] == [0.0] * 99 + [0.5] * 21
    checked = [m.step for m in forces if not math.isnan(m.window_check_error)]
    assert checked == [100] and forces[99].window_check_error <= rc.restart['repeat_tolerance']
    assert [m.attempts for m in forces] == [1] * 99 + [2] + [1] * 20
    assert all(m.repeats == 0 and m.window_checks_failed == 0 for m in forces)
    st = restart.core.stats
    assert st.runup_samples == 21 * 500 and st.window_checks == 1 and st.repeats == 0
    assert seen['samples'] == offline.info['samples'] == st.samples
    assert seen['status']['restart_node'].state == TestStatus.STATE_FINISHED
    assert seen['status']['actuator_node'].state == TestStatus.STATE_FINISHED


def test_a_run_up_over_the_limits_stops_the_windowed_test_at_rest():
    """The first windowed cycle's run-up would be faster than the restart node's velocity limit: it is never
    sent; the test stops there, at rest, with a one-line reason, and the actuator's interlocks never trip."""
    from rlt_restart_module.window import runup_peaks
    rc = load_case(str(CASE)).run_config('rlt-window', duration=1.2)
    d = run_offline(load_case(str(CASE)).run_config('rlt', duration=1.2)).target  # d_0 .. d_120
    x, v = float(d[50]), float(d[51] - d[50]) / 0.01  # cycle 100's window starts at d_50
    vmax, _amax = runup_peaks(0.0, x, v, 0.5)
    rc.restart['velocity_limit'] = 0.5 * vmax
    seen, restart = run_in_process(rc)
    st = seen['status']['restart_node']
    assert st.state == TestStatus.STATE_ABORTED and '\n' not in st.message
    assert 'cycle 100: the run-up' in st.message and 'lengthen runup_duration' in st.message, st.message
    assert [m.step for m in seen['force']] == list(range(1, 100))  # the full restarts before it
    act = seen['status']['actuator_node']
    assert act.state == TestStatus.STATE_ABORTED and act.message.startswith(FOLLOWED), act.message
    assert 'limit' not in act.message.split('(', 1)[0]


def test_compensated_graph_in_one_process_equals_offline():
    """rlt-best (the window, the ilc compensator starting 20 % off, identification from the first load and every
    10th) in one executor: the forces and every compensation field of rlt/restoring_force are the offline run's."""
    from rlt_analysis.record import COMPENSATION_FIELDS
    rc = load_case(str(CASE)).run_config('rlt-best', duration=1.2)
    rc.restart['block_size'] = 257
    seen, restart = run_in_process(rc)
    offline = run_offline(rc)
    forces = seen['force']
    assert [m.step for m in forces] == list(range(1, 121))
    f = np.array([m.force for m in forces])
    assert np.allclose(f, offline.force[1:], rtol=1e-9, atol=1e-9 * np.max(np.abs(f)))
    per_step = offline.info['compensation_per_step']
    for m in forces:
        want = per_step[m.step]
        for k in COMPENSATION_FIELDS:
            got, exp = getattr(m, k), want[k]
            if k == 'compensator_time':
                assert 0.0 <= got < 1.0
            elif isinstance(exp, float):
                assert got == pytest.approx(exp, rel=1e-9, abs=1e-15, nan_ok=True), (m.step, k)
            else:
                assert got == exp, (m.step, k)
    assert {m.compensation for m in forces} == {'ilc'}
    # the first load long enough to fit (201 samples) is identified, confidently (noise-free), and the model in
    # use is the identified one from the next load on
    first = next(m for m in forces if m.fit_step)
    assert first.step == first.fit_step == 20 and first.fit_confident
    assert forces[19].model_natural_frequency == 80.0 and forces[20].model_natural_frequency != 80.0
    assert forces[-1].model_natural_frequency == pytest.approx(100.0, rel=1e-3)
    assert forces[-1].model_damping_ratio == pytest.approx(0.8, rel=1e-3)
    assert seen['samples'] == offline.info['samples'] == restart.core.stats.samples
    assert seen['status']['restart_node'].state == TestStatus.STATE_FINISHED
    assert seen['status']['actuator_node'].state == TestStatus.STATE_FINISHED


def test_a_compensated_load_over_the_limits_stops_the_test_at_rest():
    """The compensator's commands would break the acceleration limit the restart node has from the actuator: the
    load is never sent; the test stops at rest with a one-line reason naming the cycle, the limit and the value,
    and the actuator's interlocks never trip."""
    rc = load_case(str(CASE)).run_config('rlt-best', duration=1.2)
    rc.restart['acceleration_limit'] = 0.05
    seen, restart = run_in_process(rc)
    st = seen['status']['restart_node']
    assert st.state == TestStatus.STATE_ABORTED and '\n' not in st.message
    assert "ilc compensator's load is refused before it starts" in st.message, st.message
    assert 'exceeds the acceleration limit 0.05 m/s^2' in st.message and st.message.count('cycle ') == 1
    cycle = int(st.message.split('cycle ', 1)[1].split(',', 1)[0])
    assert [m.step for m in seen['force']] == list(range(1, cycle))
    act = seen['status']['actuator_node']
    assert act.state == TestStatus.STATE_ABORTED and act.message.startswith(FOLLOWED), act.message
    assert 'limit' not in act.message.split('(', 1)[0]
