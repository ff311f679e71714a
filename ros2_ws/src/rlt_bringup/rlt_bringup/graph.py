"""Multi-process runner: starts the three node executables as separate processes over DDS, monitors the
test from an in-process node (progress, outcome, per-step histories), and stops everything cleanly.

A recorder process (``rlt_recorder/recorder_node``) starts first and records every topic to a rosbag2
bag. With ``hardware: udp`` and ``emulate_controller``, the controller emulator
(``rlt_actuator_sim/controller_emulator``) starts before the nodes, on a free loopback port. The actuator
node is a lifecycle node: it is configured and activated (armed) through its lifecycle services once it
is up, and nothing moves before. The numerical node is started with ``wait_for_start: true`` and released through its start service
only once the monitor's subscriptions have matched every publisher and the recorder has subscribed to
every topic the nodes publish, so no message of the test is missed by either.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import yaml

from rlt_bringup.case import RunConfig
from rlt_bringup.results import MethodHistory
from rlt_common.errors import RltError

NODES = (('rlt_actuator_sim', 'actuator_node'), ('rlt_restart_module', 'restart_node'),
         ('rlt_numerical', 'numerical_node'))
RECORDER = ('rlt_recorder', 'recorder_node')
#: Blocks the accelerated stream may run ahead of the recorder (restart_node.record_window).
RECORD_WINDOW = 128
#: Niceness of the recorder process (``RLT_RECORDER_NICE``): it takes the CPU the test leaves, and the
#: stream waits for it only when it is more than RECORD_WINDOW blocks behind.
RECORDER_NICE = int(os.environ.get('RLT_RECORDER_NICE', '10'))


def executable(package: str, name: str) -> Path:
    """``<prefix>/lib/<package>/<name>``, as ``ros2 run`` finds it.

    Raises:
        RltError: If the package or executable is not installed.
    """
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError as exc:
        raise RltError(f'package {package} is not installed (run scripts/setup.sh)') from exc
    exe = prefix / 'lib' / package / name
    if not exe.is_file():
        raise RltError(f'{exe}: executable not found (run scripts/setup.sh)')
    return exe


def free_udp_port() -> int:
    """A UDP port free on the loopback interface now."""
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


def _transition(node, executor, target: str, transition: int, timeout: float) -> None:
    """Ask a lifecycle node for one transition over its ``change_state`` service.

    Raises:
        RltError: If the service does not answer or the transition fails.
    """
    from lifecycle_msgs.srv import ChangeState
    client = node.create_client(ChangeState, f'/{target}/change_state')
    try:
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            executor.spin_once(timeout_sec=0.02)
            if time.monotonic() > deadline:
                raise RltError(f'{target}: no lifecycle service /{target}/change_state within {timeout:.0f} s')
        req = ChangeState.Request()
        req.transition.id = transition
        fut = client.call_async(req)
        while not fut.done():
            executor.spin_once(timeout_sec=0.02)
            if time.monotonic() > deadline:
                raise RltError(f'{target}: lifecycle transition {transition} not answered within {timeout:.0f} s')
        if not fut.result().success:
            names = {1: 'configure', 2: 'cleanup', 3: 'activate', 4: 'deactivate'}
            raise RltError(f'{target}: {names.get(transition, f"lifecycle transition {transition}")} failed')
    finally:
        node.destroy_client(client)


def pick_domain_id() -> int:
    """The ``ROS_DOMAIN_ID`` of the environment, or one derived from the process id (isolates runs)."""
    env = os.environ.get('ROS_DOMAIN_ID', '')
    if env.strip().isdigit():
        return int(env)
    return 1 + os.getpid() % 100


@dataclass
class _Monitor:
    states: dict[str, tuple[int, str]] = field(default_factory=dict)
    last_step: int = 0
    targets: int = 0
    timing: dict[str, dict[str, str]] = field(default_factory=dict)  # /diagnostics values by status name


def _clock_text(seconds: float) -> str:
    if not math.isfinite(seconds):
        return '--:--:--'
    s = int(round(seconds))
    return f'{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}'


def progress_line(label: str, step: int, total: int, elapsed: float, timing: dict[str, dict[str, str]],
                  period: float = 0.0) -> str:
    """``rlt: RUN step i/N (p %) elapsed h:mm:ss ETA h:mm:ss [real-time figures]``.

    With a fixed restart period ``period`` (s of test time, real time) the ETA is the cycles left times
    the period. Otherwise it extrapolates the average rate since the start: restart cycles grow longer with
    the step, so an early ETA is a lower bound. The real-time figures are the latest ``/diagnostics`` of
    the playback clock (underruns, lowest buffer level, p99 lateness).
    """
    rate = step / elapsed if elapsed > 0 else 0.0
    eta = (total - step) * period if period > 0 else (total - step) / rate if rate > 0 else math.inf
    line = (f'rlt: {label} step {step}/{total} ({100.0 * step / max(total, 1):.1f} %)  elapsed {_clock_text(elapsed)}'
            f'  ETA {_clock_text(eta)}')
    play = timing.get('actuator_node: playback')
    if play:
        try:
            line += (f'  underruns {int(float(play["underruns"]))}  buffer min '
                     f'{float(play["buffer_level_min_samples"]):.0f} samples  playback p99 '
                     f'{1e3 * float(play["lateness_p99_s"]):.2f} ms')
        except (KeyError, ValueError):
            pass
    return line


def _stop(proc: subprocess.Popen, grace: float) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=grace)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def run_graph(rc: RunConfig, out_dir: Path, *, show_progress: bool = True, timeout: float | None = None,
              log_level: str = 'warn', record: bool = True, storage: str = 'mcap',
              emulate_controller: bool = True, emulator_args: tuple[str, ...] = ()) -> MethodHistory:
    """Run one method of a case through the three-process graph.

    Args:
        rc: Validated run configuration.
        out_dir: Results folder; parameters go to ``params/``, node logs to ``logs/``.
        show_progress: Print ``step i/N, cycles/s, ETA`` to stderr every 2 s.
        timeout: Wall-clock limit (s) for the whole run; ``None`` for none.
        log_level: ROS log level of the nodes.
        record: Record every topic to ``out_dir/bags/<method>`` (a rosbag2 bag; it must not exist).
        storage: ``mcap`` or ``sqlite3``.
        emulate_controller: With ``hardware: udp``, start the controller emulator on a free loopback port
            (``False``: the actuator node talks to the controller its parameters name).
        emulator_args: Extra arguments of the emulator (fault injection: ``--drop 0.05`` ...).

    Returns:
        The per-step history, with ``info`` holding the outcome (``aborted``, ``reason``) and timings.
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.experimental import EventsExecutor
    from rlt_msgs.msg import LoadingTarget, RestoringForce, TestStatus
    from std_srvs.srv import Trigger

    from rlt_common import qos, topics
    from rlt_common.convert import from_time

    t_wall0 = time.perf_counter()
    gm = rc.ground_motion()
    total = len(gm.acceleration)
    hist = MethodHistory.empty(rc.label, total, rc.numerical['dt'])
    mon = _Monitor()

    params = rc.ros_parameters()
    params['numerical_node']['ros__parameters']['wait_for_start'] = True
    act_params = params['actuator_node']['ros__parameters']
    emulate = emulate_controller and act_params.get('hardware') == 'udp'
    if emulate:
        act_params['controller_host'] = '127.0.0.1'
        act_params['controller_port'] = free_udp_port()
    pdir = out_dir / 'params'
    ldir = out_dir / 'logs'
    pdir.mkdir(parents=True, exist_ok=True)
    ldir.mkdir(parents=True, exist_ok=True)
    bag = out_dir / 'bags' / rc.label
    if record:
        from rlt_bringup.provenance import write_run_config
        cfg = pdir / f'{rc.label}.run_config.json'
        if bag.exists():
            raise RltError(f'{bag}: exists already; a bag is never overwritten')
        bag.parent.mkdir(parents=True, exist_ok=True)
        if rc.clock == 'accelerated':
            # Nothing is lost however slow the recorder: the stream waits for it (at most 128 blocks ahead).
            params['restart_node']['ros__parameters']['record_window'] = RECORD_WINDOW
        write_run_config(rc, cfg, parameters={n: dict(params[n]['ros__parameters']) for _, n in NODES})
        params['recorder_node'] = {'ros__parameters': {
            'bag_path': str(bag), 'storage': storage, 'run_config_file': str(cfg),
            'stop_after_nodes': ','.join(n for _, n in NODES)}}
    pfile = pdir / f'{rc.label}.yaml'
    pfile.write_text(yaml.safe_dump(params, sort_keys=False))

    domain = pick_domain_id()
    if show_progress:
        print(f'rlt: {rc.label}: ROS domain {domain} (operator stop: ROS_DOMAIN_ID={domain} rlt stop)',
              file=sys.stderr, flush=True)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('rlt_monitor', context=ctx)
    executor = EventsExecutor(context=ctx)
    executor.add_node(node)

    def on_target(msg: LoadingTarget) -> None:
        hist.target[msg.step] = msg.displacement
        mon.targets = max(mon.targets, msg.step)

    def on_force(msg: RestoringForce) -> None:
        hist.record(msg.step, msg.force, msg.displacement, msg.velocity, msg.attempts, msg.repeatability_error,
                    msg.flagged, from_time(msg.header.stamp))
        mon.last_step = max(mon.last_step, msg.step)

    def on_status(msg: TestStatus) -> None:
        mon.states[msg.source] = (msg.state, msg.message)
        if msg.state == TestStatus.STATE_RUNNING and msg.source == 'restart_node':
            hist.info['test_time_s'] = msg.test_time

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for st in msg.status:
            mon.timing[st.name] = {kv.key: kv.value for kv in st.values}

    subs = [node.create_subscription(LoadingTarget, topics.TARGET, on_target, qos.LOCKSTEP),
            node.create_subscription(RestoringForce, topics.RESTORING_FORCE, on_force, qos.LOCKSTEP),
            node.create_subscription(TestStatus, topics.STATUS, on_status, qos.STATUS),
            node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics, qos.DIAGNOSTICS)]
    start_client = node.create_client(Trigger, topics.START)
    from rlt_common.ros import StatusReporter
    reporter = StatusReporter(node, rc.method, rc.clock)

    procs: list[tuple[str, subprocess.Popen, IO[bytes]]] = []
    recorder: tuple[str, subprocess.Popen, IO[bytes]] | None = None
    emulator: tuple[str, subprocess.Popen, IO[bytes]] | None = None

    def start(pkg: str, name: str) -> tuple[str, subprocess.Popen, IO[bytes]]:
        log = (ldir / f'{rc.label}-{name}.log').open('wb')
        cmd = [str(executable(pkg, name)), '--ros-args', '--params-file', str(pfile), '--log-level', log_level]
        lower = None
        if name == RECORDER[1]:
            cmd[-1] = 'info'  # its one-line loss account is logged at info level
            if RECORDER_NICE:
                lower = lambda: os.nice(RECORDER_NICE)  # noqa: E731
        return name, subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL, preexec_fn=lower), log

    def spin_for(seconds: float) -> None:
        executor.spin_once(timeout_sec=seconds)

    def dead() -> list[str]:
        everyone = procs + ([recorder] if recorder else [])
        return [name for name, p, _ in everyone if p.poll() is not None and p.returncode != 0]

    def recorder_missing() -> list[str]:
        """Topics the graph's nodes publish that the recorder has not subscribed to yet."""
        names = {n for _, n in NODES}
        missing = []
        for topic, _types in node.get_topic_names_and_types():
            pubs = {i.node_name for i in node.get_publishers_info_by_topic(topic)}
            if pubs & names and RECORDER[1] not in {i.node_name for i in node.get_subscriptions_info_by_topic(topic)}:
                missing.append(topic)
        return missing

    try:
        if emulate:
            log = (ldir / f'{rc.label}-controller_emulator.log').open('wb')
            cmd = [str(executable('rlt_actuator_sim', 'controller_emulator')), '--port',
                   str(act_params['controller_port']), '--params-file', str(pfile), *emulator_args]
            emulator = ('controller_emulator', subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                                                stdin=subprocess.DEVNULL), log)
        if record:
            recorder = start(*RECORDER)
            deadline = time.monotonic() + 30.0
            while mon.states.get(RECORDER[1], (0, ''))[0] < TestStatus.STATE_READY:
                spin_for(0.02)
                if dead() or time.monotonic() > deadline:
                    raise RltError(f'recorder_node did not start (see {ldir / (rc.label + "-recorder_node.log")})')
        for pkg, name in NODES:
            procs.append(start(pkg, name))
        # Arm the actuator: configure, then activate (lifecycle); it refuses if the hardware is not at rest.
        from lifecycle_msgs.msg import Transition
        for tr in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
            if dead():
                break
            try:
                _transition(node, executor, 'actuator_node', tr, 60.0)
            except RltError as exc:
                spin_for(0.5)
                if not dead():
                    why = mon.states.get('actuator_node', (0, ''))[1]  # its one-line refusal, e.g. not at rest
                    raise RltError(f'{exc}: {why}' if why else str(exc)) from None

        # Start once every node is up and the monitor has matched each publisher.
        deadline = time.monotonic() + 60.0
        while True:
            spin_for(0.02)
            ready = all(mon.states.get(n, (0, ''))[0] >= TestStatus.STATE_READY for _, n in NODES)
            matched = all(s.get_publisher_count() > 0 for s in subs[:2]) and start_client.service_is_ready()
            if ready and matched and not (record and recorder_missing()):
                break
            if dead():
                break
            if time.monotonic() > deadline:
                raise RltError('the nodes did not come up within 60 s (see ' + str(ldir) + ')')
        if not dead():
            fut = start_client.call_async(Trigger.Request())
            executor.spin_until_future_complete(fut, timeout_sec=10.0)
            if not fut.done() or not fut.result().success:
                raise RltError('numerical_node did not accept the start request')
        t_run0 = time.perf_counter()
        t_print = time.monotonic()
        every = 10.0 if rc.clock == 'realtime' else 2.0
        t_all_ended: float | None = None
        while any(p.poll() is None for _, p, _ in procs):
            spin_for(0.05)
            ended = all(mon.states.get(n, (0, ''))[0] >= TestStatus.STATE_FINISHED for _, n in NODES)
            if ended and t_all_ended is None:
                t_all_ended = time.monotonic()
            if t_all_ended is not None and time.monotonic() - t_all_ended > 10.0:
                break  # every node reported its end; the finally clause stops a process that hangs on exit
            if timeout is not None and time.perf_counter() - t_wall0 > timeout:
                raise RltError(f'run exceeded its {timeout:.0f} s time limit at step {mon.last_step}/{total}')
            if dead():
                time.sleep(0.2)
                spin_for(0.05)
                # Say so in the record: the other nodes stop the test on it, and the bag states why.
                codes = {name: p.returncode for name, p, _ in procs if p.poll() is not None and p.returncode != 0}
                reporter.publish(TestStatus.STATE_ABORTED, step=mon.last_step, total_steps=total, message='; '.join(
                    f'{name} exited with code {code}' for name, code in codes.items()))
                reporter.wait_acked(2.0)
                spin_for(0.5)
                break
            if show_progress and time.monotonic() - t_print >= every:
                period = rc.restart['cycle_period'] if rc.method == 'rlt' and rc.clock == 'realtime' else 0.0
                print(progress_line(rc.label, mon.last_step, total, time.perf_counter() - t_run0, mon.timing, period),
                      file=sys.stderr, flush=True)
                t_print = time.monotonic()
        # Drain what is still in flight to the monitor.
        t_end = time.monotonic() + 2.0
        while mon.last_step < total and time.monotonic() < t_end and not any(
                s == TestStatus.STATE_ABORTED for s, _ in mon.states.values()):
            spin_for(0.05)
        spin_for(0.05)
        run_wall = time.perf_counter() - t_run0
    except KeyboardInterrupt:
        hist.info['interrupted'] = True
        raise
    finally:
        for _, p, _ in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for _, p, log in procs:
            _stop(p, 10.0)
            log.close()
        if recorder is not None:
            # It stops by itself once every node has announced its publications (each does so before it
            # exits); a node that crashed never does, so after a short grace the recorder is told to stop.
            try:
                recorder[1].wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                pass
            _stop(recorder[1], 60.0)
            recorder[2].close()
        if emulator is not None:
            _stop(emulator[1], 10.0)
            emulator[2].close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)

    aborted = [(src, msg) for src, (st, msg) in mon.states.items() if st == TestStatus.STATE_ABORTED]
    failed = [(name, p.returncode) for name, p, _ in procs if p.returncode != 0]
    reason = ''
    if aborted:
        src, msg = aborted[0]
        reason = f'{src}: {msg}'
    elif failed:
        name, code = failed[0]
        tail = (ldir / f'{rc.label}-{name}.log').read_text(errors='replace').strip().splitlines()[-1:] or ['']
        reason = f'{name} exited with code {code}: {tail[0]}'
    elif mon.last_step < total:
        reason = f'test stopped at step {mon.last_step}/{total}'
    if record:
        from rlt_analysis.bag import read_metadata, recording_account
        info = read_metadata(bag)
        acc = None if info is None else recording_account(info.get('custom_data') or {})
        hist.info['bag'] = str(bag)
        hist.info['recording'] = None if acc is None else {
            k: acc[k] for k in ('lossless', 'lost_messages', 'messages', 'nodes_announced', 'stopped_by')}
        if acc is not None:
            from rlt_recorder.recording import summary_line
            hist.info['recording']['summary'] = summary_line(acc)
    hist.info.update({'aborted': bool(reason), 'reason': reason, 'mode': 'graph', 'domain_id': domain,
                      'wall_time_s': time.perf_counter() - t_wall0, 'run_wall_time_s': run_wall,
                      'exit_codes': {name: p.returncode for name, p, _ in procs}})
    if emulator is not None:
        hist.info['controller_emulator'] = {'exit_code': emulator[1].returncode, 'port': act_params['controller_port']}
    return hist
