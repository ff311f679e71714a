"""Two runs that share a ROS domain (as when a domain is given by hand twice, or a stale run lingers): every
``rlt_msgs`` message carries its run's session, and each node drops and counts the other run's. Both graphs,
the same node names in one domain, give their own offline results; the actuator plays only its own blocks."""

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
from rlt_common.ros import SessionFence
from rlt_msgs.msg import RestoringForce
from rlt_numerical.numerical_node import NumericalNode
from rlt_restart_module.restart_node import RestartNode

CASE = Path(__file__).resolve().parents[2] / 'ros2_ws/src/rlt_bringup/cases/paper-simulation.yaml'


def _config(pga: float):
    rc = load_case(str(CASE)).run_config('rlt', duration=0.3)
    rc.restart.update(cycle_period=0.0, reset_duration=0.2, settle_time=0.3, block_size=37)
    rc.numerical['target_pga'] = pga
    return rc


def _graph(ctx, rc, session: int):
    def params(node):
        return [Parameter(k, value=v) for k, v in dict(rc.params[node], session=session).items()]
    act = ActuatorNode(context=ctx, parameter_overrides=params('actuator_node'))
    assert arm(act)
    return [act, RestartNode(context=ctx, parameter_overrides=params('restart_node')),
            NumericalNode(context=ctx, parameter_overrides=params('numerical_node'))]


def test_two_runs_in_one_domain_never_see_each_other():
    rcs = {11: _config(0.30), 22: _config(0.60)}  # two different tests: different histories
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    graphs = {s: _graph(ctx, rc, s) for s, rc in rcs.items()}
    probe = rclpy.create_node('probe', context=ctx)
    forces: dict[int, list] = {s: [] for s in rcs}
    fences = {s: SessionFence(probe, s) for s in rcs}
    for s, fence in fences.items():
        fence.subscription(RestoringForce, topics.RESTORING_FORCE, lambda m, s=s: forces[s].append(m), qos.LOCKSTEP)
    ex = EventsExecutor(context=ctx)
    for n in [probe, *(n for g in graphs.values() for n in g)]:
        ex.add_node(n)
    try:
        deadline = time.monotonic() + 90
        while not all(g[1].done.done() for g in graphs.values()):
            ex.spin_once(timeout_sec=0.01)
            assert time.monotonic() < deadline, 'the two tests did not end'
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
    finally:
        ex.shutdown()
        for g in graphs.values():
            for n in g:
                n.destroy_node()
        probe.destroy_node()
        rclpy.try_shutdown(context=ctx)
    for s, rc in rcs.items():
        act, restart, num = graphs[s]
        off = run_offline(rc)
        f = np.array([m.force for m in forces[s]])
        assert [m.step for m in forces[s]] == list(range(1, 31))
        np.testing.assert_allclose(f, off.force[1:], rtol=1e-9, atol=1e-9 * np.max(np.abs(f)))
        assert restart.exit_code == 0 and num.exit_code == 0
        # each node saw the other run's traffic on its topics, and dropped all of it
        assert act.ledger.dropped.get('/rlt/setpoints', 0) > 0
        assert restart.ledger.dropped.get('/rlt/measurements', 0) > 0
        assert restart.ledger.dropped.get('/rlt/target', 0) > 0
        assert num.ledger.dropped.get('/rlt/restoring_force', 0) > 0
        other = 33 - s
        assert fences[s].dropped.get('/rlt/restoring_force', 0) == len(forces[other])
        # the actuator played exactly its own run's samples, none of the other's
        assert act.hw.samples_played == restart.core.stats.samples == off.info['samples']
    assert not np.allclose([m.force for m in forces[11]], [m.force for m in forces[22]])
