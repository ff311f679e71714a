"""Launch the three-node RTHT-RLT graph and its recorder with a case's parameters (on a full ROS 2 install).

    ros2 launch rlt_bringup rlt_graph.launch.py                      # the paper's simulation case, RLT
    ros2 launch rlt_bringup rlt_graph.launch.py method:=rtht case:=/path/to/case.yaml bag:=/data/run1
    ros2 launch rlt_bringup rlt_graph.launch.py case:=paper-experiment method:=rlt-2   # a named run, real time

The case file is validated and expanded into one ROS parameter file per run by the same code the
``rlt`` command uses, so both start identical graphs. The recorder writes every topic to ``bag``
(default ``rlt-<case>-<run>-<UTC time>`` in the working directory) and stops once the three nodes
have ended; ``ros2 run rlt_analysis report BAG`` then makes the report. Unlike ``rlt run``, launch has no
start gate: the recorder is listed first, but a volatile topic (``rlt/numerical_state``) may lose its
first messages if the recorder matches late; the bag's loss account says so.
"""

import datetime
import tempfile
from pathlib import Path

import yaml
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context):
    from rlt_bringup.case import load_case
    case = load_case(LaunchConfiguration('case').perform(context))
    rc = case.run_config(LaunchConfiguration('method').perform(context))
    params = rc.ros_parameters()
    from rlt_bringup.provenance import write_run_config
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime('%Y%m%dT%H%M%SZ')
    bag = LaunchConfiguration('bag').perform(context) or f'rlt-{case.name}-{rc.label}-{stamp}'
    cfg = Path(tempfile.mkdtemp(prefix='rlt-run-')) / 'run_config.json'
    write_run_config(rc, cfg)
    params['recorder_node'] = {'ros__parameters': {
        'bag_path': str(Path(bag).resolve()), 'storage': LaunchConfiguration('storage').perform(context),
        'run_config_file': str(cfg), 'stop_after_nodes': 'numerical_node,restart_node,actuator_node'}}
    with tempfile.NamedTemporaryFile('w', suffix='.yaml', prefix='rlt-params-', delete=False) as fh:
        yaml.safe_dump(params, fh)
    return [
        Node(package='rlt_recorder', executable='recorder_node', name='recorder_node', parameters=[fh.name],
             output='screen'),
        Node(package='rlt_actuator_sim', executable='actuator_node', name='actuator_node', parameters=[fh.name],
             output='screen'),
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
        OpaqueFunction(function=_nodes),
    ])
