"""The ``rlt`` command.

    rlt run CASE [--method RUN|all] [--duration S] [--clock accelerated|realtime] [--out DIR]
             [--set NODE.PARAM=VALUE ...] [--storage mcap|sqlite3]
             [--backend simulated|udp [--bridge-mode stream|upload] [--controller HOST:PORT]
              [--emulator-args ARGS]]
    rlt offline CASE [same options but --clock, --storage and the backend]
    rlt report BAG [BAG ...] [--out DIR] [--step I]
    rlt emulator [--port P] [--params-file F] [--clock C] [--drop P --duplicate P --reorder P --delay S]
    rlt stop                 operator stop of the running test (rlt/stop, proved): a controlled abort
    rlt resume DIR [--run RUN] [--allow-change NODE.PARAM --set NODE.PARAM=V]   go on with an interrupted run
    rlt controller-test HOST:PORT [--mode stream|upload] [--key-file F]   the controller link's conformance kit
    rlt keygen FILE / rlt session FILE   a new run key (the graph's and the link's, mode 0600) / session id
    rlt dashboard [BAG] [--domain N] [--bind ADDR] [--port P]   the live test (or a bag) in the browser
    rlt node NODE --case CASE --session-file F --key-file K [--print]   one node of a run across hosts
    rlt run CASE --method RUN --remote NODE[,NODE] --session-file F --key-file K   the rest of it, here

``run`` starts the three node processes over DDS for each method (``--backend udp``: the actuator node
bridges to a controller over UDP, by default the controller emulator started on a free loopback port);
``offline`` runs the same cores in this process without ROS. A RUN is a method (rlt, rtht) or a run the case
names (paper-experiment: rlt-1, rlt-2, rtht). Both compute the pure-numerical reference once
(:mod:`rlt_bringup.results`) and write to DIR:

    histories/<run>.csv      per-step d_i, R_i, measured d and v, attempts, repeatability error
    metrics.json             comparisons (percent) for displacement and damper force, peaks, run facts; for
                             run, the comparisons and peaks are the report's (derived from report/metrics.json)
    params/, logs/           (run only) each node's parameters, the run configuration, each node's log
    bags/<run>/              (run only) the rosbag2 bag of every topic
    report/                  (run only) the report from the bags and the reference: metrics.json, figures, report.html
"""

from __future__ import annotations

import argparse
import functools
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from rlt_common.errors import RltError

if TYPE_CHECKING:
    from rlt_analysis.history import StepHistory
    from rlt_bringup.case import RunConfig

