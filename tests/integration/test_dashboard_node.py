"""The dashboard node in one process with the graph (issue 19): what it shows is what the graph published, it
takes only the run's authentic messages (a forged force is refused and counted), and it sees the actuator's
lifecycle. The web side is not started: the node feeds the core, whose snapshot the page would get."""

import threading
import time
from pathlib import Path

import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter

from rlt_actuator_sim.actuator_node import ActuatorNode, arm
from rlt_bringup.case import load_case
from rlt_common import qos, topics
from rlt_common.keys import generate_key_file
from rlt_common.ros import SessionFence
from rlt_dashboard.dashboard_node import DashboardNode
from rlt_dashboard.state import DashboardState
from rlt_msgs.msg import RestoringForce
from rlt_numerical.numerical_node import NumericalNode
from rlt_restart_module.restart_node import RestartNode

CASE = Path(__file__).resolve().parents[2] / 'ros2_ws/src/rlt_bringup/cases/paper-simulation.yaml'
SESSION = 0x5EED


def test_dashboard_node_shows_the_graphs_authentic_messages(tmp_path):
    key = tmp_path / 'run.key'
    generate_key_file(key)
    rc = load_case(str(CASE)).run_config('rlt', duration=0.3)
    rc.restart.update(cycle_period=0.0, reset_duration=0.2, settle_time=0.3, block_size=37)

    def params(node):
        return [Parameter(k, value=v) for k, v in dict(rc.params[node], session=SESSION, key_file=str(key)).items()]
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    act = ActuatorNode(context=ctx, parameter_overrides=params('actuator_node'))
    assert arm(act)
    graph = [act, RestartNode(context=ctx, parameter_overrides=params('restart_node')),
             NumericalNode(context=ctx, parameter_overrides=params('numerical_node'))]
    lock = threading.Lock()
    dash = DashboardNode(DashboardState(), lock, context=ctx, parameter_overrides=[
        Parameter('session', value=SESSION), Parameter('key_file', value=str(key))])
    probe = rclpy.create_node('probe', context=ctx)
    seen: list = []
    SessionFence(probe, SESSION).subscription(RestoringForce, topics.RESTORING_FORCE, seen.append, qos.LOCKSTEP)
    intruder = probe.create_publisher(RestoringForce, topics.RESTORING_FORCE, qos.LOCKSTEP)
    ex = EventsExecutor(context=ctx)
    for n in [*graph, dash, probe]:
        ex.add_node(n)
    try:
        deadline = time.monotonic() + 90
        forged = False
        while not graph[1].done.done():
            ex.spin_once(timeout_sec=0.01)
            if not forged and seen:  # the run's session is known: a forged force of step 999, untagged
                intruder.publish(RestoringForce(session=SESSION, step=999, force=1e6))
                forged = True
            assert time.monotonic() < deadline, 'the test did not end'
        end = time.monotonic() + 1.0
        while time.monotonic() < end or dash.lifecycle_client.service_is_ready() is False:
            ex.spin_once(timeout_sec=0.01)
            assert time.monotonic() < deadline + 10
        end = time.monotonic() + 2.5  # one lifecycle poll at least
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        with lock:
            s = dash.state
            snap = s.snapshot(time.monotonic())
        authentic = {int(m.step): float(m.force) for m in seen if m.step != 999}
        assert len(authentic) == 30  # 0.3 s of 0.01-s steps
        assert {k: v[0] for k, v in s.forces.items()} == authentic  # every force, exactly, and not the forged one
        assert len(s.targets) == 30 and snap['progress']['step'] == 30
        assert snap['progress']['state'] == 'finished'
        assert s.refused == {'/rlt/restoring_force': {'unauthenticated': 1, 'replayed': 0}}
        assert s.lifecycle == 'active', s.lifecycle  # armed (configured, activated), from its get_state service
        assert snap['authenticated'] is True and snap['series']['history']['forces'] == 30
        cycle = snap['series']['cycle']
        assert cycle['cycle'] == 30 and len([x for x in cycle['displacement'] if x is not None]) > 100
    finally:
        ex.shutdown()
        for n in [*graph, dash, probe]:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)
