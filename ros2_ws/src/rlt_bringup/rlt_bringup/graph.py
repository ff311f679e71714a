"""Multi-process runner: starts the three node executables as separate processes over DDS, monitors the
test from an in-process node (progress, outcome, per-step histories), and stops everything under control.

A recorder process (``rlt_recorder/recorder_node``) starts with the nodes and records every topic to a rosbag2
bag. With ``hardware: udp`` and ``emulate_controller``, the controller emulator
(``rlt_actuator_sim/controller_emulator``) starts before the nodes, on a free loopback port. The actuator
node is a lifecycle node: it is configured and activated (armed) through its lifecycle services once it
is up, and nothing moves before. The numerical node is started with ``wait_for_start: true`` and released
through its start service only once the monitor's subscriptions have matched every publisher and the
recorder has subscribed to every topic the nodes publish, so no message of the test is missed by either.

Stopping (see :mod:`rlt_common.stopping`): every process is started with the stop signals blocked until it has
installed its own handlers, and stops when ``rlt`` dies. On ``rlt``'s first stop signal, on the death of a
process, or when a node aborts, the monitor says ABORTED (the nodes return the specimen to rest), waits for
the nodes to end their controlled stops (a process that outlives :func:`stop_bound` gets its own SIGINT, then
SIGKILL), then tells the recorder the graph has ended (it closes the bag last); a third signal makes every
process exit at once (SIGUSR1).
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

from rlt_analysis.history import StepHistory
from rlt_bringup.case import RunConfig
from rlt_bringup.gate import ARM_GRACE, actuator_recorded, recorder_missing, transition
from rlt_bringup.isolation import new_session
from rlt_common.errors import ConfigError, RltError
from rlt_common.stopping import (
    EXIT_NOW_SIGNAL,
    FOLLOWED,
    GRAPH_ENDED_SIGNAL,
    NICE_ENV,
    SUPERVISOR_ENV,
    StopSignals,
    stop_signals_blocked,
)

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


def dds_environment(role: str = 'supervisor') -> dict[str, str]:
    """The DDS settings of a run's processes, unless the environment names a Fast DDS profiles file of its own
    (``FASTRTPS_DEFAULT_PROFILES_FILE``).

    Args:
        role: ``node`` for the node processes: ``share/rlt_bringup/config/fastdds_nodes.xml`` with ROS 2's
            LOCALHOST range (shared memory and loopback UDP; a 50-ms writer heartbeat); ``supervisor`` for
            ``rlt``'s own participants (the monitor, ``rlt stop``, test probes): ``fastdds.xml``, loopback UDP
            only, so that a killed ``rlt`` leaves nothing in ``/dev/shm`` (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``
            makes rmw_fastrtps leave the transports to that file, which keeps discovery on loopback).
    """
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    try:
        config = Path(get_package_share_directory('rlt_bringup')) / 'config'
    except PackageNotFoundError:
        return {}
    given = os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', '')
    if given and Path(given).parent != config:
        return {}  # the user's own profiles: theirs to keep
    name, scope = ('fastdds_nodes.xml', 'LOCALHOST') if role == 'node' else ('fastdds.xml', 'SUBNET')
    if not (config / name).is_file():
        return {}
    return {'FASTRTPS_DEFAULT_PROFILES_FILE': str(config / name), 'ROS_AUTOMATIC_DISCOVERY_RANGE': scope}


def free_udp_port() -> int:
    """A UDP port free on the loopback interface now."""
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


def explicit_domain() -> int | None:
    """The ``ROS_DOMAIN_ID`` of the environment when it names one (``None``: ``rlt`` picks a free one).

    Raises:
        ConfigError: If it is set to something that is not a domain number.
    """
    env = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if not env:
        return None
    if not env.isdigit() or not 0 <= int(env) <= 232:
        raise ConfigError('ROS_DOMAIN_ID', env, 'expected a ROS domain number 0..232')
    return int(env)


@dataclass
class _Monitor:
    states: dict[str, tuple[int, str]] = field(default_factory=dict)
    aborts: list[tuple[str, str]] = field(default_factory=list)  # (source, message) in the order they came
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


class ShmJanitor:
    """The files in ``/dev/shm`` a run's processes use (Fast DDS' shared-memory segments, ports and their
    locks), and the removal of those a killed process left behind.

    The files of each process are noted while it runs (``/proc/<pid>/maps`` and its open files), at most
    once a second; at the end the noted files that no live process on the host maps or holds open are
    removed. A file another run shares (a port) stays while that run uses it.
    """

    def __init__(self, every: float = 1.0) -> None:
        self.seen: set[str] = set()
        self._every = every
        self._last = -math.inf

    @staticmethod
    def files_of(pid: int | str) -> set[str]:
        """``/dev/shm`` files process ``pid`` maps or holds open."""
        out: set[str] = set()
        try:
            for line in Path(f'/proc/{pid}/maps').read_text().splitlines():
                at = line.find(' /dev/shm/')
                if at >= 0:
                    out.add(line[at + 1:].removesuffix(' (deleted)'))
        except OSError:
            return out
        try:
            for fd in Path(f'/proc/{pid}/fd').iterdir():
                try:
                    target = os.readlink(fd)
                except OSError:
                    continue
                if target.startswith('/dev/shm/'):
                    out.add(target)
        except OSError:
            pass
        return out

    def note(self, pids: list[int]) -> None:
        now = time.monotonic()
        if now - self._last < self._every:
            return
        self._last = now
        for pid in pids:
            self.seen |= self.files_of(pid)

    @staticmethod
    def companions(path: str) -> set[str]:
        """A Fast DDS file and the ones that go with it: ``<name>``, ``<name>_el`` (its lock) and
        ``sem.<name>_mutex`` (the named mutex of a port), which are not always mapped when noted."""
        d, name = os.path.split(path)
        base = name.removeprefix('sem.').removesuffix('_mutex').removesuffix('_el')
        return {os.path.join(d, base), os.path.join(d, f'{base}_el'), os.path.join(d, f'sem.{base}_mutex')}

    def clean(self) -> list[str]:
        """Remove the noted files (and their companions) no live process uses; returns them."""
        left = {f for seen in self.seen for f in self.companions(seen) if os.path.exists(f)}
        if not left:
            return []
        for proc in Path('/proc').iterdir():
            if proc.name.isdigit():
                left -= self.files_of(proc.name)
        removed = []
        for f in sorted(left):
            try:
                os.unlink(f)
                removed.append(f)
            except OSError:
                pass
        return removed


@dataclass
class _Proc:
    """A process of the run: its name, handle and log file."""

    name: str
    proc: subprocess.Popen
    log: IO[bytes]
    signalled: float | None = None  # when rlt sent it its own stop signal

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    def signal(self, sig: int) -> None:
        if self.alive:
            try:
                self.proc.send_signal(sig)
            except ProcessLookupError:
                pass

    def wait(self, timeout: float) -> bool:
        try:
            self.proc.wait(timeout=max(0.0, timeout))
            return True
        except subprocess.TimeoutExpired:
            return False


def root_cause(aborts: list[tuple[str, str]]) -> tuple[str, str]:
    """The abort that stopped the test, of ``(source, message)`` in the order they came: the first that is
    not another's consequence (a node that followed the restart node's stop, or says ``<node> aborted:``)."""
    names = {s for s, _ in aborts} | {n for _, n in NODES} | {RECORDER[1], 'rlt_monitor'}
    for a in aborts:
        src, msg = a
        if msg.startswith(FOLLOWED) or any(msg.startswith(f'{n} aborted') for n in names - {src}):
            continue
        return a
    return aborts[0]


def _cause_first(aborts: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """``aborts`` with :func:`root_cause` first, the others in the order they came."""
    if not aborts:
        return []
    root = root_cause(aborts)
    i = aborts.index(root)
    return [root] + aborts[:i] + aborts[i + 1:]


def stop_bound(rc: RunConfig) -> float:
    """How long the graph may take to stop under control after it is told to (s): the actuator's return to
    rest from anywhere in its stroke within the abort bounds, a lost peer's heartbeat timeout, and margins for
    start-up and the announcements."""
    a = rc.actuator
    ramp = (a['velocity_limit'] / a['abort_acceleration'] + 2.0 * a['stroke_limit'] / a['abort_velocity']
            + 2.0 * a['abort_velocity'] / a['abort_acceleration'])
    return ramp + max(a['heartbeat_timeout'], rc.restart['heartbeat_timeout']) + 20.0


def run_graph(rc: RunConfig, out_dir: Path, *, show_progress: bool = True, timeout: float | None = None,
              log_level: str = 'warn', record: bool = True, storage: str = 'mcap',
              emulate_controller: bool = True, emulator_args: tuple[str, ...] = (), domain: int | None = None,
              session: int | None = None, signals: StopSignals | None = None) -> StepHistory:
    """Run one method of a case through the three-process graph.

    Args:
        rc: Validated run configuration.
        out_dir: Results folder; parameters go to ``params/``, node logs to ``logs/``.
        show_progress: Print ``step i/N, cycles/s, ETA`` to stderr every 2 s.
        timeout: Wall-clock limit (s) for the whole run; ``None`` for none. Past it the test is stopped
            under control, as by a signal.
        log_level: ROS log level of the nodes.
        record: Record every topic to ``out_dir/bags/<method>`` (a rosbag2 bag; it must not exist).
        storage: ``mcap`` or ``sqlite3``.
        emulate_controller: With ``hardware: udp``, start the controller emulator on a free loopback port
            (``False``: the actuator node talks to the controller its parameters name).
        emulator_args: Extra arguments of the emulator (fault injection: ``--drop 0.05`` ...).
        domain: The ROS domain, held by the caller for the run (``None``: claim one here, see
            :mod:`rlt_bringup.isolation`).
        session: The run's session id (``None``: draw one).
        signals: The stop signals received by this process (``rlt`` installs them): the first stops the
            test under control, a third makes every process exit at once.

    Returns:
        The per-step history, with ``info`` holding the outcome (``aborted``, ``reason``, ``interrupted``)
        and timings.
    """
    claim = None
    if domain is None:
        from rlt_bringup.isolation import claim_domain
        claim = claim_domain(explicit_domain(), {'command': 'run', 'case': rc.case_name, 'runs': rc.label,
                                                 'pid': os.getpid(), 'out': str(out_dir), 'started': time.time()})
        domain = claim.domain
    try:
        return _run_graph(rc, out_dir, show_progress, timeout, log_level, record, storage, emulate_controller,
                          emulator_args, domain, session or new_session(), signals or StopSignals(prog='rlt'))
    finally:
        if claim is not None:
            claim.release()


def _run_graph(rc: RunConfig, out_dir: Path, show_progress: bool, timeout: float | None, log_level: str,
               record: bool, storage: str, emulate_controller: bool, emulator_args: tuple[str, ...], domain: int,
               session: int, signals: StopSignals) -> StepHistory:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.experimental import EventsExecutor
    from std_srvs.srv import Trigger

    from rlt_common import qos, topics
    from rlt_common.convert import from_time
    from rlt_common.ros import SessionFence, StatusReporter
    from rlt_msgs.msg import LoadingTarget, RestoringForce, TestStatus

    t_wall0 = time.perf_counter()
    gm = rc.ground_motion()
    total = len(gm.acceleration)
    hist = StepHistory.empty(rc.label, total, rc.numerical['dt'])
    mon = _Monitor()

    params = rc.ros_parameters()
    params['numerical_node']['ros__parameters']['wait_for_start'] = True
    for _, n in NODES:
        params[n]['ros__parameters']['session'] = session
        params[n]['ros__parameters']['recorded'] = record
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
            'bag_path': str(bag), 'storage': storage, 'run_config_file': str(cfg), 'session': session,
            'stop_after_nodes': ','.join(n for _, n in NODES), 'stop_timeout': stop_bound(rc) + 30.0}}
    pfile = pdir / f'{rc.label}.yaml'
    pfile.write_text(yaml.safe_dump(params, sort_keys=False))

    if show_progress:
        print(f'rlt: {rc.label}: ROS domain {domain}, session {session:#018x} (operator stop: rlt stop)',
              file=sys.stderr, flush=True)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1')
    env[SUPERVISOR_ENV] = str(os.getpid())
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.update(dds_environment('node'))
    env.pop(NICE_ENV, None)
    os.environ.update(dds_environment('supervisor'))  # the monitor's participant (read when it is created)
    janitor = ShmJanitor()

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('rlt_monitor', context=ctx)
    executor = EventsExecutor(context=ctx)
    executor.add_node(node)
    fence = SessionFence(node, session)  # the monitor sees this run's messages only

    def on_target(msg: LoadingTarget) -> None:
        hist.target[msg.step] = msg.displacement
        mon.targets = max(mon.targets, msg.step)

    def on_force(msg: RestoringForce) -> None:
        hist.record(msg.step, msg.force, msg.displacement, msg.velocity, msg.attempts, msg.repeatability_error,
                    msg.flagged, from_time(msg.header.stamp))
        mon.last_step = max(mon.last_step, msg.step)

    def on_status(msg: TestStatus) -> None:
        if msg.state == TestStatus.STATE_ABORTED and mon.states.get(msg.source, (0,))[0] != msg.state:
            mon.aborts.append((msg.source, msg.message))
        mon.states[msg.source] = (msg.state, msg.message)
        if msg.state == TestStatus.STATE_RUNNING and msg.source == 'restart_node':
            hist.info['test_time_s'] = msg.test_time

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for st in msg.status:
            mon.timing[st.name] = {kv.key: kv.value for kv in st.values}

    subs = [fence.subscription(LoadingTarget, topics.TARGET, on_target, qos.LOCKSTEP),
            fence.subscription(RestoringForce, topics.RESTORING_FORCE, on_force, qos.LOCKSTEP),
            fence.subscription(TestStatus, topics.STATUS, on_status, qos.STATUS),
            node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics, qos.DIAGNOSTICS)]
    start_client = node.create_client(Trigger, topics.START)
    reporter = StatusReporter(node, rc.method, rc.clock, session=session)

    procs: list[_Proc] = []
    recorder: _Proc | None = None
    emulator: _Proc | None = None

    def launch(name: str, cmd: list[str], extra_env: dict[str, str] | None = None) -> _Proc:
        log = (ldir / f'{rc.label}-{name}.log').open('wb')
        # Started with the stop signals blocked: a signal during the child's start-up is held until its
        # handlers are installed (rlt_common.stopping), never fatal mid-import.
        with stop_signals_blocked():
            proc = subprocess.Popen(cmd, env=dict(env, **(extra_env or {})), stdout=log, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL)
        return _Proc(name, proc, log)

    def start(pkg: str, name: str) -> _Proc:
        cmd = [str(executable(pkg, name)), '--ros-args', '--params-file', str(pfile), '--log-level', log_level]
        extra = {}
        if name == RECORDER[1]:
            cmd[-1] = 'info'  # its one-line loss account is logged at info level
            if RECORDER_NICE:
                extra[NICE_ENV] = str(RECORDER_NICE)
        return launch(name, cmd, extra)

    def spin_for(seconds: float) -> None:
        executor.spin_once(timeout_sec=seconds)

    everyone = lambda: procs + [p for p in (recorder, emulator) if p is not None]  # noqa: E731
    reported_dead: set[str] = set()
    stop_at: list[float] = []  # when the graph was told to stop
    urgent_sent = [False]
    why_stopped: list[str] = []

    def say_aborted(message: str) -> None:
        """Tell the graph to stop (the nodes return the specimen to rest), and say why in the record."""
        reporter.publish(TestStatus.STATE_ABORTED, step=mon.last_step, total_steps=total, message=message)
        reporter.wait_acked(1.0)
        if not stop_at:
            stop_at.append(time.monotonic())
        why_stopped.append(message)

    def watch() -> bool:
        """One look at signals and processes; True once the graph is stopping."""
        janitor.note([p.proc.pid for p in everyone() if p.alive])
        if signals.exit_now and not urgent_sent[0]:
            urgent_sent[0] = True
            for p in everyone():
                p.signal(EXIT_NOW_SIGNAL)
        if signals.requested and not why_stopped:
            say_aborted(f'rlt stopped by {signals.first}: the test is stopped with the specimen at rest')
        # A death is news when a process exits killed, or before its node said how it ended (a node that
        # reported ABORTED exits with code 1 or 130 as documented: no news).
        dead = [(p.name, p.proc.returncode) for p in everyone()
                if not p.alive and p.proc.returncode != 0 and p.name not in reported_dead
                and (p.proc.returncode < 0 or mon.states.get(p.name, (0,))[0] < TestStatus.STATE_FINISHED)]
        if dead:
            reported_dead.update(n for n, _ in dead)
            say_aborted('; '.join(f'{n} exited with code {c}' for n, c in dead))
        if mon.aborts and not stop_at:
            if released:
                stop_at.append(time.monotonic())  # a node stopped the test: the others follow it by themselves
            else:
                # Before the start the others may not have matched the one that refused (it may be gone, and its
                # latched status with it): the monitor, alive to the end, tells them.
                src, msg = mon.aborts[0]
                say_aborted(f'{src} aborted before the test started: {msg}')
        if not released and not stop_at:
            gone = [(p.name, p.proc.returncode) for p in procs if not p.alive]
            if gone:
                say_aborted('; '.join(f'{n} ended before the test started (exit code {c})' for n, c in gone))
        return bool(stop_at)

    def stragglers(bound: float) -> None:
        """Processes that outlive the controlled stop get their own stop signal, then SIGKILL."""
        now = time.monotonic()
        for p in procs:
            if not p.alive:
                continue
            if p.signalled is None and now - stop_at[0] > bound:
                p.signal(signal.SIGINT)  # its own controlled stop
                p.signalled = now
            elif p.signalled is not None and now - p.signalled > bound:
                p.proc.kill()

    bound = stop_bound(rc)
    released = False
    t_run0 = time.perf_counter()
    failure: RltError | None = None
    try:
        if emulate:
            cmd = [str(executable('rlt_actuator_sim', 'controller_emulator')), '--port',
                   str(act_params['controller_port']), '--params-file', str(pfile), *emulator_args]
            emulator = launch('controller_emulator', cmd)
        # The recorder and the nodes start together (their imports take most of a second each): nothing of the
        # test is lost meanwhile, since the test is released only once the recorder has subscribed to every
        # topic the nodes publish, and what they publish before (statuses) is transient-local.
        if record:
            recorder = start(*RECORDER)
        for pkg, name in NODES:
            procs.append(start(pkg, name))
        # The start gate (rlt_bringup.gate), stage 1: arm the actuator only once the recorder has subscribed to
        # its topics and ARM_GRACE has passed, so the bag holds the arming too.
        deadline = time.monotonic() + 60.0
        while record and not watch() and not actuator_recorded(node):
            spin_for(0.02)
            if time.monotonic() > deadline:
                raise RltError(f'the recorder did not subscribe to the actuator node within 60 s (see {ldir})')
        t_grace = time.monotonic() + (ARM_GRACE if record else 0.0)
        while time.monotonic() < t_grace and not watch():
            spin_for(0.02)
        # Arm the actuator: configure, then activate (lifecycle); it refuses if the hardware is not at rest.
        from lifecycle_msgs.msg import Transition
        for tr in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
            if watch():
                break
            try:
                transition(node, executor, 'actuator_node', tr, 60.0, lambda: watch())
            except RltError as exc:
                spin_for(0.5)
                if not watch():
                    why = mon.states.get('actuator_node', (0, ''))[1]  # its one-line refusal, e.g. not at rest
                    raise RltError(f'{exc}: {why}' if why else str(exc)) from None

        # Start once every node is up and the monitor has matched each publisher.
        deadline = time.monotonic() + 60.0
        while not watch():
            spin_for(0.02)
            ready = all(mon.states.get(n, (0, ''))[0] >= TestStatus.STATE_READY for _, n in NODES) and (
                not record or mon.states.get(RECORDER[1], (0, ''))[0] >= TestStatus.STATE_READY)
            matched = all(s.get_publisher_count() > 0 for s in subs[:2]) and start_client.service_is_ready()
            if ready and matched and not (record and recorder_missing(node)):
                break
            if time.monotonic() > deadline:
                raise RltError('the nodes did not come up within 60 s (see ' + str(ldir) + ')')
        if not watch():
            fut = start_client.call_async(Trigger.Request())
            t_end = time.monotonic() + 10.0
            while not fut.done() and time.monotonic() < t_end and not watch():
                spin_for(0.05)
            if not watch():
                if not fut.done() or not fut.result().success:
                    raise RltError('numerical_node did not accept the start request')
                released = True
        t_run0 = time.perf_counter()
    except RltError as exc:
        failure = exc
    try:
        if failure is not None:
            # Nothing was released: stop what was started (a node that is up says ABORTED; nothing moved).
            say_aborted(f'rlt could not start the test: {failure}')
        t_print = time.monotonic()
        every = 10.0 if rc.clock == 'realtime' else 2.0
        t_all_ended: float | None = None
        while any(p.alive for p in procs):
            spin_for(0.05)
            watch()
            ended = all(mon.states.get(n, (0, ''))[0] >= TestStatus.STATE_FINISHED for _, n in NODES)
            if ended and t_all_ended is None:
                t_all_ended = time.monotonic()
            if t_all_ended is not None and time.monotonic() - t_all_ended > 10.0 and not stop_at:
                stop_at.append(time.monotonic() - bound)  # every node reported its end; one hangs on exit
            if timeout is not None and time.perf_counter() - t_wall0 > timeout and not why_stopped:
                say_aborted(f'rlt: the run exceeded its {timeout:.0f} s time limit at step {mon.last_step}/{total}')
            if stop_at:
                stragglers(bound)
            if show_progress and released and not stop_at and time.monotonic() - t_print >= every:
                period = rc.restart['cycle_period'] if rc.method == 'rlt' and rc.clock == 'realtime' else 0.0
                print(progress_line(rc.label, mon.last_step, total, time.perf_counter() - t_run0, mon.timing, period),
                      file=sys.stderr, flush=True)
                t_print = time.monotonic()
        watch()  # the last node to exit may have died between two looks: its death is news too
        # Drain what is still in flight to the monitor.
        t_end = time.monotonic() + 2.0
        while mon.last_step < total and time.monotonic() < t_end and not mon.aborts:
            spin_for(0.05)
        spin_for(0.05)
        run_wall = time.perf_counter() - t_run0
    finally:
        for p in procs:  # reached only once every node has exited, unless something above raised
            if p.alive:
                p.signal(signal.SIGINT)
                if not p.wait(bound):
                    p.proc.kill()
                    p.proc.wait()
            p.log.close()
        if recorder is not None:
            # It stops by itself once every node has announced its counts; a node that crashed never does,
            # so the recorder is told that the graph has ended (it drains and closes the bag): at once when a
            # node was killed, else after a grace for the last announcements to arrive.
            killed = any(p.proc.returncode is not None and p.proc.returncode < 0 for p in procs)
            if not recorder.wait(0.0 if killed else 5.0):
                recorder.signal(GRAPH_ENDED_SIGNAL)
                if not recorder.wait(120.0):
                    recorder.signal(EXIT_NOW_SIGNAL)
                    if not recorder.wait(10.0):
                        recorder.proc.kill()
                        recorder.proc.wait()
            recorder.log.close()
        if emulator is not None:
            emulator.signal(signal.SIGTERM)  # the session has ended: it exits (or ends it at rest first)
            emulator.signal(signal.SIGCONT)  # a hung (stopped) emulator wakes to it
            if not emulator.wait(15.0):
                emulator.proc.kill()
                emulator.proc.wait()
            emulator.log.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        # What a killed process left in /dev/shm (a clean exit removes its own): not for the next run to meet.
        removed = janitor.clean()
        if removed:
            hist.info['shm_removed'] = removed

    if recorder is not None and recorder.proc.returncode not in (0, 130) and recorder.name not in reported_dead:
        mon.aborts.append((recorder.name, f'exited with code {recorder.proc.returncode}'))
    failed = [(p.name, p.proc.returncode) for p in procs if p.proc.returncode not in (0, 130)]
    reason = ''
    if failure is not None:
        reason = str(failure)
    elif mon.aborts:
        src, msg = root_cause(mon.aborts)
        reason = f'{src}: {msg}'
    elif failed:
        name, code = failed[0]
        tail = (ldir / f'{rc.label}-{name}.log').read_text(errors='replace').strip().splitlines()[-1:] or ['']
        reason = f'{name} exited with code {code}: {tail[0]}'
    elif mon.last_step < total:
        reason = f'test stopped at step {mon.last_step}/{total}'
    if record:
        from rlt_analysis.bag import read_metadata, recording_account
        try:
            info = read_metadata(bag)
        except RltError:
            info = None
        acc = None if info is None else recording_account(info.get('custom_data') or {})
        hist.info['bag'] = str(bag)
        hist.info['recording'] = None if acc is None else {
            k: acc.get(k) for k in ('lossless', 'lost_messages', 'messages', 'nodes_announced', 'stopped_by',
                                    'foreign_messages', 'dropped_by_nodes', 'write_error')}
        if acc is not None:
            from rlt_recorder.recording import summary_line
            hist.info['recording']['summary'] = summary_line(acc)
    hist.info.update({'aborted': bool(reason), 'reason': reason, 'mode': 'graph', 'domain_id': domain,
                      'session': f'{session:#018x}', 'interrupted': signals.first,
                      'wall_time_s': time.perf_counter() - t_wall0, 'run_wall_time_s': run_wall,
                      'exit_codes': {p.name: p.proc.returncode for p in procs},
                      'aborts': [f'{s}: {m}' for s, m in _cause_first(mon.aborts)],
                      'final_status': {n: m for n, (_state, m) in mon.states.items()}})
    if emulator is not None:
        hist.info['controller_emulator'] = {'exit_code': emulator.proc.returncode,
                                            'port': act_params['controller_port']}
    refused = [p.name for p in procs if p.proc.returncode == 2]
    if failure is None and not released and refused and mon.aborts:
        # A node refused to start (the controller does not answer, a bad file...): a one-line error. A stop
        # signal before the start is no refusal: that run ends as interrupted.
        src, msg = next(((s, m) for s, m in mon.aborts if s in refused), mon.aborts[0])
        failure = RltError(f'{src}: {msg}')
    if failure is not None and not released:
        raise failure  # nothing was released: a one-line error, as before the graph existed
    return hist
