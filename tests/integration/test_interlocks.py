"""Interlocks of the nodes, in one process on one executor: arming, limits, heartbeats, operator stop, and
the UDP bridge refusing to arm a controller that is not at rest."""

import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter

from rlt_actuator_sim.actuator_node import ActuatorNode, arm
from rlt_bringup.case import load_case
from rlt_common import qos, topics
from rlt_common.stopping import FOLLOWED
from rlt_msgs.msg import Heartbeat, MeasurementBlock, SetpointBlock, TestStatus
from rlt_numerical.numerical_node import NumericalNode
from rlt_restart_module.restart_node import RestartNode

CASE = Path(__file__).resolve().parents[2] / 'ros2_ws/src/rlt_bringup/cases/paper-simulation.yaml'
TS = 0.001


def _params(rc, node, **extra):
    return [Parameter(k, value=v) for k, v in dict(rc.params[node], **extra).items()]


class Rig:
    """A context, an executor, the nodes under test and a probe that records what they publish."""

    def __init__(self):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.ex = EventsExecutor(context=self.ctx)
        self.nodes = []
        self.probe = rclpy.create_node('probe', context=self.ctx)
        self.seen = {'meas': [], 'status': [], 'abort_sp': [], 'abort_meas': []}
        p = self.probe
        p.create_subscription(MeasurementBlock, topics.MEASUREMENTS, self.seen['meas'].append, qos.STREAM)
        p.create_subscription(TestStatus, topics.STATUS, self.seen['status'].append, qos.STATUS)
        p.create_subscription(SetpointBlock, topics.ABORT_SETPOINTS, self.seen['abort_sp'].append, qos.RECORD)
        p.create_subscription(MeasurementBlock, topics.ABORT_MEASUREMENTS, self.seen['abort_meas'].append,
                              qos.RECORD)
        self.ex.add_node(p)

    def add(self, node):
        self.nodes.append(node)
        self.ex.add_node(node)
        return node

    def spin_until(self, cond, timeout, what):
        deadline = time.monotonic() + timeout
        while not cond():
            self.ex.spin_once(timeout_sec=0.01)
            assert time.monotonic() < deadline, what

    def spin_for(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)

    def status(self, source, state):
        return [s for s in self.seen['status'] if s.source == source and s.state == state]

    def close(self):
        self.ex.shutdown()
        for n in self.nodes + [self.probe]:
            n.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _block(index, values):
    from rlt_common.convert import setpoints_to_msg
    from rlt_common.stream import Phase, Setpoints
    v = np.asarray(values, dtype=float)
    return setpoints_to_msg(Setpoints(cycle=1, attempt=1, phase=Phase.LOAD, sample_index=index, cycle_sample=index,
                                      count=len(v), held=False, end_of_cycle=False, end_of_test=False, command=v), TS)


def test_nothing_moves_before_the_actuator_is_configured_and_activated():
    rc = load_case(str(CASE)).run_config('rlt')
    rig = Rig()
    try:
        act = rig.add(ActuatorNode(context=rig.ctx, parameter_overrides=_params(rc, 'actuator_node')))
        pub = rig.probe.create_publisher(SetpointBlock, topics.SETPOINTS, qos.STREAM)
        rig.spin_for(0.3)
        # Unconfigured, then configured: no setpoint subscription exists, so a restart node (which streams only
        # to a subscribed actuator) sends nothing, and the hardware is not active.
        assert act.sub_sp is None and pub.get_subscription_count() == 0 and act.hardware is None
        assert act.trigger_configure() == TransitionCallbackReturn.SUCCESS
        rig.spin_for(0.3)
        assert act.sub_sp is None and pub.get_subscription_count() == 0 and not act.armed
        assert rig.status('actuator_node', TestStatus.STATE_READY) == []
        assert act.trigger_activate() == TransitionCallbackReturn.SUCCESS
        rig.spin_until(lambda: pub.get_subscription_count() == 1, 5.0, 'the armed actuator did not subscribe')
        rig.spin_until(lambda: rig.status('actuator_node', TestStatus.STATE_READY), 5.0, 'no READY status')
        assert act.armed and 'armed' in rig.status('actuator_node', TestStatus.STATE_READY)[-1].message
        pub.publish(_block(0, [0.0, 1e-5, 2e-5]))
        rig.spin_until(lambda: rig.seen['meas'], 5.0, 'no measurement after arming')
        assert act.hw.samples_played == 3
    finally:
        rig.close()


