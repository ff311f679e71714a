"""The one description of a run's graph: its processes in start order (:mod:`rlt_bringup.topology`), their ROS
parameters and the files they read, used by ``rlt run`` (:mod:`rlt_bringup.graph`) and by ``ros2 launch
rlt_bringup rlt_graph.launch.py`` (:func:`plan`), so the launch file only translates it into launch actions and a
test can start the same processes without the launch tool.

What both starts share (:func:`graph_plan`): the numerical node waits for the start gate (``wait_for_start``);
every node carries the run's session and knows whether it is recorded; a recorded accelerated stream runs at
most :data:`RECORD_WINDOW` blocks ahead of the recorder (nothing is lost however slow it is); the recorder stops
once the three nodes have ended, or :func:`stop_bound` plus a margin after a stop; the run configuration the
recorder stores holds the parameters the nodes were given. A launch writes its parameter file and run
configuration beside the bag, in ``<bag>.launch/`` (nothing is left in ``/tmp``); the bag itself is created by
the recorder.
"""

from __future__ import annotations

import datetime
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from rlt_bringup.case import RunConfig, load_case
from rlt_bringup.provenance import write_run_config
from rlt_bringup.topology import EMULATOR, GATE, NODE_NAMES, NODES, RECORDER, RECORDER_NAME, Process
from rlt_common.errors import ConfigError
from rlt_common.modes import ClockMode

#: Blocks the accelerated stream may run ahead of the recorder (restart_node.record_window).
RECORD_WINDOW = 128
#: How much longer than :func:`stop_bound` the recorder keeps recording after a stop (s): the nodes' last
#: announcements reach it after their controlled stops.
RECORDER_STOP_MARGIN = 30.0

__all__ = ['RECORD_WINDOW', 'GraphPlan', 'Process', 'graph_parameters', 'graph_plan', 'plan', 'stop_bound']


@dataclass(frozen=True)
class GraphPlan:
    """The processes of one run, in start order, their parameters and where its files are."""

    bag: Path
    folder: Path
    params_file: Path
    processes: tuple[Process, ...] = field(default_factory=tuple)
    #: The content of :attr:`params_file` (``{node: {ros__parameters: {...}}}``).
    parameters: dict[str, Any] = field(default_factory=dict)

    def process(self, name: str) -> Process | None:
        """The process named ``name``, if the plan starts one."""
        return next((p for p in self.processes if p.name == name), None)


def stop_bound(rc: RunConfig) -> float:
    """How long the graph may take to stop under control after it is told to (s): the actuator's return to
    rest from anywhere in its stroke within the abort bounds, a lost peer's heartbeat timeout, and margins for
    start-up and the announcements."""
    a = rc.actuator
    ramp = (a['velocity_limit'] / a['abort_acceleration'] + 2.0 * a['stroke_limit'] / a['abort_velocity']
            + 2.0 * a['abort_velocity'] / a['abort_acceleration'])
    return ramp + max(a['heartbeat_timeout'], rc.restart['heartbeat_timeout']) + 20.0


def graph_parameters(rc: RunConfig, *, session: int = 0, record: bool = True, bag: Path | None = None,
                     storage: str = 'mcap', run_config_file: Path | None = None,
                     actuator: dict[str, Any] | None = None, resume: dict[str, Any] | None = None,
                     key_file: Path | None = None) -> dict[str, Any]:
    """The ROS parameter file of one run of the graph.

    Args:
        rc: Validated run configuration.
        session: The run's session id (0: none, a graph started by hand).
        record: A recorder is in the graph (``bag``, ``storage`` and ``run_config_file`` are its).
        actuator: Actuator parameters that replace the case's (the hardware, the controller's address).
        resume: A resumed run's ``resume`` section (its ``point_file`` goes to the numerical and restart nodes).
        key_file: The run key every node and the recorder authenticate the graph with (``None``: none).
    """
    params: dict[str, Any] = rc.ros_parameters()
    key = str(key_file) if key_file is not None else ''
    if resume:
        for name in ('numerical_node', 'restart_node'):
            params[name]['ros__parameters']['resume_file'] = str(resume['point_file'])
    params['actuator_node']['ros__parameters'].update(actuator or {})
    params['numerical_node']['ros__parameters']['wait_for_start'] = True  # the start gate releases the test
    for name in NODE_NAMES:
        params[name]['ros__parameters']['session'] = session
        params[name]['ros__parameters']['recorded'] = record  # each waits for the recorder before it ends
        params[name]['ros__parameters']['key_file'] = key
    if record:
        if rc.clock == ClockMode.ACCELERATED:
            params['restart_node']['ros__parameters']['record_window'] = RECORD_WINDOW
        params[RECORDER_NAME] = {'ros__parameters': {
            'bag_path': str(bag), 'storage': storage, 'run_config_file': str(run_config_file), 'session': session,
            'stop_after_nodes': ','.join(NODE_NAMES), 'stop_timeout': stop_bound(rc) + RECORDER_STOP_MARGIN,
            'key_file': key}}
    return params


