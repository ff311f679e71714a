"""Launch the three-node RTHT-RLT graph and its recorder with a case's parameters (on a full ROS 2 install).

    ros2 launch rlt_bringup rlt_graph.launch.py                      # the paper's simulation case, RLT
    ros2 launch rlt_bringup rlt_graph.launch.py method:=rtht case:=/path/to/case.yaml bag:=/data/run1
    ros2 launch rlt_bringup rlt_graph.launch.py case:=paper-experiment method:=rlt-2   # a named run, real time
    ros2 launch rlt_bringup rlt_graph.launch.py arm:=false          # arm by hand (the gate waits for it):
    ros2 lifecycle set /actuator_node configure && ros2 lifecycle set /actuator_node activate
    ros2 launch rlt_bringup rlt_graph.launch.py hardware:=udp        # through the UDP bridge and the emulator
    ros2 launch rlt_bringup rlt_graph.launch.py hardware:=udp emulator:=false controller:=192.168.1.20:47000
    # a run across hosts (docs/multi_host.md), the same on both with ROS_DOMAIN_ID set:
    ros2 launch rlt_bringup rlt_graph.launch.py role:=numerical session_file:=run.session key_file:=run.key
    ros2 launch rlt_bringup rlt_graph.launch.py role:=lab session_file:=run.session key_file:=run.key

The case file is validated and expanded into one ROS parameter file by the same code the ``rlt``
command uses (:func:`rlt_bringup.launch_plan.graph_plan`: the processes of :mod:`rlt_bringup.topology`, their
parameters and run configuration), so both start identical graphs; that file and the run configuration are
written beside the bag, in ``<bag>.launch/``. The recorder writes every topic to ``bag``
(default ``rlt-<case>-<run>-<UTC time>`` in the working directory) and stops once the three nodes have ended;
``ros2 run rlt_analysis report BAG`` then makes the report. The start gate (``rlt_bringup start_gate``,
:mod:`rlt_bringup.gate`, the same as ``rlt run``'s) arms the actuator once the recorder has subscribed to its
topics, and releases the test once every node is READY and the recorder has subscribed to every topic the
nodes publish: nothing is lost before the recorder matched.

The actuator node is a lifecycle node: the gate configures and activates it (``arm:=false``: arm it by hand);
nothing moves before. ``rlt stop --key-file BAG.launch/run.key`` is the operator stop: a controlled return to the
initial state. Its request (``rlt_msgs/srv/Command``) is proved with the run key: a plain ``ros2 service call``
without the proof is refused.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node


def _nodes(context):
    from rlt_bringup.launch_plan import plan
    arg = lambda name: LaunchConfiguration(name).perform(context)  # noqa: E731
    p = plan(arg('case'), arg('method'), bag=arg('bag'), storage=arg('storage'), hardware=arg('hardware'),
             controller=arg('controller'), emulator=arg('emulator') == 'true', arm=arg('arm') == 'true',
             duration=float(arg('duration')) if arg('duration') else None, role=arg('role'),
             session_file=arg('session_file'), key_file=arg('key_file'))
    out = []
    if arg('role') != 'all':  # the hosts' DDS settings (UDP on every interface, the SUBNET range)
        from rlt_bringup.dds import dds_environment
        out += [SetEnvironmentVariable(k, v) for k, v in dds_environment('hosts').items()]
    for proc in p.processes:
        kind = LifecycleNode if proc.lifecycle else Node
        extra = {'namespace': ''} if proc.lifecycle else {}
        out.append(kind(package=proc.package, executable=proc.executable, name=proc.executable,
                        parameters=[str(p.params_file)] if proc.parameters else [], arguments=list(proc.arguments),
                        output='screen', **extra))
    return out


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument('case', default_value='paper-simulation', description='Case name or case YAML path.'),
        DeclareLaunchArgument('method', default_value='rlt', description='rlt, rtht, or a run the case names '
                              '(paper-experiment: rlt-1, rlt-2, rtht).'),
        DeclareLaunchArgument('bag', default_value='', description='Bag directory to create (default: a new '
                              'rlt-<case>-<method>-<time> folder here).'),
        DeclareLaunchArgument('storage', default_value='mcap', description='mcap or sqlite3.'),
        DeclareLaunchArgument('duration', default_value='',
                              description="Seconds of the excitation (default: the case's)."),
        DeclareLaunchArgument('arm', default_value='true', description='The start gate arms (configures and '
                              'activates) the actuator; false: arm it by hand with ros2 lifecycle set.'),
        DeclareLaunchArgument('hardware', default_value='', description="simulated or udp (default: the case's)."),
        DeclareLaunchArgument('controller', default_value='', description='udp: HOST:PORT of the controller.'),
        DeclareLaunchArgument('emulator', default_value='true', description='udp: start the controller emulator '
                              '(on controller_port of the case, 47000 by default).'),
        DeclareLaunchArgument('role', default_value='all', description='all (one host), or the host of a run '
                              'across hosts: numerical (the numerical node) or lab (the others, recorder, gate).'),
        DeclareLaunchArgument('session_file', default_value='', description='role numerical or lab: the session '
                              '(rlt session FILE).'),
        DeclareLaunchArgument('key_file', default_value='', description='role numerical or lab: the run key '
                              '(rlt keygen FILE).'),
        OpaqueFunction(function=_nodes),
    ])