def test_an_unarmed_actuator_ends_when_the_start_is_refused():
    """rlt refused to start the test (a remote node of another configuration, a check that failed): the actuator
    that was never armed ends ABORTED on rlt's or the restart node's abort, as the numerical node does, instead of
    idling until rlt's stop bound (32 s) signals it. Another node's abort is not its cue."""
    rc = load_case(str(CASE)).run_config('rlt')
    rig = Rig()
    try:
        act = rig.add(ActuatorNode(context=rig.ctx, parameter_overrides=_params(rc, 'actuator_node')))
        pub = rig.probe.create_publisher(TestStatus, topics.STATUS, qos.STATUS)
        rig.spin_until(lambda: pub.get_subscription_count() >= 2, 5.0, 'the actuator did not subscribe')
        pub.publish(TestStatus(source='numerical_node', state=TestStatus.STATE_ABORTED, message='its own'))
        pub.publish(TestStatus(source='rlt_monitor', state=TestStatus.STATE_RUNNING, message='starting'))
        rig.spin_until(lambda: len([s for s in rig.seen['status'] if s.source != 'actuator_node']) == 2, 5.0,
                       'the probe did not hear its own statuses')
        rig.spin_for(0.2)
        assert not act.done.done() and rig.status('actuator_node', TestStatus.STATE_ABORTED) == []
        pub.publish(TestStatus(source='rlt_monitor', state=TestStatus.STATE_ABORTED,
                               message='rlt could not start the test: numerical_node: not the configuration'))
        rig.spin_until(act.done.done, 5.0, 'the unarmed actuator did not end on the refused start')
        assert act.exit_code == 1 and act.hardware is None and not act.armed
        rig.spin_until(lambda: rig.status('actuator_node', TestStatus.STATE_ABORTED), 5.0, 'no ABORTED status')
        assert [s.message for s in rig.status('actuator_node', TestStatus.STATE_ABORTED)] == [
            'rlt_monitor aborted before it was armed: rlt could not start the test: numerical_node: not the '
            'configuration (nothing moved)']
    finally:
        rig.close()


