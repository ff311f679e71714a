"""Launch the three-node RTHT-RLT graph with a case's parameters (on a full ROS 2 install).

    ros2 launch rlt_bringup rlt_graph.launch.py                      # the paper's simulation case, RLT
    ros2 launch rlt_bringup rlt_graph.launch.py method:=rtht case:=/path/to/case.yaml

The case file is validated and expanded into one ROS parameter file per run by the same code the
``rlt`` command uses, so both start identical graphs.
"""

import tempfile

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
    with tempfile.NamedTemporaryFile('w', suffix='.yaml', prefix='rlt-params-', delete=False) as fh:
        yaml.safe_dump(params, fh)
    return [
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
        DeclareLaunchArgument('method', default_value='rlt', description='rlt or rtht.'),
        OpaqueFunction(function=_nodes),
    ])
