"""One description of the graph (issue 13): ``rlt run`` (the supervisor) and ``ros2 launch`` (launch_plan.plan)
start the same processes with the same parameters, from rlt_bringup.topology and launch_plan.graph_plan."""

import yaml

from rlt_bringup.case import load_case
from rlt_bringup.launch_plan import RECORD_WINDOW, graph_plan, plan, stop_bound
from rlt_bringup.topology import ARMING, NODE_NAMES, NODES, RECORDER_NAME

STARTED = ['recorder_node', 'actuator_node', 'restart_node', 'numerical_node']


def test_the_supervisor_and_the_launch_file_start_the_same_processes_with_the_same_parameters(tmp_path):
    rc = load_case('paper-simulation').run_config('rlt', duration=0.5)
    run = graph_plan(rc, bag=tmp_path / 'run' / 'bag', params_file=tmp_path / 'run' / 'p.yaml',
                     run_config_file=tmp_path / 'run' / 'rc.json', session=42)
    launch = plan('paper-simulation', 'rlt', bag='bag', duration=0.5, here=tmp_path)
    assert [p.name for p in run.processes] == STARTED
    assert [p.name for p in launch.processes] == STARTED + ['start_gate']
    assert run.processes == launch.processes[:-1] and [p.lifecycle for p in run.processes] == [False, True, False, False]
    on_disk = yaml.safe_load(launch.params_file.read_text())
    assert on_disk == launch.parameters
    for name in NODE_NAMES:
        mine, theirs = run.parameters[name]['ros__parameters'], launch.parameters[name]['ros__parameters']
        assert mine['session'] == 42 and theirs['session'] == 0
        assert mine['recorded'] is theirs['recorded'] is True
        assert {k: v for k, v in mine.items() if k not in ('session', 'key_file')} == {
            k: v for k, v in theirs.items() if k not in ('session', 'key_file')}
        assert theirs['key_file'].endswith('bag.launch/run.key')  # each start has its run key
    assert launch.parameters['numerical_node']['ros__parameters']['wait_for_start'] is True
    assert launch.parameters['restart_node']['ros__parameters']['record_window'] == RECORD_WINDOW  # accelerated
    rec = launch.parameters[RECORDER_NAME]['ros__parameters']
    assert rec['stop_after_nodes'] == ','.join(NODE_NAMES) and rec['stop_timeout'] == stop_bound(rc) + 30.0
    assert rec['bag_path'] == str(launch.bag) and rec['run_config_file'] == str(launch.folder / 'run_config.json')
    assert NODES[0].name == 'actuator_node' and ARMING == (1, 3)  # configure, then activate


def test_an_unrecorded_run_has_no_recorder_and_the_emulator_comes_first(tmp_path):
    rc = load_case('paper-simulation').run_config('rlt', duration=0.5)
    p = graph_plan(rc, bag=tmp_path / 'bag', params_file=tmp_path / 'p.yaml', run_config_file=tmp_path / 'rc.json',
                   record=False, actuator={'hardware': 'udp', 'controller_host': '127.0.0.1', 'controller_port': 4711},
                   emulator_args=('--drop', '0.05'))
    assert [q.name for q in p.processes] == ['controller_emulator', 'actuator_node', 'restart_node', 'numerical_node']
    assert p.processes[0].arguments == ('--port', '4711', '--params-file', str(tmp_path / 'p.yaml'), '--drop', '0.05')
    assert RECORDER_NAME not in p.parameters and not (tmp_path / 'rc.json').exists()
    assert all(p.parameters[n]['ros__parameters']['recorded'] is False for n in NODE_NAMES)
    assert p.parameters['restart_node']['ros__parameters']['record_window'] == 0  # no recorder to wait for