@pytest.mark.parametrize('steps, limit', [
    (np.full(10, 0.0006), 'velocity limit'),                        # 0.6 m/s > 0.5
    (np.array([1e-4, 1e-4, 0.0025]), 'jump limit'),                 # 2.5 mm in one sample > 2 mm
    (np.array([3e-4, 3e-4]), 'acceleration limit'),                 # 0.1 -> 0.3 m/s: 200 m/s^2 > 150 (set here)
    (np.array([1e-4, np.nan]), 'non-finite command'),
], ids=['velocity', 'jump', 'acceleration', 'nan'])
def test_each_limit_makes_a_controlled_abort_within_the_bounds(steps, limit):
    """The block is refused before it is played; the specimen returns from where the last accepted command
    left it, and the return is published (commands and measurements) and within its bounds."""
    rc = load_case(str(CASE)).run_config('rlt')
    rig = Rig()
    try:
        act = rig.add(ActuatorNode(context=rig.ctx, parameter_overrides=_params(
            rc, 'actuator_node', acceleration_limit=150.0, abort_velocity=0.02, abort_acceleration=2.0)))
        assert arm(act)
        pub = rig.probe.create_publisher(SetpointBlock, topics.SETPOINTS, qos.STREAM)
        rig.spin_until(lambda: pub.get_subscription_count() == 1, 5.0, 'the actuator did not subscribe')
        pub.publish(_block(0, np.arange(1, 41) * 1e-4))  # accepted: 4 mm at 0.1 m/s (100 m/s^2 at the start)
        rig.spin_until(lambda: len(rig.seen['meas']) == 1, 5.0, 'the first block was not played')
        pub.publish(_block(40, 0.004 + np.cumsum(steps)))  # continues from 4 mm at 0.1 m/s
        rig.spin_until(lambda: act.done.done(), 5.0, 'the actuator did not abort')
        rig.spin_until(lambda: rig.seen['abort_sp'] and rig.seen['abort_meas'], 5.0, 'the return was not published')
        rig.spin_until(lambda: rig.status('actuator_node', TestStatus.STATE_ABORTED), 5.0, 'no ABORTED status')
    finally:
        rig.close()
    aborted = rig.status('actuator_node', TestStatus.STATE_ABORTED)
    assert act.exit_code == 1 and aborted and limit in aborted[-1].message
    assert 'returned to the initial state' in aborted[-1].message
    assert len(rig.seen['meas']) == 1  # the refused block was not played
    ret = np.array(rig.seen['abort_sp'][-1].command)
    u = np.concatenate(([0.0039, 0.004], ret))
    v, a = np.diff(u) / TS, np.diff(u, 2) / TS ** 2
    assert ret[-1] == 0.0 and np.abs(a).max() <= 2.0 * (1 + 1e-6) and np.abs(v[1:]).max() <= 0.1 * (1 + 1e-9)
    assert rig.seen['abort_meas'][-1].sample_index == 40 and len(rig.seen['abort_meas'][-1].force) == len(ret)
    assert abs(act.hw.actuator.state[0]) < 1e-4  # back at d_0


def test_force_limit_on_a_measurement_aborts():
    rc = load_case(str(CASE)).run_config('rlt')
    rig = Rig()
    try:
        act = rig.add(ActuatorNode(context=rig.ctx, parameter_overrides=_params(rc, 'actuator_node',
                                                                                 force_limit=100.0)))
        assert arm(act)
        pub = rig.probe.create_publisher(SetpointBlock, topics.SETPOINTS, qos.STREAM)
        rig.spin_until(lambda: pub.get_subscription_count() == 1, 5.0, 'the actuator did not subscribe')
        pub.publish(_block(0, np.arange(1, 101) * 1e-4))  # 0.1 m/s: R = 4000 sqrt(0.1) = 1265 N > 100 N
        rig.spin_until(lambda: rig.status('actuator_node', TestStatus.STATE_ABORTED), 5.0, 'no abort')
    finally:
        rig.close()
    msg = rig.status('actuator_node', TestStatus.STATE_ABORTED)[-1].message
    assert 'exceeds the force limit 100 N' in msg and len(rig.seen['meas']) == 1  # published, then stopped


def test_a_lost_restart_node_heartbeat_aborts_the_actuator():
    rc = load_case(str(CASE)).run_config('rlt')
    rig = Rig()
    try:
        act = rig.add(ActuatorNode(context=rig.ctx, parameter_overrides=_params(rc, 'actuator_node',
                                                                                 heartbeat_timeout=0.3)))
        assert arm(act)
        hb = rig.probe.create_publisher(Heartbeat, topics.HEARTBEAT, qos.HEARTBEAT)
        rig.spin_until(lambda: hb.get_subscription_count() >= 1, 5.0, 'no heartbeat subscriber')
        for k in range(5):  # the restart node beats for 0.25 s, then hangs
            hb.publish(Heartbeat(source='restart_node', sequence=k, state=TestStatus.STATE_RUNNING))
            rig.spin_for(0.05)
        t_last = time.monotonic()
        assert not act.done.done()
        rig.spin_until(lambda: act.done.done(), 5.0, 'the actuator did not notice')
        waited = time.monotonic() - t_last
        rig.spin_until(lambda: rig.status('actuator_node', TestStatus.STATE_ABORTED), 5.0, 'no ABORTED status')
    finally:
        rig.close()
    msg = rig.status('actuator_node', TestStatus.STATE_ABORTED)[-1].message
    assert 'restart_node lost: no heartbeat for' in msg and '(heartbeat_timeout 0.3 s' in msg
    assert 0.25 <= waited < 1.5  # the timeout, plus one check period and the executor's latency
    assert act.exit_code == 1


