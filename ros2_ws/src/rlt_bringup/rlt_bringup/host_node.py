"""``rlt node`` and ``rlt session``: one node of a case on this host, for a run across hosts
(:mod:`rlt_bringup.remote`, docs/multi_host.md).

    rlt session FILE [--force]                 a new session id for one multi-host run (copy it to every host)
    rlt node NODE --case CASE [--method RUN] [--duration S] [--clock C] [--set NODE.PARAM=V ...]
             --session-file FILE --key-file FILE [--out DIR] [--print]

``rlt node`` writes the node's ROS parameter file (``DIR/params/<run>.<node>.yaml``: the case's parameters
as ``rlt run`` gives them, with the session, the run key and ``recorded``), holds this host's lock of the run's
domain (``ROS_DOMAIN_ID``, required), and runs the node in the hosts' DDS settings with exactly the command it
prints first, the equivalent ``ros2 run`` (``--print``: print it and exit). Its stop signals go to the node,
which stops under control; the exit code is the node's.
"""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import FrameType

import yaml

from rlt_bringup.topology import NODE_NAMES, NODES
from rlt_common.errors import ConfigError, RltError


def _parser(prog: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=prog, description='Start one node of a case on this host, for a run across '
                                 'hosts: rlt run CASE --remote NODE[,NODE] on the lab host waits for it.')
    ap.add_argument('node', choices=NODE_NAMES, help='the node to run here')
    ap.add_argument('--case', required=True, help='shipped case name or path to a case YAML (as the runner\'s)')
    ap.add_argument('--method', '--run', dest='method', default=None, metavar='RUN',
                    help="method or named run of the case (default: the case's first run)")
    ap.add_argument('--duration', type=float, default=None, help='use only this much of the record (s)')
    ap.add_argument('--clock', choices=('accelerated', 'realtime'), default=None, help="default: the case's")
    ap.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE',
                    help='override one node parameter of the case (repeatable; the runner must be given the same)')
    ap.add_argument('--session-file', type=Path, required=True, help='the run\'s session (rlt session FILE)')
    ap.add_argument('--key-file', type=Path, required=True, help='the run key (rlt keygen FILE, mode 0600)')
    ap.add_argument('--out', type=Path, default=None, help='folder of its parameter file (default results/CASE)')
    ap.add_argument('--log-level', default='info', help='ROS log level of the node (default info)')
    ap.add_argument('--print', dest='dry', action='store_true', help='write the parameters, print the command, exit')
    return ap


def node_command(node: str, params_file: Path, log_level: str) -> list[str]:
    """The ``ros2 run`` of ``node`` with its parameter file (``rlt node`` runs the executable with the same
    arguments, ``[4:]``)."""
    proc = next(p for p in NODES if p.name == node)
    return ['ros2', 'run', proc.package, proc.executable, '--ros-args', '--params-file', str(params_file),
            '--log-level', log_level]


def prepare(args: argparse.Namespace) -> tuple[Path, dict[str, str], int]:
    """Validate the case for ``args.node``; write its parameter file. Returns it, the environment, the domain.

    Raises:
        RltError: One line naming the bad case, parameter, file or variable.
    """
    from rlt_bringup.case import load_case, parse_settings
    from rlt_bringup.dds import node_environment
    from rlt_bringup.launch_plan import graph_parameters
    from rlt_bringup.remote import read_session_file, required_domain
    from rlt_common.graphauth import GraphKey
    domain = required_domain(f'rlt node {args.node}')
    session = read_session_file(args.session_file)
    key_file = GraphKey.checked_file(args.key_file)  # a bad key is refused here, before the node starts
    case = load_case(args.case)
    method = args.method or next(iter(case.runs))
    rc = case.run_config(method, duration=args.duration, clock=args.clock, settings=parse_settings(args.set))
    params = graph_parameters(rc, session=session, record=True, key_file=key_file)
    out: Path = args.out or Path('results') / case.name
    params_file = (out / 'params' / f'{rc.label}.{args.node}.yaml').resolve()
    try:
        params_file.parent.mkdir(parents=True, exist_ok=True)
        params_file.write_text(yaml.safe_dump({args.node: params[args.node]}, sort_keys=False))
    except OSError as exc:
        raise ConfigError(str(params_file), '', f'cannot write the parameter file: {exc.strerror or exc}') from None
    # the node's supervisor is this command (node_environment names this process): it stops when this one dies
    return params_file, node_environment(domain, hosts=True), domain


def main(argv: list[str] | None = None, prog: str = 'rlt node') -> int:
    """``rlt node``: see the module's docstring. Exit 2 with one line on bad input."""
    args = _parser(prog).parse_args(sys.argv[1:] if argv is None else argv)
    from rlt_bringup.dds import executable
    from rlt_bringup.isolation import claim_domain
    try:
        params_file, env, domain = prepare(args)
        cmd = node_command(args.node, params_file, args.log_level)
        shown = {k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS',
                                     'FASTRTPS_DEFAULT_PROFILES_FILE') if env.get(k)}
        print(f'{prog}: ' + ' '.join(f'{k}={shlex.quote(v)}' for k, v in shown.items()) + ' '
              + shlex.join(cmd), file=sys.stderr, flush=True)
        if args.dry:
            return 0
        claim = claim_domain(domain, {'command': 'node', 'node': args.node, 'case': args.case, 'pid': os.getpid(),
                                      'out': str(params_file.parent.parent), 'started': time.time()})
    except RltError as exc:
        print(f'{prog}: error: {exc}', file=sys.stderr)
        return 2
    from rlt_common.stopping import STOP_SIGNALS, stop_signals_blocked
    proc = next(p for p in NODES if p.name == args.node)
    child: list[subprocess.Popen[bytes]] = []
    held: list[int] = []  # a stop signal that came before the node was started: it gets it once it is

    def forward(signum: int, _frame: FrameType | None) -> None:
        if not child:
            held.append(signum)
        elif child[0].poll() is None:
            child[0].send_signal(signum)  # the node's own handlers stop it under control

    try:
        for s in STOP_SIGNALS:
            signal.signal(s, forward)
        # In a process group of its own, so a Ctrl-C reaches it once (forwarded), not once from the terminal and
        # once from here (a third stop signal makes a node exit at once); started with the stop signals blocked,
        # as rlt starts its nodes, so one that comes during its imports is held until its handlers are in place.
        with stop_signals_blocked():
            child.append(subprocess.Popen([str(executable(proc.package, proc.executable)), *cmd[4:]], env=env,
                                          process_group=0))
        for signum in held:
            child[0].send_signal(signum)
        code = child[0].wait()
        return 128 - code if code < 0 else code  # killed by signal N: 128 + N, as a shell says
    finally:
        claim.release()


def session_main(argv: list[str] | None = None, prog: str = 'rlt session') -> int:
    """``rlt session FILE [--force]``: a new session id for one multi-host run."""
    from rlt_bringup.remote import write_session_file
    ap = argparse.ArgumentParser(prog=prog, description='Write a new session id for one run across hosts; give '
                                 'the same file to every host (rlt node --session-file, rlt run --session-file).')
    ap.add_argument('file', type=Path)
    ap.add_argument('--force', action='store_true', help='replace an existing file')
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        session = write_session_file(args.file, args.force)
    except RltError as exc:
        print(f'{prog}: error: {exc}', file=sys.stderr)
        return 2
    print(f'{prog}: session {session:#018x} in {args.file}', file=sys.stderr)
    return 0
