"""``rlt``'s own node in a run's graph (``rlt_monitor``): it follows the test (statuses, targets, restoring
forces, the playback's ``/diagnostics``) into the per-step history, says ABORTED when ``rlt`` stops the test,
and asks the numerical node to start; and the lines and causes ``rlt`` prints from what it saw.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rlt_analysis.history import StepHistory
from rlt_bringup.dds import dds_environment
from rlt_bringup.topology import NODE_NAMES, RECORDER_NAME
from rlt_common.stopping import root_abort

#: The monitor's node name (it publishes ABORTED statuses under it).
MONITOR_NAME = 'rlt_monitor'


def _clock_text(seconds: float) -> str:
    if not math.isfinite(seconds):
        return '--:--:--'
    s = int(round(seconds))
    return f'{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}'


def progress_line(label: str, step: int, total: int, elapsed: float, timing: dict[str, dict[str, str]],
                  period: float = 0.0, eta: Callable[[int, float], float] | None = None) -> str:
    """``rlt: RUN step i/N (p %) elapsed h:mm:ss ETA h:mm:ss [real-time figures]``.

    With a fixed restart period ``period`` (s of test time, real time) the ETA is the cycles left times
    the period. Otherwise it extrapolates the average rate since the start: restart cycles grow longer with
    the step, so an early ETA is a lower bound. The real-time figures are the latest ``/diagnostics`` of
    the playback clock (underruns, lowest buffer level, p99 lateness). With ``eta(step, elapsed)`` (the run's
    lab-time plan, :meth:`rlt_bringup.plan.RunPlan.eta`) the ETA follows the plan instead.
    """
    rate = step / elapsed if elapsed > 0 else 0.0
    left = (total - step) * period if period > 0 else (total - step) / rate if rate > 0 else math.inf
    if eta is not None and step > 0:
        left = eta(step, elapsed)
    eta_s = left
    line = (f'rlt: {label} step {step}/{total} ({100.0 * step / max(total, 1):.1f} %)  elapsed {_clock_text(elapsed)}'
            f'  ETA {_clock_text(eta_s)}')
    play = timing.get('actuator_node: playback')
    if play:
        try:
            line += (f'  underruns {int(float(play["underruns"]))}  buffer min '
                     f'{float(play["buffer_level_min_samples"]):.0f} samples  playback p99 '
                     f'{1e3 * float(play["lateness_p99_s"]):.2f} ms')
        except (KeyError, ValueError):
            pass
    return line


def root_cause(aborts: list[tuple[str, str]]) -> tuple[str, str]:
    """The abort that stopped the test, of ``(source, message)`` in the order they came: the first that is
    not another's consequence (a node that followed the restart node's stop, or says ``<node> aborted:``)."""
    return root_abort(aborts, set(NODE_NAMES) | {RECORDER_NAME, MONITOR_NAME})


def cause_first(aborts: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """``aborts`` with :func:`root_cause` first, the others in the order they came."""
    if not aborts:
        return []
    root = root_cause(aborts)
    if root not in aborts:  # a signal to the whole graph: named by none of them alone
        return [root, *aborts]
    i = aborts.index(root)
    return [root] + aborts[:i] + aborts[i + 1:]


class Monitor:
    """The monitor node of one run, in a ROS context of its own in ``domain``, seeing ``session`` only.

    Its participant uses ``rlt``'s DDS settings (loopback UDP, no shared memory: a killed ``rlt`` leaves
    nothing in ``/dev/shm``; ``dds_role`` ``hosts``: a run across hosts'). Every restoring force goes into
    ``hist``; with ``key_file`` (the run key) only authentic ones.

    Attributes:
        states: The latest ``(state, message)`` of each source on the status topic.
        aborts: ``(source, message)`` of each ABORTED status, in the order they came.
        last_step: The highest step of a restoring force received.
        timing: The latest ``/diagnostics`` values by status name.
        config_hashes: The latest ``config_hash`` of each source's statuses.
        heard: When each source was last heard (a status or heartbeat; monotonic s).
        recorded_nodes: The nodes whose statuses the recorder says it has written (its progress reports).
        key: The run key read from ``key_file`` (``None``: nothing is checked).
    """

    def __init__(self, method: str, clock: str, domain: int, session: int, hist: StepHistory,
                 key_file: Path | None = None, dds_role: str = 'supervisor') -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.experimental import EventsExecutor

        from rlt_common import qos, topics
        from rlt_common.convert import from_time
        from rlt_common.graphauth import GraphKey
        from rlt_common.ros import CommandClient, SessionFence, StatusReporter
        from rlt_msgs.msg import Heartbeat, LoadingTarget, RecordProgress, RestoringForce, TestStatus

        self.states: dict[str, tuple[int, str]] = {}
        self.aborts: list[tuple[str, str]] = []
        self.last_step = 0
        self.targets = 0
        self.timing: dict[str, dict[str, str]] = {}
        self.config_hashes: dict[str, str] = {}  # the latest config_hash of each source's statuses
        self.heard: dict[str, float] = {}  # when each node was last heard (status or heartbeat; monotonic s)
        self.recorded_nodes: set[str] = set()  # the nodes whose statuses the recorder says are in the bag
        self._status = TestStatus
        os.environ.update(dds_environment(dds_role))  # read when the participant is created
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(MONITOR_NAME, context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.key = GraphKey.from_file(key_file) if key_file is not None else None
        fence = SessionFence(self.node, session, self.key)  # the monitor sees this run's authentic messages only

        def on_target(msg: LoadingTarget) -> None:
            hist.target[msg.step] = msg.displacement
            self.targets = max(self.targets, msg.step)

        def on_force(msg: RestoringForce) -> None:
            hist.record(msg.step, msg.force, msg.displacement, msg.velocity, msg.attempts, msg.repeatability_error,
                        msg.flagged, from_time(msg.header.stamp))
            self.last_step = max(self.last_step, msg.step)

        def on_status(msg: TestStatus) -> None:
            if msg.state == TestStatus.STATE_ABORTED and self.states.get(msg.source, (0,))[0] != msg.state:
                self.aborts.append((msg.source, msg.message))
            self.states[msg.source] = (msg.state, msg.message)
            self.config_hashes[msg.source] = msg.config_hash
            self.heard[msg.source] = time.monotonic()
            if msg.state == TestStatus.STATE_RUNNING and msg.source == 'restart_node':
                hist.info['test_time_s'] = msg.test_time

        def on_diagnostics(msg: DiagnosticArray) -> None:
            for st in msg.status:
                self.timing[st.name] = {kv.key: kv.value for kv in st.values}

        self._stream = [fence.subscription(LoadingTarget, topics.TARGET, on_target, qos.LOCKSTEP),
                        fence.subscription(RestoringForce, topics.RESTORING_FORCE, on_force, qos.LOCKSTEP)]
        def on_heartbeat(msg: Heartbeat) -> None:
            self.heard[msg.source] = time.monotonic()

        def on_progress(msg: RecordProgress) -> None:
            self.recorded_nodes.update(str(n) for n in msg.heard)

        self._others = [fence.subscription(TestStatus, topics.STATUS, on_status, qos.STATUS),
                        fence.subscription(RecordProgress, topics.RECORD_PROGRESS, on_progress, qos.PROGRESS),
                        fence.subscription(Heartbeat, topics.HEARTBEAT, on_heartbeat, qos.HEARTBEAT),
                        fence.subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics, qos.DIAGNOSTICS)]
        self.start_client = CommandClient(self.node, topics.START, self.key, session, MONITOR_NAME)
        self.reporter = StatusReporter(self.node, method, clock, session=session, key=self.key)

    def spin(self, seconds: float) -> None:
        """Handle what has arrived, waiting up to ``seconds`` for something."""
        self.executor.spin_once(timeout_sec=seconds)

    def state(self, source: str) -> int:
        """The latest ``TestStatus`` state of ``source`` (0, STARTING, before its first)."""
        return self.states.get(source, (0, ''))[0]

    def state_codes(self) -> dict[str, int]:
        """The latest state of every source."""
        return {s: st for s, (st, _m) in self.states.items()}

    def finished(self, source: str) -> bool:
        """``source`` has said how it ended (FINISHED or ABORTED)."""
        return self.state(source) >= self._status.STATE_FINISHED

    def completed(self, source: str) -> bool:
        """``source`` said its test ended FINISHED (not ABORTED): what it published is final."""
        return self.state(source) == self._status.STATE_FINISHED

    def all_finished(self) -> bool:
        """Every node has said how it ended."""
        return all(self.finished(n) for n in NODE_NAMES)

    def matched(self) -> bool:
        """The monitor's stream subscriptions have matched their publishers and the start service is up."""
        return all(s.get_publisher_count() > 0 for s in self._stream) and self.start_client.service_is_ready()

    def say_aborted(self, message: str, total: int) -> None:
        """Publish ABORTED with ``message`` (the nodes stop the test: the specimen returns to rest)."""
        self.reporter.publish(self._status.STATE_ABORTED, step=self.last_step, total_steps=total, message=message)
        self.reporter.wait_acked(1.0)

    def request_start(self, timeout: float, stop: Callable[[], bool]) -> bool | None:
        """Ask the numerical node to start the test.

        Returns:
            Whether it accepted; ``None`` when ``stop`` said to give up first.
        """
        fut, req = self.start_client.call_async()
        t_end = time.monotonic() + timeout
        while not fut.done() and time.monotonic() < t_end and not stop():
            self.spin(0.05)
        if stop():
            return None
        # an answer that is not the run's graph's (a stranger's server in the domain) starts nothing
        return bool(fut.done() and fut.result().success and self.start_client.trusted(req, fut.result()))

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def recording_summary(bag: Path) -> dict[str, Any] | None:
    """What the bag's metadata says of the recording (its loss account and one-line summary); ``None`` when the
    recorder could not close the bag."""
    from rlt_analysis.bag import read_metadata, recording_account
    from rlt_common.errors import RltError
    try:
        info = read_metadata(bag)
    except RltError:
        info = None
    if info is None:
        return None
    acc = recording_account(info.get('custom_data') or {})
    if acc is None:
        return None
    from rlt_analysis.run_metrics import RECORDING_KEYS
    from rlt_recorder.recording import summary_line
    out = {k: acc.get(k) for k in RECORDING_KEYS}
    out['summary'] = summary_line(acc)
    return out
