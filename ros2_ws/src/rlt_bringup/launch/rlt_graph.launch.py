"""Launch the three-node RTHT-RLT graph and its recorder with a case's parameters (on a full ROS 2 install).

    ros2 launch rlt_bringup rlt_graph.launch.py                      # the paper's simulation case, RLT
    ros2 launch rlt_bringup rlt_graph.launch.py method:=rtht case:=/path/to/case.yaml bag:=/data/run1
    ros2 launch rlt_bringup rlt_graph.launch.py case:=paper-experiment method:=rlt-2   # a named run, real time
    ros2 launch rlt_bringup rlt_graph.launch.py arm:=false          # configure only; arm by hand:
    ros2 lifecycle set /actuator_node activate
    ros2 launch rlt_bringup rlt_graph.launch.py hardware:=udp        # through the UDP bridge and the emulator
    ros2 launch rlt_bringup rlt_graph.launch.py hardware:=udp emulator:=false controller:=192.168.1.20:47000

The case file is validated and expanded into one ROS parameter file per run by the same code the
``rlt`` command uses, so both start identical graphs. The recorder writes every topic to ``bag``
(default ``rlt-<case>-<run>-<UTC time>`` in the working directory) and stops once the three nodes
have ended; ``ros2 run rlt_analysis report BAG`` then makes the report. Unlike ``rlt run``, launch has no
start gate: the recorder is listed first, but a volatile topic (``rlt/numerical_state``) may lose its
first messages if the recorder matches late; the bag's loss account says so.

The actuator node is a lifecycle node: launch configures it, and with ``arm:=true`` (the default)
activates it once it is inactive; nothing moves before. ``ros2 service call /rlt/stop std_srvs/srv/Trigger``
(or ``rlt stop``) is the operator stop: a controlled return to the initial state.
"""

import datetime
import tempfile
from pathlib import Path

import yaml
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.events import matches_action
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from lifecycle_msgs.msg import Transition


def _nodes(context):
    from rlt_bringup.case import load_case
    case = load_case(LaunchConfiguration('case').perform(context))
    rc = case.run_config(LaunchConfiguration('method').perform(context))
    params = rc.ros_parameters()
    act = params['actuator_node']['ros__parameters']
    hardware = LaunchConfiguration('hardware').perform(context)
    if hardware:
        act['hardware'] = hardware
    controller = LaunchConfiguration('controller').perform(context)
    if controller:
        host, _, port = controller.rpartition(':')
        act.update(hardware='udp', controller_host=host, controller_port=int(port))
    emulate = act.get('hardware') == 'udp' and LaunchConfiguration('emulator').perform(context) == 'true'
    from rlt_bringup.provenance import write_run_config
    stamp = datetime.datetime.now(datetime.UTC).strftime('%Y%m%dT%H%M%SZ')
    bag = LaunchConfiguration('bag').perform(context) or f'rlt-{case.name}-{rc.label}-{stamp}'
    cfg = Path(tempfile.mkdtemp(prefix='rlt-run-')) / 'run_config.json'
    write_run_config(rc, cfg)
    params['recorder_node'] = {'ros__parameters': {
        'bag_path': str(Path(bag).resolve()), 'storage': LaunchConfiguration('storage').perform(context),
        'run_config_file': str(cfg), 'stop_after_nodes': 'numerical_node,restart_node,actuator_node'}}
    with tempfile.NamedTemporaryFile('w', suffix='.yaml', prefix='rlt-params-', delete=False) as fh:
        yaml.safe_dump(params, fh)
    actuator = LifecycleNode(package='rlt_actuator_sim', executable='actuator_node', name='actuator_node',
                             namespace='', parameters=[fh.name], output='screen')

    def transition(tid: int) -> EmitEvent:
        return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(actuator), transition_id=tid))
    arming = []
    if LaunchConfiguration('arm').perform(context) == 'true':
        arming.append(RegisterEventHandler(OnStateTransition(
            target_lifecycle_node=actuator, goal_state='inactive',
            entities=[transition(Transition.TRANSITION_ACTIVATE)])))
    emulator = []
    if emulate:
        emulator.append(Node(package='rlt_actuator_sim', executable='controller_emulator', name='controller_emulator',
                             arguments=['--port', str(act['controller_port']), '--params-file', fh.name],
                             output='screen'))
    return emulator + [
        Node(package='rlt_recorder', executable='recorder_node', name='recorder_node', parameters=[fh.name],
             output='screen'),
        *arming, actuator, transition(Transition.TRANSITION_CONFIGURE),
        Node(package='rlt_restart_module', executable='restart_node', name='restart_node', parameters=[fh.name],
             output='screen'),
        Node(package='rlt_numerical', executable='numerical_node', name='numerical_node', parameters=[fh.name],
             output='screen'),
    ]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument('case', default_value='paper-simulation', description='Case name or case YAML path.'),
        DeclareLaunchArgument('method', default_value='rlt', description='rlt, rtht, or a run the case names '
                              '(paper-experiment: rlt-1, rlt-2, rtht).'),
        DeclareLaunchArgument('bag', default_value='', description='Bag directory to create (default: a new '
                              'rlt-<case>-<method>-<time> folder here).'),
        DeclareLaunchArgument('storage', default_value='mcap', description='mcap or sqlite3.'),
        DeclareLaunchArgument('arm', default_value='true', description='Activate (arm) the actuator once it is '
                              'configured; false: arm by hand with ros2 lifecycle set /actuator_node activate.'),
        DeclareLaunchArgument('hardware', default_value='', description="simulated or udp (default: the case's)."),
        DeclareLaunchArgument('controller', default_value='', description='udp: HOST:PORT of the controller.'),
        DeclareLaunchArgument('emulator', default_value='true', description='udp: start the controller emulator '
                              '(on controller_port of the case, 47000 by default).'),
        OpaqueFunction(function=_nodes),
    ])