def emulated_controller(rc: RunConfig, key_file: Path) -> dict[str, object]:
    """The actuator node's settings for the controller emulator ``rlt run`` starts (``hardware: udp``): a free
    loopback port and, unless the case names a key, the run key ``key_file`` (the graph's, 0600), so the link is
    authenticated (protocol version 2) as a lab's is. Empty for another hardware.

    Raises:
        ConfigError: A key file the case names that cannot be used (one line naming it).
    """
    if rc.actuator.get('hardware') != 'udp':
        return {}
    from rlt_bringup.dds import free_udp_port
    from rlt_common.keys import read_key_file
    out: dict[str, object] = {'controller_host': '127.0.0.1', 'controller_port': free_udp_port()}
    if rc.actuator.get('controller_key_file'):  # the case's key: checked here, before anything starts
        try:
            read_key_file(Path(str(rc.actuator['controller_key_file'])).expanduser())
        except ConfigError as exc:
            raise ConfigError('actuator_node', 'controller_key_file', str(exc)) from None
    else:
        out['controller_key_file'] = str(key_file)
    return out


def run_key_file(path: Path) -> Path:
    """A new run key at ``path`` (mode 0600; one left by an earlier start of the same run is replaced)."""
    from rlt_common.keys import generate_key_file
    path.parent.mkdir(parents=True, exist_ok=True)
    generate_key_file(path, force=True)
    return path


def graph_plan(rc: RunConfig, *, bag: Path, params_file: Path, run_config_file: Path, record: bool = True,
               storage: str = 'mcap', session: int = 0, actuator: dict[str, Any] | None = None,
               emulator: bool = True, emulator_args: tuple[str, ...] = (),
               gate: tuple[str, ...] | None = None, resume: dict[str, Any] | None = None,
               key_file: Path | None = None) -> GraphPlan:
    """Write the parameter file (and, recorded, the run configuration) of one run; return its processes.

    Args:
        bag: The bag the recorder creates (it must not exist; not checked here).
        emulator: With ``hardware: udp``, start the controller emulator on ``controller_port``.
        emulator_args: Extra arguments of the emulator (fault injection).
        gate: Start the ``start_gate`` executable last, with these arguments (``ros2 launch``; ``rlt run``
            gates the graph itself).
        resume: A resumed run's ``resume`` section (:func:`graph_parameters`; it goes into the run configuration).
        key_file: The run key (:func:`graph_parameters`).
    """
    params = graph_parameters(rc, session=session, record=record, bag=bag, storage=storage,
                              run_config_file=run_config_file, actuator=actuator, resume=resume, key_file=key_file)
    if record:
        write_run_config(rc, run_config_file, parameters={n: dict(params[n]['ros__parameters']) for n in NODE_NAMES},
                         extra={'resume': resume} if resume else None)
    params_file.parent.mkdir(parents=True, exist_ok=True)
    params_file.write_text(yaml.safe_dump(params, sort_keys=False))
    act = params['actuator_node']['ros__parameters']
    procs: list[Process] = []
    if emulator and act.get('hardware') == 'udp':
        key = ('--key-file', str(act['controller_key_file'])) if act.get('controller_key_file') else ()
        procs.append(Process(EMULATOR.package, EMULATOR.executable, ('--port', str(act['controller_port']),
                                                                     '--params-file', str(params_file), *key,
                                                                     *emulator_args), parameters=False))
    procs += [*((RECORDER,) if record else ()), *NODES]
    if gate is not None:
        # the gate's statuses are checked and its start request proved with the run key, as every node's
        proof = ('--session', str(session), '--key-file', str(key_file)) if key_file is not None else ()
        procs.append(Process(GATE.package, GATE.executable, (*gate, *proof), parameters=False))
    return GraphPlan(bag, params_file.parent, params_file, tuple(procs), params)