#: Commands that are programs of their own, by module (``main(argv, prog)``).
_OWN_OPTIONS = {'emulator': 'rlt_actuator_sim.emulator', 'controller-test': 'rlt_actuator_sim.controller_test',
                'keygen': 'rlt_actuator_sim.linkauth', 'node': 'rlt_bringup.host_node',
                'session': 'rlt_bringup.host_node:session_main', 'dashboard': 'rlt_dashboard.cli'}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='rlt', description='Real-time hybrid testing with restart loading.')
    sub = ap.add_subparsers(dest='command', required=True)
    for name, helptext in (('run', 'run a case through the three-process ROS 2 graph'),
                           ('offline', 'run a case with the same cores in one process, without ROS'),
                           ('plan', "each run's lab time, samples, bag size and peak command rates (no ROS)")):
        p = sub.add_parser(name, help=helptext)
        p.add_argument('case', help='shipped case name (paper-simulation) or path to a case YAML')
        p.add_argument('--method', '--run', dest='method', default='all', metavar='RUN',
                       help="method (rlt, rtht) or named run of the case; 'all' runs the case's runs (default)")
        p.add_argument('--duration', type=float, default=None, help='use only this much of the record (s)')
        p.add_argument('--out', type=Path, default=None, help='results folder (default results/CASE)')
        p.add_argument('--quiet', action='store_true', help='no progress lines')
        p.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE',
                       help='override one node parameter of the case (repeatable), e.g. restart_node.stream_lead=0.5')
        if name == 'run':
            p.add_argument('--clock', choices=('accelerated', 'realtime'), default=None,
                           help="test clock (default: the case's; offline always runs unpaced)")
            p.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap',
                           help='rosbag2 storage of the bags (default mcap)')
            p.add_argument('--backend', choices=('simulated', 'udp'), default=None,
                           help="actuator hardware (default: the case's): the simulated model, or the UDP bridge")
            p.add_argument('--bridge-mode', choices=('stream', 'upload'), default=None,
                           help='udp: stream setpoints, or upload each block as a trajectory (accelerated only)')
            p.add_argument('--controller', default=None, metavar='HOST:PORT',
                           help='udp: a running controller to bridge to (default: start the emulator)')
            p.add_argument('--emulator-args', default='', metavar='ARGS',
                           help="udp: extra arguments of the emulator, e.g. '--drop 0.05 --reorder 0.05'")
            p.add_argument('--remote', default='', metavar='NODE[,NODE]',
                           help='nodes started on other hosts (rlt node): waited for and checked, not started here')
            p.add_argument('--session-file', type=Path, default=None, help='--remote: the session (rlt session)')
            p.add_argument('--key-file', type=Path, default=None, help='the run key (rlt keygen; default: a new one)')
            p.add_argument('--dashboard', nargs='?', const='127.0.0.1:8765', default=None, metavar='[ADDRESS:]PORT',
                           help='serve the live dashboard (default 127.0.0.1:8765; rlt dashboard -h)')
    for name, helptext in (('emulator', 'the controller emulator: a UDP actuator controller running the model'),
                           ('controller-test', "the conformance kit of a lab's controller: rlt controller-test "
                                               'HOST:PORT [--mode stream|upload] [--key-file F]'),
                           ('keygen', "a new run key, the graph's and the controller link's: rlt keygen FILE"),
                           ('session', 'a new session id for one run across hosts: rlt session FILE'),
                           ('node', 'one node of a case on this host, for a run across hosts (rlt node -h)'),
                           ('dashboard', 'the live test, or a bag, in the browser (rlt dashboard -h)')):
        sub.add_parser(name, help=helptext, add_help=False).add_argument('args', nargs=argparse.REMAINDER)
    p = sub.add_parser('stop', help='operator stop of the running test (rlt/stop): a controlled abort')
    p.add_argument('--timeout', type=float, default=10.0, help='wait this long for the restart node (s)')
    p.add_argument('--out', type=Path, default=None,
                   help="the run writing this results folder (needed when several runs are on this host)")
    p.add_argument('--after-step', type=int, default=0, metavar='N',
                   help='wait until the test has accepted step N, then stop (a planned pause; rlt resume goes on)')
    p.add_argument('--key-file', type=Path, default=None, help="the run key that proves it (default: the run's)")
    p = sub.add_parser('resume', help='go on with an interrupted rlt run from its bag, as a new bag segment')
    p.add_argument('out', type=Path, metavar='DIR', help='the results folder of the interrupted run')
    p.add_argument('--run', default=None, help='the run to resume (when the folder holds several)')
    p.add_argument('--allow-change', action='append', default=[], metavar='NODE.PARAM',
                   help='let this parameter differ from the run (only how the graph streams and watches)')
    p.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE',
                   help='a new value of an --allow-change parameter')
    p.add_argument('--quiet', action='store_true', help='no progress lines')
    p = sub.add_parser('model', help='OpenSees model files: rlt model check MODEL.py [--case CASE]')
    msub = p.add_subparsers(dest='model_command', required=True)
    q = msub.add_parser('check', help="pre-flight of an OpenSees model with a case's dt, record and damper "
                                      '(no ROS): masses, modes, what build left, every warning; exit 0 or 2')
    q.add_argument('model', help='the model file (defines build(ops)), a path or a package:// URI')
    q.add_argument('--case', default=None, help='shipped case name or case YAML (default paper-simulation)')
    q.add_argument('--units', default=None, choices=('N-m-s', 'kip-in-s', 'kN-mm-s'),
                   help="the model file's units (default: the case's numerical_node.model_units)")
    p = sub.add_parser('report', help='metrics, figures and an HTML report from bags alone')
    p.add_argument('bags', nargs='+', type=Path, help='bag directories')
    p.add_argument('--out', type=Path, default=Path('report'), help='output folder (default ./report)')
    p.add_argument('--step', type=int, default=None, help='step shown in Figs. 5-6 (default: peak displacement)')
    return ap


