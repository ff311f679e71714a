"""What ``ros2 launch rlt_bringup rlt_graph.launch.py`` starts, as plain data: the processes of one run of a
case, their parameter file and the start gate (:mod:`rlt_bringup.gate`), so the launch file only translates
them into launch actions and a test can start the same processes without the launch tool.

The parameter file and the run configuration the recorder stores are written beside the bag, in
``<bag>.launch/`` (nothing is left in ``/tmp``); the bag itself is created by the recorder.
"""

from __future__ import annotations

import datetime
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from rlt_bringup.case import load_case
from rlt_bringup.provenance import write_run_config
from rlt_common.errors import ConfigError


@dataclass(frozen=True)
class Process:
    """One process of the graph: ``ros2 run <package> <executable> [arguments]`` with the parameter file."""

    package: str
    executable: str
    arguments: tuple[str, ...] = ()
    lifecycle: bool = False
    parameters: bool = True


@dataclass(frozen=True)
class LaunchPlan:
    """The processes of one run, in start order, and where its files are."""

    bag: Path
    folder: Path
    params_file: Path
    processes: tuple[Process, ...] = field(default_factory=tuple)


def plan(case: str, method: str, bag: str = '', storage: str = 'mcap', hardware: str = '', controller: str = '',
         emulator: bool = True, arm: bool = True, duration: float | None = None,
         here: Path | None = None) -> LaunchPlan:
    """The launch of ``method`` of ``case``, as ``rlt run`` validates and expands it.

    Args:
        bag: Bag directory to create; default ``rlt-<case>-<run>-<UTC time>`` in ``here``.
        hardware: ``simulated`` or ``udp`` (default: the case's).
        controller: ``HOST:PORT`` of a controller (implies ``udp``).
        emulator: With ``udp``, start the controller emulator on the case's ``controller_port``.
        arm: The start gate arms the actuator; false: arm it by hand (``ros2 lifecycle set``).
        duration: Seconds of the excitation to run (default the case's).
        here: Directory of a relative ``bag`` (default the working directory).

    Raises:
        ConfigError: A bad case, run or argument (one line), or a bag that exists.
    """
    c = load_case(case)
    rc = c.run_config(method, duration=duration)
    params = rc.ros_parameters()
    act = params['actuator_node']['ros__parameters']
    if hardware:
        act['hardware'] = hardware
    if controller:
        host, _, port = controller.rpartition(':')
        if not host or not port.isdigit():
            raise ConfigError('launch', 'controller', f'expected HOST:PORT, got {controller!r}')
        act.update(hardware='udp', controller_host=host, controller_port=int(port))
    params['numerical_node']['ros__parameters']['wait_for_start'] = True  # the start gate releases the test
    for name in ('numerical_node', 'restart_node', 'actuator_node'):
        params[name]['ros__parameters']['recorded'] = True  # each waits for the recorder before it ends
    stamp = datetime.datetime.now(datetime.UTC).strftime('%Y%m%dT%H%M%SZ')
    bag_path = (here or Path.cwd()) / (bag or f'rlt-{c.name}-{rc.label}-{stamp}')
    bag_path = bag_path.resolve()
    if bag_path.exists():
        raise ConfigError('launch', 'bag', f'{bag_path} exists already; a bag is never overwritten')
    folder = bag_path.with_name(bag_path.name + '.launch')
    folder.mkdir(parents=True, exist_ok=True)
    cfg = folder / 'run_config.json'
    write_run_config(rc, cfg)
    params['recorder_node'] = {'ros__parameters': {
        'bag_path': str(bag_path), 'storage': storage, 'run_config_file': str(cfg),
        'stop_after_nodes': 'numerical_node,restart_node,actuator_node'}}
    pfile = folder / 'params.yaml'
    pfile.write_text(yaml.safe_dump(params))
    procs: list[Process] = []
    if act.get('hardware') == 'udp' and emulator:
        procs.append(Process('rlt_actuator_sim', 'controller_emulator',
                             ('--port', str(act['controller_port']), '--params-file', str(pfile)), parameters=False))
    procs += [Process('rlt_recorder', 'recorder_node'),
              Process('rlt_actuator_sim', 'actuator_node', lifecycle=True),
              Process('rlt_restart_module', 'restart_node'),
              Process('rlt_numerical', 'numerical_node'),
              Process('rlt_bringup', 'start_gate', () if arm else ('--no-arm',), parameters=False)]
    return LaunchPlan(bag_path, folder, pfile, tuple(procs))
