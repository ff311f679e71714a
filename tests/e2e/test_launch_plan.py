"""The launch file's graph without the launch tool (not installable here): the processes of
:func:`rlt_bringup.launch_plan.plan`, started as ``ros2 launch`` starts them (each executable with
``--ros-args -r __node:=NAME --params-file FILE``), in their own ROS domain. The start gate makes the launch as
lossless as ``rlt run``: the bag holds the actuator's arming and every message the nodes announced; nothing is
written outside the bag's folder."""

import os
import signal
import subprocess
import time

import pytest

from rlt_analysis.bag import BagSource
from rlt_bringup.graph import dds_environment, executable
from rlt_bringup.isolation import claim_domain
from rlt_bringup.launch_plan import plan
from rlt_common.errors import ConfigError

pytestmark = pytest.mark.slow


def test_the_launched_graph_is_gated_recorded_without_loss_and_leaves_nothing_in_tmp(tmp_path):
    tmp_before = set(os.listdir('/tmp'))
    p = plan('paper-simulation', 'rlt', bag='bag', duration=0.5, here=tmp_path)
    assert p.folder == tmp_path / 'bag.launch' and p.params_file.parent == p.folder and not p.bag.exists()
    assert [q.executable for q in p.processes] == ['recorder_node', 'actuator_node', 'restart_node',
                                                   'numerical_node', 'start_gate']
    claim = claim_domain(None, {'command': 'pytest', 'case': 'launch plan', 'out': str(tmp_path)})
    env = dict(os.environ, ROS_DOMAIN_ID=str(claim.domain), **dds_environment('node'))
    procs: dict[str, subprocess.Popen] = {}
    try:
        for q in p.processes:
            cmd = [str(executable(q.package, q.executable)), *q.arguments, '--ros-args', '-r',
                   f'__node:={q.executable}']
            if q.parameters:
                cmd += ['--params-file', str(p.params_file)]
            procs[q.executable] = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL,
                                                   stderr=(tmp_path / f'{q.executable}.log').open('w'))
        deadline = time.monotonic() + 120
        while procs['start_gate'].poll() is None:
            assert time.monotonic() < deadline, 'the start gate did not release the test'
            time.sleep(0.05)
        assert procs['start_gate'].returncode == 0, (tmp_path / 'start_gate.log').read_text()
        deadline = time.monotonic() + 120
        while any(pr.poll() is None for pr in procs.values()):
            assert time.monotonic() < deadline, {n: pr.poll() for n, pr in procs.items()}
            time.sleep(0.1)
    finally:
        for pr in procs.values():
            if pr.poll() is None:
                pr.send_signal(signal.SIGINT)
        for pr in procs.values():
            try:
                pr.wait(timeout=30)
            except subprocess.TimeoutExpired:
                pr.kill()
        claim.release()
    logs = {n: (tmp_path / f'{n}.log').read_text() for n in procs}
    assert 'start_gate: the test is released' in logs['start_gate']
    bag = BagSource(p.bag)
    acc = bag.recording_account()
    assert acc is not None and acc['lossless'] and acc['lost_messages'] == 0, acc
    assert acc['nodes_announced'] == ['/actuator_node', '/numerical_node', '/recorder_node', '/restart_node']
    arming = [m.goal_state.label for _t, _ts, m in bag.messages({'/actuator_node/transition_event'})]
    assert arming == ['configuring', 'inactive', 'activating', 'active'], arming
    steps = [m.step for _t, _ts, m in bag.messages({'/rlt/restoring_force'})]
    assert steps == list(range(1, 51))  # 0.5 s of the record: every step, from the first
    last = {m.source: m.state for _t, _ts, m in bag.messages({'/rlt/status'})}
    assert last['restart_node'] == last['actuator_node'] == last['numerical_node'] == 3, last  # FINISHED
    assert {n: pr.returncode for n, pr in procs.items()} == {n: 0 for n in procs}, logs
    # what the launch left in /tmp before: rlt-params-*.yaml, rlt-run-*/ (other work on the host may add its own)
    assert not {f for f in set(os.listdir('/tmp')) - tmp_before if f.startswith(('rlt-params-', 'rlt-run-'))}
    assert sorted(f.name for f in p.folder.iterdir()) == ['params.yaml', 'run.key', 'run_config.json']
    assert (p.folder / 'run.key').stat().st_mode & 0o777 == 0o600  # the launch's run key, its owner's only


def test_a_plan_refuses_a_bag_that_exists_and_a_bad_controller(tmp_path):
    (tmp_path / 'old').mkdir()
    with pytest.raises(ConfigError, match='exists already; a bag is never overwritten'):
        plan('paper-simulation', 'rlt', bag='old', here=tmp_path)
    with pytest.raises(ConfigError, match="controller: expected HOST:PORT, got 'nowhere'"):
        plan('paper-simulation', 'rlt', bag='new', controller='nowhere', here=tmp_path)