def test_operator_stop_is_a_controlled_abort_of_the_whole_graph():
    rc = load_case(str(CASE)).run_config('rlt', duration=1.0)
    rc.restart.update(cycle_period=0.0, reset_duration=0.2, settle_time=0.3)
    rig = Rig()
    try:
        act = rig.add(ActuatorNode(context=rig.ctx, parameter_overrides=_params(rc, 'actuator_node')))
        assert arm(act)
        restart = rig.add(RestartNode(context=rig.ctx, parameter_overrides=_params(rc, 'restart_node')))
        num = rig.add(NumericalNode(context=rig.ctx, parameter_overrides=_params(rc, 'numerical_node')))
        rig.spin_until(lambda: restart._step >= 20, 30.0, 'the test did not reach step 20')
        ok, answer = restart._on_stop('test')  # as the rlt/stop service, for a proved request
        assert ok and 'returning the specimen' in answer
        rig.spin_until(lambda: restart.done.done() and act.done.done() and num.done.done(), 20.0,
                       'the graph did not stop')
        rig.spin_until(lambda: rig.status('numerical_node', TestStatus.STATE_ABORTED)
                       and rig.status('actuator_node', TestStatus.STATE_ABORTED), 5.0, 'statuses missing')
    finally:
        rig.close()
    st = rig.status('restart_node', TestStatus.STATE_ABORTED)[-1]
    assert 'operator stop (rlt/stop)' in st.message and restart.exit_code == 1
    assert 20 <= restart._step < 100
    # the actuator played the return and the end block: it ended at rest at d_0, ABORTED by the operator's
    # stop, which it names (the restart node announced it as its stop began), with exit code 1
    act_st = rig.status('actuator_node', TestStatus.STATE_ABORTED)[-1].message
    assert act_st.startswith(f"{FOLLOWED} (operator stop (rlt/stop))"), act_st
    assert not rig.status('actuator_node', TestStatus.STATE_FINISHED) and act.exit_code == 1
    assert abs(act.hw.actuator.state[0]) < 1e-3
    assert act.driver.limits.last_command == 0.0
    assert rig.status('numerical_node', TestStatus.STATE_ABORTED) and num.exit_code == 1


def test_an_operator_stop_in_a_windowed_cycle_returns_within_the_abort_bounds():
    """Stopped while a windowed cycle (run-up, window, reset) streams: the return starts from the last command
    with its velocity and stays within abort_acceleration, slows to abort_velocity, and ends at d_0 at rest."""
    rc = load_case(str(CASE)).run_config('rlt-window', duration=1.5)
    rc.restart['block_size'] = 50  # the stop lands within a cycle, not at its end
    rig = Rig()
    sent = []
    rig.probe.create_subscription(SetpointBlock, topics.SETPOINTS, sent.append, qos.STREAM)
    try:
        act = rig.add(ActuatorNode(context=rig.ctx, parameter_overrides=_params(rc, 'actuator_node')))
        assert arm(act)
        restart = rig.add(RestartNode(context=rig.ctx, parameter_overrides=_params(rc, 'restart_node')))
        num = rig.add(NumericalNode(context=rig.ctx, parameter_overrides=_params(rc, 'numerical_node')))
        rig.spin_until(lambda: restart._step >= 101 and restart.core.load_span.offset > 0, 60.0,
                       'no windowed cycle reached')
        assert restart._on_stop('test')[0]
        rig.spin_until(lambda: restart.done.done() and act.done.done() and num.done.done(), 20.0,
                       'the graph did not stop')
        rig.spin_until(lambda: rig.status('actuator_node', TestStatus.STATE_ABORTED), 5.0, 'no ABORTED status')
    finally:
        rig.close()
    blocks = sorted(sent, key=lambda b: b.sample_index)
    first = next(i for i, b in enumerate(blocks) if b.aborted)
    tail = blocks[first - 1:]  # the last block streamed before the stop, then the return and the end hold
    assert not tail[0].held and tail[0].sample_count >= 2
    assert all(b.sample_index == a.sample_index + a.sample_count for a, b in zip(tail, tail[1:]))  # none lost
    ret = np.concatenate([np.asarray(tail[0].command)[-2:]] + [
        np.full(min(b.sample_count, 2), b.command[0]) if b.held else np.asarray(b.command) for b in tail[1:]])
    v, a = np.diff(ret) / TS, np.diff(ret, 2) / TS ** 2
    p = rc.params['actuator_node']
    assert np.abs(a).max() <= p['abort_acceleration'] * (1 + 1e-6)
    assert np.abs(v).max() <= max(abs(v[0]), p['abort_velocity']) * (1 + 1e-9)  # it only slows down
    assert ret[-1] == 0.0 and tail[-1].end_of_test and tail[-1].held and tail[-1].command[0] == 0.0  # held at d_0
    assert abs(act.hw.actuator.state[0]) < 1e-3 and act.driver.limits.last_command == 0.0
    act_st = rig.status('actuator_node', TestStatus.STATE_ABORTED)[-1].message
    assert act_st.startswith(f"{FOLLOWED} (operator stop (rlt/stop))"), act_st


