"""A stranger in a running test's ROS domain can neither start it, nor stop it, nor fake its state: statuses,
heartbeats, publication counts and ``/diagnostics`` carry the run key's tags and the start and stop services take
proved requests only (rlt_common.graphauth). An intruder node forges and replays each of them while an in-process
graph with a run key runs; the test ends FINISHED with the offline result, and every refusal is counted.
"""

import os
import secrets
import time
from pathlib import Path

import numpy as np
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter

from rlt_actuator_sim.actuator_node import ActuatorNode, arm
from rlt_bringup.case import load_case
from rlt_bringup.offline import run_offline
from rlt_common import qos, topics
from rlt_common.graphauth import GraphKey
from rlt_common.keys import generate_key_file
from rlt_common.ros import CommandClient, SessionFence
from rlt_msgs.msg import Heartbeat, RestoringForce, TestStatus
from rlt_msgs.srv import Command
from rlt_numerical.numerical_node import NumericalNode
from rlt_restart_module.restart_node import RestartNode

CASE = Path(__file__).resolve().parents[2] / 'ros2_ws/src/rlt_bringup/cases/paper-simulation.yaml'
SESSION = 0x5EC


def _graph(ctx, rc, key_file: Path):
    def params(node, **extra):
        return [Parameter(k, value=v) for k, v in dict(rc.params[node], session=SESSION, key_file=str(key_file),
                                                       **extra).items()]
    act = ActuatorNode(context=ctx, parameter_overrides=params('actuator_node'))
    assert arm(act)
    return [act, RestartNode(context=ctx, parameter_overrides=params('restart_node')),
            NumericalNode(context=ctx, parameter_overrides=params('numerical_node', wait_for_start=True))]


class Intruder:
    """A node of the same domain without the run key: it captures the graph's state topics and forges, replays
    and calls."""

    def __init__(self, ctx):
        self.node = rclpy.create_node('intruder', context=ctx)
        self.captured: dict[str, list[bytes]] = {topics.STATUS: [], topics.HEARTBEAT: []}
        n = self.node
        for topic, t, q in ((topics.STATUS, TestStatus, qos.STATUS), (topics.HEARTBEAT, Heartbeat, qos.HEARTBEAT)):
            n.create_subscription(t, topic, self.captured[topic].append, q, raw=True)
        self.pub_status = n.create_publisher(TestStatus, topics.STATUS, qos.STATUS)
        self.pub_heartbeat = n.create_publisher(Heartbeat, topics.HEARTBEAT, qos.HEARTBEAT)
        self.start = n.create_client(Command, topics.START)
        self.stop = n.create_client(Command, topics.STOP)
        self.sent = {'status': 0, 'heartbeat': 0, 'replayed': 0}

    def forge(self) -> None:
        """An ABORTED status under the restart node's name, and a FINISHED heartbeat of the numerical node: a
        stop of the test and a peer excused from the watch, if either were taken."""
        st = TestStatus(session=SESSION, source='restart_node', state=TestStatus.STATE_ABORTED,
                        message='forged abort')  # sequence 0: the graph never sends it
        st.auth_tag = list(secrets.token_bytes(32))
        self.pub_status.publish(st)
        hb = Heartbeat(session=SESSION, source='numerical_node', state=TestStatus.STATE_FINISHED)
        hb.auth_tag = list(secrets.token_bytes(32))
        self.pub_heartbeat.publish(hb)
        self.sent['status'] += 1
        self.sent['heartbeat'] += 1

    def replay(self) -> None:
        """The oldest status and heartbeat of the graph's, byte for byte: authentic, but seen before."""
        for topic, pub in ((topics.STATUS, self.pub_status), (topics.HEARTBEAT, self.pub_heartbeat)):
            mine = [d for d in self.captured[topic] if int.from_bytes(d[-40:-32], 'little')]  # not its own
            if mine:
                pub.publish(mine[0])
                self.sent['replayed'] += 1


def _call(ex, client, request, timeout=10.0):
    deadline = time.monotonic() + timeout
    while not client.service_is_ready():
        ex.spin_once(timeout_sec=0.01)
        assert time.monotonic() < deadline, 'no service'
    fut = client.call_async(request)
    while not fut.done():
        ex.spin_once(timeout_sec=0.01)
        assert time.monotonic() < deadline, 'no answer'
    return fut.result()