def _emulator_args(text: str) -> tuple[str, ...]:
    """``--emulator-args``, split as a shell would and checked by the emulator's own parser.

    Raises:
        ConfigError: On unbalanced quotes or an option the emulator refuses (one line naming it).
    """
    if not text.strip():  # nothing to check (the emulator's parser imports the simulator: 0.3 s of CPU)
        return ()
    import shlex

    from rlt_actuator_sim.emulator import parse_options
    from rlt_common.errors import ConfigError
    try:
        args = tuple(shlex.split(text))
    except ValueError as exc:
        raise ConfigError('--emulator-args', text, f'cannot be split into arguments ({exc})') from None
    try:
        parse_options(list(args), prog='controller_emulator')
    except ConfigError as exc:
        raise ConfigError('--emulator-args', text, str(exc)) from None
    return args


def _replaced_bytes(path: Path) -> int:
    """Bytes a bag folder holds (freed when a rerun replaces it)."""
    if not path.is_dir():
        return 0
    return sum(f.stat().st_size for f in path.rglob('*') if f.is_file())


def _check_space(out: Path, configs: dict[str, RunConfig], storage: str) -> dict[str, int]:
    """Refuse a command whose bags would not fit in ``out``'s file system (one line, exit 2).

    Returns:
        The estimated size of each run's bag (bytes).

    Raises:
        ConfigError: naming the folder, what is needed and what is free.
    """
    import shutil

    from rlt_bringup.budget import estimate_bag_bytes, human_bytes
    from rlt_common.errors import ConfigError
    sizes = {m: estimate_bag_bytes(rc, storage) for m, rc in configs.items()}
    need = int(sum(sizes.values()) * 1.05) + (16 << 20)  # a margin for the report, logs and the estimate
    free = shutil.disk_usage(out).free + sum(_replaced_bytes(out / 'bags' / m) for m in configs)
    if free < need:
        per_run = ', '.join(f'{m} {human_bytes(b)}' for m, b in sizes.items())
        raise ConfigError(str(out), '', f'the bags of this command need about {human_bytes(need)} ({per_run}), '
                          f'and only {human_bytes(free)} are free there')
    return sizes


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] and argv[0] in _OWN_OPTIONS:  # their options are their own (argparse would take them as rlt's)
        import importlib
        module, _, function = _OWN_OPTIONS[argv[0]].partition(':')
        command = getattr(importlib.import_module(module), function or 'main')
        return int(command(argv[1:], prog=f'rlt {argv[0]}'))
    args = _parser().parse_args(argv)
    if args.command in ('run', 'stop'):
        import os

        from rlt_bringup.graph import dds_environment
        # before any participant: the run's own DDS settings (a run across hosts: the hosts')
        os.environ.update(dds_environment('hosts' if getattr(args, 'remote', '') else 'supervisor'))
    if args.command == 'stop':
        from rlt_bringup.operator_stop import operator_stop
        return operator_stop(args.timeout, args.out, args.after_step, args.key_file)
    if args.command == 'resume':
        from rlt_bringup.resume_run import resume_command
        return resume_command(args.out, args.run, args.allow_change, args.set, args.quiet)
    if args.command == 'model':
        from rlt_bringup.model_check import main as model_main
        return model_main(args)
    if args.command == 'report':
        from rlt_analysis.report import main as report_main
        return report_main([str(b) for b in args.bags] + ['--out', str(args.out)]
                           + ([] if args.step is None else ['--step', str(args.step)]), prog='rlt report')
    signals = None
    if args.command == 'run':
        # The stop signals are rlt's own: the first stops the test with the specimen at rest and the results
        # are written from the record; see rlt_common.stopping. Before and after the graph runs (nothing
        # moves), a signal interrupts at once.
        from rlt_common.stopping import StopSignals
        signals = StopSignals(prog='rlt', interrupt_after=1).install()
    t0 = time.perf_counter()
    locks: list = []
    ran = False
    done: list[str] = []  # runs that ended (their histories are written)
    try:
        from rlt_bringup.case import load_case, parse_settings
        from rlt_bringup.results import write_results, writing
        from rlt_common.errors import ConfigError
        case = load_case(args.case)
        from rlt_analysis.report import figures_wanted
        figures_wanted()  # a bad RLT_REPORT_FIGURES is refused before anything runs, not after the test
        settings = parse_settings(args.set)
        if args.duration is not None and 'duration' in settings.get('numerical_node', {}):
            raise ConfigError('--set', f'numerical_node.duration={settings["numerical_node"]["duration"]}',
                              f'conflicts with --duration {args.duration}: give one of them')
        emulate = True
        emulator_args: tuple[str, ...] = ()
        if args.command == 'run':
            act = settings.setdefault('actuator_node', {})
            if args.backend:
                act['hardware'] = args.backend
            if args.bridge_mode:
                act['bridge_mode'] = args.bridge_mode
            if args.controller:
                host, _, port = args.controller.rpartition(':')
                if not (host and port.isdigit() and 0 < int(port) < 65536):
                    raise ConfigError('--controller', args.controller, 'expected HOST:PORT, e.g. 192.168.1.20:47000')
                act.update(hardware='udp', controller_host=host, controller_port=int(port))
                emulate = False
            if not act:
                del settings['actuator_node']
            emulator_args = _emulator_args(args.emulator_args)
        runs = list(case.runs) if args.method == 'all' else [args.method]
        # offline runs the cores unpaced whatever the case says: its configuration is the accelerated one
        clock = args.clock if args.command == 'run' else None if args.command == 'plan' else 'accelerated'
        configs = {m: case.run_config(m, duration=args.duration, clock=clock, settings=settings) for m in runs}
        etas: dict[str, Callable[[int, float], float]] = {}
        planned: dict[str, list[str]] = {}
        if args.command in ('plan', 'run'):
            from rlt_bringup.plan import describe, plan_runs
            # the conventional RTHT's lab time is its record's: `rlt run` plans the restart runs only
            plans = plan_runs({m: rc for m, rc in configs.items() if args.command == 'plan' or rc.method == 'rlt'})
            for m, plan in plans.items():
                rc = configs[m]
                if args.command == 'plan':
                    print('\n'.join(describe(plan)), flush=True)
                    continue
                plan.check_limits(rc.actuator['velocity_limit'], rc.actuator['acceleration_limit'],
                                  f'{case.path}: nodes.restart_node')
                lines = describe(plan)
                etas[m] = functools.partial(plan.eta, realtime=rc.clock == 'realtime')
                planned[m] = lines[:1] + (lines[-1:] if plan.stopped else [])  # said as the run starts
            if args.command == 'plan':
                return 0
        first = next(iter(configs.values()))
        for note in first.model_notes:  # the model is the same in every run of a case
            print(f'rlt: model: {note}', file=sys.stderr, flush=True)
        for warning in first.model_warnings:
            print(f'rlt: warning: {first.numerical["model_file"]}: {warning}', file=sys.stderr, flush=True)
        out: Path = args.out or Path('results') / case.name
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(str(out), '', f'cannot create the results folder ({exc.strerror or exc})') from None
        owner = {'command': args.command, 'case': case.name, 'runs': ','.join(runs), 'pid': _pid(),
                 'out': str(out.resolve()), 'started': time.time()}
        session = domain = 0
        if args.command == 'run':
            from rlt_bringup.graph import explicit_domain
            from rlt_bringup.isolation import claim_domain, lock_results, new_session
            results_lock = lock_results(out, owner)
            locks.append(results_lock)
            _check_space(out, configs, args.storage)
            from rlt_bringup.remote import multi_host_options
            hosts = multi_host_options(args.remote, args.session_file, args.key_file, runs)
            claim = claim_domain(explicit_domain(), owner)
            locks.append(claim)
            domain, session = claim.domain, hosts.session or new_session()
            owner.update(domain=domain, session=f'{session:#018x}')
            if hosts.key_file is not None:
                owner['key_file'] = str(hosts.key_file)  # rlt stop proves its request with it
            results_lock.update(owner)  # where a tool (or rlt stop --out) finds the run's graph
            claim.lock.update(owner)
            from rlt_bringup.dashboard_run import dashboard_spec
            dash = dashboard_spec(args.dashboard, out, plans, {m: rc.clock == 'realtime' for m, rc in configs.items()})
        histories: dict[str, StepHistory] = {}
        failed = ''
        for m, rc in configs.items():
            if signals is not None and signals.requested:
                print(f'rlt: {m}: not run (interrupted by {signals.first})', file=sys.stderr, flush=True)
                continue
            print(f'rlt: {args.command} {case.name} method={m} clock={rc.clock} '
                  f'({len(rc.ground_motion().acceleration)} steps) -> {out}', file=sys.stderr, flush=True)
            for line in planned.get(m, []):
                print(f'rlt: {line}', file=sys.stderr, flush=True)
            if args.command == 'run':
                import shutil

                from rlt_bringup.graph import run_graph
                old = out / 'bags' / m
                if old.exists():
                    # A rerun into the same results folder replaces that folder's results, bag included.
                    print(f'rlt: replacing the previous bag {old}', file=sys.stderr, flush=True)
                    shutil.rmtree(old)
                ran = True
                assert signals is not None  # installed above for the run command
                signals.interrupt_after = 0  # from here the stop is controlled: the specimen returns to rest
                try:
                    h = run_graph(rc, out, show_progress=not args.quiet, storage=args.storage,
                                  emulate_controller=emulate, emulator_args=emulator_args, domain=domain,
                                  session=session, signals=signals, eta=etas.get(m), remote=hosts.remote,
                                  key_file=hosts.key_file, dashboard=dash)
                finally:
                    hosts.used(out)
                    # the results are written from the record whatever the first two signals said; a third skips
                    signals.interrupt_after = 3
                if signals.exit_now:
                    raise KeyboardInterrupt  # a third signal: no results, the bag is closed as it was
                recd = h.info.get('recording')
                print(f'rlt: {m}: bag {h.info["bag"]}: '
                      + (recd['summary'] if recd else 'NOT CLOSED: the recorder could not close it (rlt report reads '
                         'it up to its last intact chunk; see logs/)'), file=sys.stderr, flush=True)
            else:
                from rlt_bringup.offline import run_offline
                h = run_offline(rc)
            done.append(m)
            histories[m] = h
            print(f'rlt: {m}: {h.completed_steps}/{h.total_steps} steps in {h.info["wall_time_s"]:.1f} s wall'
                  + (f' -- ABORTED: {h.info["reason"]}' if h.info.get('aborted') else ''), file=sys.stderr, flush=True)
            aborts = h.info.get('aborts', [])
            for line in aborts[1:6]:  # how the others stopped: the specimen's return among them
                print(f'rlt: {m}:   then {line}', file=sys.stderr, flush=True)
            specimen = h.info.get('final_status', {}).get('actuator_node')
            if h.info.get('aborted') and specimen and not any(a.startswith('actuator_node: ') for a in aborts):
                # the actuator ended its part as streamed (the restart node's return to rest): where it left it
                print(f'rlt: {m}:   then actuator_node: {specimen}', file=sys.stderr, flush=True)
            for name, fault in h.info.get('exit_faults', {}).items():
                print(f'rlt: {m}:   warning: {name} ended its test FINISHED but did not exit cleanly (exit code '
                      f'{fault["exit_code"]}); its threads\' stacks are in {fault["log"]}', file=sys.stderr, flush=True)
            if h.info.get('aborted') and not failed:
                failed = f'{m}: {h.info["reason"]}'
            writing(out / 'histories' / f'{m}.csv', h.write_csv, out / 'histories' / f'{m}.csv')
        if not histories:
            print('rlt: interrupted before any run started; nothing was written', file=sys.stderr)
            return 130
        interrupted = signals.first if signals is not None else ''
        metrics, report_failure = write_results(args.command, case.name, str(case.path), configs, histories, out,
                                                interrupted, t0)
        failed = failed or report_failure
        print(f'rlt: results in {out} ({metrics["wall_time_s"]:.1f} s)', file=sys.stderr)
        if args.command == 'run':
            from rlt_bringup.resume_run import resume_hint
            for m, h in histories.items():
                hint = resume_hint(out, configs[m], h) if (h.info.get('aborted') or interrupted) else ''
                if hint:
                    print(f'rlt: {hint}', file=sys.stderr)
        if interrupted:
            print(f'rlt: interrupted by {interrupted}: the test was stopped with the specimen at rest; the results '
                  'above are from what was recorded', file=sys.stderr)
            return 130
        if failed:
            print(f'rlt: error: {failed}', file=sys.stderr)
            return 1
        return 0
    except RltError as exc:
        # Bad input, or a test that could not be started (nothing was released): 2. After a run: 1.
        print(f'rlt: error: {exc}', file=sys.stderr)
        return 1 if done else 2
    except OSError as exc:
        where = f'{exc.filename}: ' if exc.filename else ''
        print(f'rlt: error: {where}{exc.strerror or exc}', file=sys.stderr)
        return 1 if done else 2
    except KeyboardInterrupt:
        print('rlt: interrupted' + ('; the bags are closed, rlt report makes the report from them' if ran else
                                    '; nothing was running'), file=sys.stderr)
        return 130
    finally:
        for lock in locks:
            lock.release()


def _pid() -> int:
    import os
    return os.getpid()


if __name__ == '__main__':
    raise SystemExit(main())
