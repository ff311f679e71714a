"""The supervisor of one run of the graph (:class:`Supervisor`): the steps :func:`rlt_bringup.graph.run_graph`
takes, each a method with a name, and the one look at signals and processes they all make (:meth:`Supervisor.look`).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rlt_analysis.history import StepHistory
from rlt_bringup.case import RunConfig
from rlt_bringup.dashboard_run import DashboardSpec, end_dashboard, start_dashboard
from rlt_bringup.dds import explicit_domain, node_environment
from rlt_bringup.gate import actuator_recorded, arm, ready_to_release
from rlt_bringup.isolation import DomainClaim, claim_domain, new_session
from rlt_bringup.launch_plan import GraphPlan, emulated_controller, graph_plan, run_key_file, stop_bound
from rlt_bringup.monitor import Monitor, cause_first, progress_line, recording_summary, root_cause
from rlt_bringup.processes import Launcher, Proc, ShmJanitor, end_emulator, end_nodes, end_recorder, stragglers
from rlt_bringup.remote import remote_pending, wait_remote
from rlt_bringup.topology import ACTUATOR, EMULATOR, RECORDER_NAME
from rlt_common.errors import RltError
from rlt_common.modes import ClockMode, Method
from rlt_common.stopping import EXIT_NOW_SIGNAL, StopSignals

#: How long each stage of the start may take (s): the recorder's subscriptions, each lifecycle transition,
#: every node up; and the numerical node's answer to the start request.
START_TIMEOUT = 60.0
RELEASE_TIMEOUT = 10.0
#: Every node has said how it ended, but one has not exited this long after (s): it is a straggler.
EXIT_AFTER_END = 10.0
#: Longest wait for the last restoring forces in flight to the monitor once the nodes have exited (s).
DRAIN = 2.0


@dataclass(frozen=True)
class RunOptions:
    """How :func:`run_graph` runs the graph (see there)."""

    show_progress: bool = True
    timeout: float | None = None
    log_level: str = 'warn'
    record: bool = True
    storage: str = 'mcap'
    emulate_controller: bool = True
    emulator_args: tuple[str, ...] = ()
    eta: Callable[[int, float], float] | None = None  # the plan's ETA (step, elapsed s) -> s left
    resume: dict[str, Any] | None = None  # rlt resume: the run configuration's resume section (segment, point file)
    remote: tuple[str, ...] = ()  # nodes started on other hosts (rlt node): waited for, checked, not started here
    key_file: Path | None = None  # the run key (None: a new one in params/); a multi-host run's is the operator's
    dashboard: DashboardSpec | None = None  # rlt run --dashboard: where the run's dashboard serves


class Supervisor:
    """One run of one method of a case through the graph, in named steps (:meth:`run`).

    Args:
        rc: Validated run configuration.
        out_dir: Results folder; parameters go to ``params/``, node logs to ``logs/``, the bag to ``bags/``.
        options: How to run it.
        domain, session: The ROS domain, held by the caller, and the session id (``None``: claim one, draw one).
        signals: The stop signals received by this process.
    """

    def __init__(self, rc: RunConfig, out_dir: Path, options: RunOptions, domain: int | None = None,
                 session: int | None = None, signals: StopSignals | None = None) -> None:
        self.rc = rc
        self.out_dir, self.opt, self.domain = out_dir, options, domain
        self.session = session or new_session()
        self.signals = signals or StopSignals(prog='rlt')
        self._claim: DomainClaim | None = None
        self.bound = stop_bound(rc)
        # a remote node silent this long has gone (its host or link is down): the watch stops waiting for it
        self.silence = max(rc.actuator['heartbeat_timeout'], rc.restart['heartbeat_timeout']) + 2.0
        self.tag = f'{rc.label}.{options.resume["segment"]}' if options.resume else rc.label
        self.bag = out_dir / 'bags' / self.tag
        self.log_dir = out_dir / 'logs'
        self.procs: list[Proc] = []  # the nodes
        self.recorder: Proc | None = None
        self.emulator: Proc | None = None
        self.dashboard: Proc | None = None
        self.janitor = ShmJanitor()
        self.released = False
        self.stop_at: float | None = None  # when the graph was told to stop
        self.why_stopped: list[str] = []
        self.reported_dead: set[str] = set()
        self.exit_faults: dict[str, int | None] = {}  # a node that ended FINISHED, then did not exit cleanly
        self.urgent_sent = False
        self.failure: RltError | None = None
        self.run_wall = 0.0

    t_wall0: float  # these are set by the steps of run(), in order
    t_run0: float
    total: int
    hist: StepHistory
    plan: GraphPlan
    monitor: Monitor

    def run(self) -> StepHistory:
        """Claim isolation, write the parameters, start the processes, pass the start gate (recorder, arming,
        release), watch the test, stop what is left, and collect the outcome.

        Raises:
            RltError: When nothing was released (a one-line error: a node refused, the gate timed out...).
        """
        self.claim_isolation()
        try:
            self.t_wall0 = time.perf_counter()
            self.t_run0 = self.t_wall0
            self.total = len(self.rc.ground_motion().acceleration)
            self.hist = StepHistory.empty(self.rc.label, self.total, self.rc.numerical['dt'])
            self.plan = self.write_params()
            try:
                try:
                    self.start_processes()
                    self.wait_remote()
                    self.wait_recorder()
                    self.arm()
                    self.wait_ready()
                    self.release()
                except RltError as exc:
                    self.failure = exc
                self.watch()
            finally:
                self.stop()
            return self.outcome()
        finally:
            self.release_isolation()

    # --- the steps, in order ---------------------------------------------------------------------------------

    def claim_isolation(self) -> None:
        """Claim a ROS domain no live graph on the host uses, unless the caller holds one."""
        if self.domain is not None:
            return
        claim = claim_domain(explicit_domain(), {'command': 'run', 'case': self.rc.case_name, 'runs': self.rc.label,
                                                 'pid': os.getpid(), 'out': str(self.out_dir), 'started': time.time()})
        self._claim, self.domain = claim, claim.domain

    def release_isolation(self) -> None:
        """Release the domain :meth:`claim_isolation` claimed."""
        claim, self._claim = self._claim, None
        if claim is not None:
            claim.release()

    def write_params(self) -> GraphPlan:
        """Write the parameter file and run configuration: the graph's plan (the same as ``ros2 launch``'s).

        Raises:
            RltError: If the bag exists already.
        """
        rc, pdir = self.rc, self.out_dir / 'params'
        pdir.mkdir(parents=True, exist_ok=True)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        if self.opt.record:
            if self.bag.exists():
                raise RltError(f'{self.bag}: exists already; a bag is never overwritten')
            self.bag.parent.mkdir(parents=True, exist_ok=True)
        self.key_file = self.opt.key_file or run_key_file(pdir / f'{self.tag}.key')
        emulate = self.opt.emulate_controller and ACTUATOR.name not in self.opt.remote
        actuator = emulated_controller(rc, self.key_file) if emulate else {}
        plan = graph_plan(rc, bag=self.bag, params_file=pdir / f'{self.tag}.yaml', key_file=self.key_file,
                          run_config_file=pdir / f'{self.tag}.run_config.json', record=self.opt.record,
                          storage=self.opt.storage, session=self.session, actuator=actuator,
                          emulator=emulate, emulator_args=self.opt.emulator_args,
                          resume=self.opt.resume)
        if self.opt.show_progress:
            print(f'rlt: {rc.label}: ROS domain {self.domain}, session {self.session:#018x} (operator stop: rlt stop)',
                  file=sys.stderr, flush=True)
        return plan

    def start_processes(self) -> None:
        """Start the emulator, the recorder and the nodes, in the plan's order, the dashboard, then the monitor.

        They start together (imports take most of a second each): nothing is lost, since the test is released
        only once the recorder has subscribed to every topic, and statuses are transient-local. The monitor reads
        the nodes' statuses from that latched history (made first, it held theirs back by 0.1-0.8 s).
        """
        assert self.domain is not None  # claimed by the first step
        remote = self.opt.remote
        launcher = Launcher(node_environment(self.domain, hosts=bool(remote)), self.log_dir, self.tag,
                            self.opt.log_level)
        try:
            for p in (p for p in self.plan.processes if p.name not in remote):
                started = launcher.start(p, self.plan.params_file)
                if p.name == EMULATOR.name:
                    self.emulator = started
                elif p.name == RECORDER_NAME:
                    self.recorder = started
                else:
                    self.procs.append(started)
            if self.opt.dashboard is not None:
                self.dashboard = start_dashboard(self.opt.dashboard, launcher, self.tag, self.rc.label, self.session,
                                                 self.key_file)
        finally:
            self.monitor = Monitor(self.rc.method, self.rc.clock, self.domain, self.session, self.hist,
                                   self.key_file, 'hosts' if remote else 'supervisor')

    def wait_remote(self) -> None:
        """The nodes of other hosts are in the run's session with its configuration (:mod:`rlt_bringup.remote`)."""
        key = self.monitor.key  # every run has its key (write_params)
        if self.opt.remote and key is not None and not self.look():
            self.hist.info['remote'] = wait_remote(self.monitor, self.opt.remote, self.plan.parameters,
                                                   key.fingerprint, self.look)

    def wait_recorder(self) -> None:
        """Gate stage 1: the recorder has subscribed to the actuator's topics and has its status in the bag, so
        the bag holds the arming too (:func:`rlt_bringup.gate.actuator_recorded`)."""
        deadline = time.monotonic() + START_TIMEOUT
        while (self.opt.record and not self.look()
               and not actuator_recorded(self.monitor.node, self.monitor.recorded_nodes)):
            self.monitor.spin(0.02)
            if time.monotonic() > deadline:
                raise RltError(f'the recorder did not record the actuator node within 60 s (see {self.log_dir})')

    def arm(self) -> None:
        """Arm the actuator (configure, then activate); it refuses if the hardware is not at rest."""
        if self.look():
            return
        try:
            arm(self.monitor.node, self.monitor.executor, START_TIMEOUT, self.look)
        except RltError as exc:
            self.monitor.spin(0.5)
            if not self.look():
                why = self.monitor.states.get(ACTUATOR.name, (0, ''))[1]  # its one-line refusal, e.g. not at rest
                raise RltError(f'{exc}: {why}' if why else str(exc)) from None

    def wait_ready(self) -> None:
        """Gate stage 2: every node READY, the monitor matched to each publisher, every topic recorded."""
        m = self.monitor
        deadline = time.monotonic() + START_TIMEOUT
        while not self.look():
            m.spin(0.02)
            if m.matched() and ready_to_release(m.node, m.state_codes(), m.start_client, self.opt.record):
                break
            if time.monotonic() > deadline:
                raise RltError('the nodes did not come up within 60 s (see ' + str(self.log_dir) + ')')

    def release(self) -> None:
        """Ask the numerical node to start the test."""
        if not self.look():
            accepted = self.monitor.request_start(RELEASE_TIMEOUT, self.look)
            if accepted is not None:
                if not accepted:
                    raise RltError('numerical_node did not accept the start request')
                self.released = True
        self.t_run0 = time.perf_counter()

    def watch(self) -> None:
        """Follow the test until every node has exited: progress, time limit, stragglers; then drain."""
        rc, m = self.rc, self.monitor
        if self.failure is not None:
            # Nothing was released: stop what was started (a node that is up says ABORTED; nothing moved).
            self.say_aborted(f'rlt could not start the test: {self.failure}')
        t_print = time.monotonic()
        every = 10.0 if rc.clock == ClockMode.REALTIME else 2.0
        period = rc.restart['cycle_period'] if rc.method == Method.RLT and rc.clock == ClockMode.REALTIME else 0.0
        t_all_ended: float | None = None
        while any(p.alive for p in self.procs) or remote_pending(m, self.opt.remote, self.silence):
            m.spin(0.05)
            self.look()
            if t_all_ended is None and m.all_finished():
                t_all_ended = time.monotonic()
            if t_all_ended is not None and time.monotonic() - t_all_ended > EXIT_AFTER_END and self.stop_at is None:
                self.stop_at = time.monotonic() - self.bound  # every node reported its end; one hangs on exit
            if self.opt.timeout is not None and time.perf_counter() - self.t_wall0 > self.opt.timeout \
                    and not self.why_stopped:
                self.say_aborted(f'rlt: the run exceeded its {self.opt.timeout:.0f} s time limit at step '
                                 f'{m.last_step}/{self.total}')
            if self.stop_at is not None:
                stragglers(self.procs, self.stop_at, self.bound)
            if self.opt.show_progress and self.released and self.stop_at is None \
                    and time.monotonic() - t_print >= every:
                print(progress_line(rc.label, m.last_step, self.total, time.perf_counter() - self.t_run0, m.timing,
                                    period, self.opt.eta), file=sys.stderr, flush=True)
                t_print = time.monotonic()
        self.look()  # the last node to exit may have died between two looks: its death is news too
        t_end = time.monotonic() + DRAIN  # what is still in flight to the monitor
        while m.last_step < self.total and time.monotonic() < t_end and not m.aborts:
            m.spin(0.05)
        m.spin(0.05)
        self.run_wall = time.perf_counter() - self.t_run0

    def stop(self) -> None:
        """End the nodes (exited, unless a step raised), recorder, emulator, dashboard, monitor; clean /dev/shm."""
        end_nodes(self.procs, self.bound)
        if self.recorder is not None:
            end_recorder(self.recorder, any(p.returncode is not None and p.returncode < 0 for p in self.procs))
        if self.emulator is not None:
            end_emulator(self.emulator)
        end_dashboard(self.dashboard)
        if getattr(self, 'monitor', None) is not None:
            self.monitor.close()
        # What a killed process left in /dev/shm (a clean exit removes its own): not for the next run to meet.
        removed = self.janitor.clean()
        if removed:
            self.hist.info['shm_removed'] = removed

    def outcome(self) -> StepHistory:
        """The history with the outcome in ``info``: aborted or not, why, exit codes, the bag's account.

        Raises:
            RltError: When nothing was released: a one-line error, as before the graph existed.
        """
        m, rec, hist, failure = self.monitor, self.recorder, self.hist, self.failure
        if rec is not None and rec.returncode not in (0, 130) and rec.name not in self.reported_dead:
            m.aborts.append((rec.name, f'exited with code {rec.returncode}'))
        bad = [(p.name, p.returncode) for p in self.procs if p.returncode not in (0, 130)]
        self.exit_faults.update((n, c) for n, c in bad if m.completed(n))  # e.g. its exit watchdog's code 1
        failed = [(n, c) for n, c in bad if n not in self.exit_faults]
        reason = ''
        if failure is not None:
            reason = str(failure)
        elif m.aborts:
            src, msg = root_cause(m.aborts)
            reason = f'{src}: {msg}'
        elif failed:
            name, code = failed[0]
            tail = (self.log_dir / f'{self.tag}-{name}.log').read_text(errors='replace').strip().splitlines()[-1:]
            reason = f'{name} exited with code {code}: {(tail or [""])[0]}'
        elif m.last_step < self.total:
            reason = f'test stopped at step {m.last_step}/{self.total}'
        if self.opt.record:
            hist.info['bag'] = str(self.bag)
            hist.info['recording'] = recording_summary(self.bag)
        hist.info.update({'aborted': bool(reason), 'reason': reason, 'mode': 'graph', 'domain_id': self.domain,
                          'session': f'{self.session:#018x}', 'interrupted': self.signals.first,
                          'wall_time_s': time.perf_counter() - self.t_wall0, 'run_wall_time_s': self.run_wall,
                          'exit_codes': {p.name: p.returncode for p in self.procs},
                          'exit_faults': {n: {'exit_code': c, 'log': str(self.log_dir / f'{self.tag}-{n}.log')}
                                          for n, c in self.exit_faults.items()},
                          'aborts': [f'{s}: {msg}' for s, msg in cause_first(m.aborts)],
                          'final_status': {n: msg for n, (_state, msg) in m.states.items()}})
        if self.emulator is not None:
            act = self.plan.parameters['actuator_node']['ros__parameters']
            hist.info['controller_emulator'] = {'exit_code': self.emulator.returncode, 'port': act['controller_port']}
        refused = [p.name for p in self.procs if p.returncode == 2]
        if failure is None and not self.released and refused and m.aborts:
            # A node refused to start (no controller, a bad file...): one line; a stop signal is no refusal.
            src, msg = next(((s, msg) for s, msg in m.aborts if s in refused), m.aborts[0])
            failure = RltError(f'{src}: {msg}')
        if failure is not None and not self.released:
            raise failure
        return hist

    # --- what the steps share --------------------------------------------------------------------------------

    def everyone(self) -> list[Proc]:
        """Every process of the run."""
        return self.procs + [p for p in (self.recorder, self.emulator) if p is not None]

    def say_aborted(self, message: str) -> None:
        """Tell the graph to stop (the nodes return the specimen to rest), and say why in the record."""
        self.monitor.say_aborted(message, self.total)
        if self.stop_at is None:
            self.stop_at = time.monotonic()
        self.why_stopped.append(message)

    def look(self) -> bool:
        """One look at signals and processes; True once the graph is stopping."""
        m, signals = self.monitor, self.signals
        self.janitor.note([p.proc.pid for p in self.everyone() if p.alive])
        if signals.exit_now and not self.urgent_sent:
            self.urgent_sent = True
            for p in self.everyone():
                p.signal(EXIT_NOW_SIGNAL)
        if signals.requested and not self.why_stopped:
            self.say_aborted(f'rlt stopped by {signals.first}: the test is stopped with the specimen at rest')
        # A death is news when killed, or before its node said how it ended (ABORTED exits 1 or 130: no news).
        dead = [(p.name, p.proc.returncode) for p in self.everyone()
                if not p.alive and p.proc.returncode != 0 and p.name not in self.reported_dead
                and (p.proc.returncode < 0 or not m.finished(p.name))]
        # Ended FINISHED, then hung on its exit and killed: what it published is final; a fault, not a stop.
        self.exit_faults.update((n, c) for n, c in dead if m.completed(n))
        self.reported_dead.update(self.exit_faults)
        dead = [(n, c) for n, c in dead if n not in self.exit_faults]
        if dead:
            self.reported_dead.update(n for n, _ in dead)
            self.say_aborted('; '.join(f'{n} exited with code {c}' for n, c in dead))
        if m.aborts and self.stop_at is None:
            if self.released:
                self.stop_at = time.monotonic()  # a node stopped the test: the others follow it by themselves
            else:
                # Before the start the others may not have matched the one that refused (it may be gone, and its
                # latched status with it): the monitor, alive to the end, tells them.
                src, msg = m.aborts[0]
                self.say_aborted(f'{src} aborted before the test started: {msg}')
        if not self.released and self.stop_at is None:
            gone = [(p.name, p.proc.returncode) for p in self.procs if not p.alive]
            if gone:
                self.say_aborted('; '.join(f'{n} ended before the test started (exit code {c})' for n, c in gone))
        return self.stop_at is not None