#: The hosts of a run across hosts, as the launch file's ``role`` names them, and the nodes each starts
#: (``lab`` also starts the recorder and the start gate; ``all`` is the single-host graph).
ROLES = {'all': NODE_NAMES, 'numerical': ('numerical_node',), 'lab': ('actuator_node', 'restart_node')}


def plan(case: str, method: str, bag: str = '', storage: str = 'mcap', hardware: str = '', controller: str = '',
         emulator: bool = True, arm: bool = True, duration: float | None = None,
         here: Path | None = None, role: str = 'all', session_file: str = '', key_file: str = '') -> GraphPlan:
    """The launch of ``method`` of ``case``, as ``rlt run`` validates and expands it.

    Args:
        bag: Bag directory to create; default ``rlt-<case>-<run>-<UTC time>`` in ``here``.
        hardware: ``simulated`` or ``udp`` (default: the case's).
        controller: ``HOST:PORT`` of a controller (implies ``udp``).
        emulator: With ``udp``, start the controller emulator on the case's ``controller_port``.
        arm: The start gate arms the actuator; false: arm it by hand (``ros2 lifecycle set``).
        duration: Seconds of the excitation to run (default the case's).
        here: Directory of a relative ``bag`` (default the working directory).
        role: ``all`` (one host), or the host of a run across hosts (:data:`ROLES`): ``numerical`` starts the
            numerical node alone (as ``rlt node numerical_node``), ``lab`` the others with the recorder and the
            gate (as ``rlt run --remote numerical_node``, less its configuration check); both take the run's
            ``session_file`` and ``key_file``.

    Raises:
        ConfigError: A bad case, run, role or argument (one line), or a bag that exists.
    """
    if role not in ROLES:
        raise ConfigError('launch', 'role', f'{role!r}: expected one of {", ".join(ROLES)}')
    if role != 'all' and not (session_file and key_file):
        raise ConfigError('launch', 'role', f'{role}: a run across hosts needs session_file and key_file')
    c = load_case(case)
    rc = c.run_config(method, duration=duration)
    act: dict[str, Any] = {}
    if hardware:
        act['hardware'] = hardware
    if controller:
        host, _, port = controller.rpartition(':')
        if not host or not port.isdigit():
            raise ConfigError('launch', 'controller', f'expected HOST:PORT, got {controller!r}')
        act.update(hardware='udp', controller_host=host, controller_port=int(port))
    stamp = datetime.datetime.now(datetime.UTC).strftime('%Y%m%dT%H%M%SZ')
    bag_path = ((here or Path.cwd()) / (bag or f'rlt-{c.name}-{rc.label}-{stamp}')).resolve()
    if bag_path.exists():
        raise ConfigError('launch', 'bag', f'{bag_path} exists already; a bag is never overwritten')
    folder = bag_path.with_name(bag_path.name + '.launch')
    session = 0
    if role == 'all':
        key = run_key_file(folder / 'run.key')
    else:
        from rlt_bringup.remote import read_session_file
        from rlt_common.graphauth import GraphKey
        key = GraphKey.checked_file(Path(key_file))
        session = read_session_file(Path(session_file).expanduser())
    if act.get('hardware', rc.actuator.get('hardware')) == 'udp' and not rc.actuator.get('controller_key_file'):
        act.setdefault('controller_key_file', str(key))  # the emulator and the bridge share the run key
    full = graph_plan(rc, bag=bag_path, params_file=folder / 'params.yaml', run_config_file=folder / 'run_config.json',
                      storage=storage, actuator=act, emulator=emulator, gate=() if arm else ('--no-arm',),
                      key_file=key, session=session)
    here_nodes = set(ROLES[role])
    keep = tuple(p for p in full.processes
                 if p.name in here_nodes or (role != 'numerical' and p.name not in NODE_NAMES))
    return GraphPlan(full.bag, full.folder, full.params_file, keep, full.parameters)