def test_the_udp_actuator_does_not_arm_a_controller_that_is_not_at_rest():
    from rlt_actuator_sim.actuator import SecondOrderActuator
    from rlt_actuator_sim.channel import Channel
    from rlt_actuator_sim.emulator import ControllerCore, serve
    from rlt_actuator_sim.simulated import SimulatedHardware
    from rlt_actuator_sim.specimen import ViscousDamper
    core = ControllerCore(SimulatedHardware(SecondOrderActuator(100.0, 0.8, TS), ViscousDamper(4000.0, 0.5), 0.25))
    core.hw.actuator.state[:] = [0.004, 0.0]  # left 4 mm off its initial state
    ch = Channel(('127.0.0.1', 0))
    stop = threading.Event()
    th = threading.Thread(target=serve, args=(core, ch, stop.is_set), daemon=True)
    th.start()
    rc = load_case(str(CASE)).run_config('rlt')
    rig = Rig()
    try:
        act = rig.add(ActuatorNode(context=rig.ctx, parameter_overrides=_params(
            rc, 'actuator_node', hardware='udp', controller_port=ch.address[1], bridge_retries=3)))
        assert act.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert act.trigger_activate() == TransitionCallbackReturn.FAILURE
        rig.spin_until(lambda: rig.status('actuator_node', TestStatus.STATE_ABORTED), 5.0, 'no ABORTED status')
    finally:
        rig.close()
        stop.set()
        th.join(timeout=5)
        ch.close()
    msg = rig.status('actuator_node', TestStatus.STATE_ABORTED)[-1].message
    assert msg.startswith('cannot arm: controller 127.0.0.1:') and 'refused the session: not at rest (the actuator' in msg
    assert act.exit_code == 2 and not act.armed and core.stats.samples_played == 0


def test_the_gate_arms_through_the_lifecycle_services():
    """rlt_bringup.gate.transition: configure and activate over the node's services, each answered; the node
    is armed and says READY. (Its resend after a lost response is not exercised: rclpy's lifecycle node raises
    in its executor on a transition that is not valid from its state, so a test cannot repeat one.)"""
    from lifecycle_msgs.msg import Transition

    from rlt_bringup.gate import transition
    rc = load_case(str(CASE)).run_config('rlt', duration=0.1)
    rig = Rig()
    try:
        act = rig.add(ActuatorNode(context=rig.ctx, parameter_overrides=_params(rc, 'actuator_node')))
        for tr in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
            transition(rig.probe, rig.ex, 'actuator_node', tr, 20.0)
        rig.spin_until(lambda: rig.status('actuator_node', TestStatus.STATE_READY), 5.0, 'no READY')
        assert act.armed and 'armed' in rig.status('actuator_node', TestStatus.STATE_READY)[-1].message
    finally:
        rig.close()