def test_a_stranger_can_neither_start_stop_nor_fake_the_test(tmp_path):
    rc = load_case(str(CASE)).run_config('rlt', duration=0.3)
    rc.restart.update(cycle_period=0.0, reset_duration=0.2, settle_time=0.3, block_size=37)
    key_file, other_file = tmp_path / 'run.key', tmp_path / 'other.key'
    generate_key_file(key_file)
    generate_key_file(other_file)
    key, other = GraphKey.from_file(key_file), GraphKey.from_file(other_file)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    act, restart, num = _graph(ctx, rc, key_file)
    bad = Intruder(ctx)
    operator = rclpy.create_node('operator', context=ctx)
    forces: list = []
    SessionFence(operator, SESSION, key).subscription(RestoringForce, topics.RESTORING_FORCE, forces.append,
                                                      qos.LOCKSTEP)
    start = CommandClient(operator, topics.START, key, SESSION, 'operator')
    stop = CommandClient(operator, topics.STOP, key, SESSION, 'operator')
    wrong_key = CommandClient(operator, topics.STOP, other, SESSION, 'operator')
    wrong_session = CommandClient(operator, topics.STOP, key, SESSION + 1, 'operator')
    ex = EventsExecutor(context=ctx)
    for n in (act, restart, num, bad.node, operator):
        ex.add_node(n)
    try:
        deadline = time.monotonic() + 30
        while not (bad.captured[topics.STATUS] and bad.captured[topics.HEARTBEAT]):
            ex.spin_once(timeout_sec=0.01)
            assert time.monotonic() < deadline, 'the intruder heard nothing'
        # none of the intruder's start requests starts the test: no proof, another key's, a stale one
        for req in (Command.Request(), wrong_key.request(SESSION)):
            res = _call(ex, bad.start, req)
            assert not res.success and 'refused (unauthenticated)' in res.message
            assert start.trusted(req, res)  # the refusal is the graph's own answer
        stale = start.request(now=time.time() - 100.0)  # proved, but not fresh: refused as a replay
        stale_res = _call(ex, bad.start, stale)
        assert not stale_res.success and 'refused (replayed)' in stale_res.message
        for _ in range(20):
            bad.forge()
            bad.replay()
            end = time.monotonic() + 0.05
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.01)
        assert not num._start_requested and restart.status.state < TestStatus.STATE_RUNNING
        # the operator's own start, proved: accepted once; the same request again is a replay
        req = start.request()
        res = _call(ex, start.client, req)
        assert res.success and start.trusted(req, res), res.message
        again = _call(ex, bad.start, req)
        assert not again.success and 'refused (replayed)' in again.message
        # while the test runs: forged and replayed statuses and heartbeats, and stops of every wrong kind
        deadline = time.monotonic() + 90
        tries = 0
        next_flood = 0.0
        while not restart.done.done():
            if time.monotonic() >= next_flood:  # 20 a second: each is handled by every node (never queued up)
                bad.forge()
                bad.replay()
                next_flood = time.monotonic() + 0.05
            if tries < 3:
                for r in (Command.Request(session=SESSION), wrong_key.request(SESSION),
                          wrong_session.request(SESSION + 1)):
                    refused = _call(ex, bad.stop, r)
                    assert not refused.success and 'refused (unauthenticated)' in refused.message
                tries += 1
            ex.spin_once(timeout_sec=0.005)
            assert time.monotonic() < deadline, 'the test did not end'
        end = time.monotonic() + 1.0
        while not (act.done.done() and num.done.done()) or time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
            assert time.monotonic() < deadline + 10, 'the graph did not end'
        # a proved stop after the end: answered (the run's own answer) that the test has ended
        late = stop.request()
        late_res = _call(ex, stop.client, late)
        assert not late_res.success and 'already ended' in late_res.message and stop.trusted(late, late_res)
    finally:
        ex.shutdown()
        for n in (act, restart, num, bad.node, operator):
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)
    # the test ran as if the intruder had not been there
    assert restart.exit_code == 0 and num.exit_code == 0 and act.exit_code == 0
    assert restart.status.state == TestStatus.STATE_FINISHED
    off = run_offline(rc)
    f = np.array([m.force for m in forces])
    assert [m.step for m in forces] == list(range(1, 31))
    np.testing.assert_allclose(f, off.force[1:], rtol=1e-9, atol=1e-9 * np.max(np.abs(f)))
    # and every node counted what it refused, by kind, never more than was sent
    for node in (act, restart, num):
        got = node.ledger.fence.refused
        for topic in ('/rlt/status', '/rlt/heartbeat'):
            assert got[topic]['unauthenticated'] > 0 and got[topic]['replayed'] > 0, (node.get_name(), got)
            assert got[topic]['unauthenticated'] <= bad.sent['status']
    assert num.ledger.fence.refused['/rlt/start'] == {'unauthenticated': 2, 'replayed': 2}
    assert restart.ledger.fence.refused['/rlt/stop'] == {'unauthenticated': 9, 'replayed': 0}
    assert os.path.exists(key_file)
