"""The processes of the graph, as plain data: the one list ``rlt run`` (:mod:`rlt_bringup.graph`), the launch
file (:mod:`rlt_bringup.launch_plan`) and the start gate (:mod:`rlt_bringup.gate`) start and wait for.

Nothing here imports ROS, so the start gate and the launch file read it without cost.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Process:
    """One process of the graph: ``ros2 run <package> <executable> [arguments]``.

    Attributes:
        lifecycle: A lifecycle node (the start gate arms it; the launch file starts it as a ``LifecycleNode``).
        parameters: It reads the run's ROS parameter file (``--ros-args --params-file``); the emulator and the
            start gate take plain arguments instead.
    """

    package: str
    executable: str
    arguments: tuple[str, ...] = ()
    lifecycle: bool = False
    parameters: bool = True

    @property
    def name(self) -> str:
        """The node's (or process's) name: its executable's, as ``rlt run`` and ``ros2 launch`` name it."""
        return self.executable


ACTUATOR = Process('rlt_actuator_sim', 'actuator_node', lifecycle=True)
RESTART = Process('rlt_restart_module', 'restart_node')
NUMERICAL = Process('rlt_numerical', 'numerical_node')
#: The three nodes, in start order (the actuator first: it is armed before the others are needed).
NODES = (ACTUATOR, RESTART, NUMERICAL)
RECORDER = Process('rlt_recorder', 'recorder_node')
#: Started before everything else with ``hardware: udp``: the nodes' bridge talks to it from the start.
EMULATOR = Process('rlt_actuator_sim', 'controller_emulator', parameters=False)
#: ``ros2 launch``'s start gate (``rlt run`` gates the graph in its own process).
GATE = Process('rlt_bringup', 'start_gate', parameters=False)

NODE_NAMES = tuple(p.name for p in NODES)
RECORDER_NAME = RECORDER.name
#: The lifecycle transitions that arm the actuator, in order (lifecycle_msgs ``Transition``: configure 1,
#: activate 3); it refuses the first if its hardware is not at rest, and nothing moves before the second.
ARMING = (1, 3)
