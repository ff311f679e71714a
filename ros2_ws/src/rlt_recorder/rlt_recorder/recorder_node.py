"""``recorder_node``: every topic of the graph to one rosbag2 bag.

Topics are discovered from the graph every ``discovery_period`` and subscribed with raw (serialized)
subscriptions whose QoS matches their publishers (reliable only if every publisher is, transient-local
only if every publisher is, a ``history_depth`` reader queue). The CDR bytes go to the bag untouched
(:class:`rlt_recorder.recording.Recording`), in chunks that carry their CRC
(:mod:`rlt_recorder.mcap_storage`). Messages of another session (the first field of every ``rlt_msgs``
message) are dropped and counted: another run sharing the ROS domain never gets into this bag.

**Stopping never loses what was received, and the recorder stops last.** It ends once every node named in
``stop_after_nodes`` has announced its publication counts. On SIGINT, SIGTERM or SIGHUP (handled here, not
by rclpy, so the context stays up), or when the ``rlt`` that started it dies, it keeps recording while the
nodes make their controlled stops, until they have all announced, or the supervisor says their processes
have exited (SIGUSR2), or they are gone from the graph with no supervisor left, or ``stop_timeout``; then it
takes messages until the graph has been quiet for ``drain_time``, writes the loss account and the run
configuration into the bag's metadata and closes it. A second signal changes nothing; a third, or SIGUSR1,
closes the bag at once.

**A record that cannot be written stops the test.** On a write error (no space left, an I/O error) the
recorder says ABORTED naming the cause, the file and the last step in the bag; the other nodes stop the test
with the specimen at rest. It sends heartbeats, so a dead or hung recorder stops the test too.
"""

from __future__ import annotations

import functools
import importlib
import json
import os
import resource
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from rlt_common import qos, topics
from rlt_common.errors import BagError, ConfigError
from rlt_common.graphauth import AUTHENTICATED_TYPES, Layout, Verdict, session_of
from rlt_common.ros import (
    Heartbeats,
    PublicationLedger,
    StatusReporter,
    declare_parameters,
    log_one_line_error,
    run_key,
    sealed_publisher,
)
from rlt_msgs.msg import RecordProgress, TestStatus
from rlt_recorder.params import PARAMETERS, RecorderParams
from rlt_recorder.recording import Recording, summary_line

NODE_NAME = 'recorder_node'
PROGRESS_EVERY = 32  # paced messages written between two progress reports (the latest is repeated every 50 ms)
#: Prefix of the types whose first field is the session id (bytes 4..12 of the CDR).
SESSION_TYPES = 'rlt_msgs/'


def find_msg_file(msgtype: str) -> Path | None:
    """``<share>/<pkg>/msg/<Name>.msg`` of an installed package, via the ament index."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    pkg, _, name = msgtype.partition('/msg/')
    try:
        path = Path(get_package_share_directory(pkg)) / 'msg' / f'{name}.msg'
    except PackageNotFoundError:
        return None
    return path if path.is_file() else None


def message_class(msgtype: str) -> type:
    """The Python class of ``package/msg/Name`` (the subscription needs it even for raw bytes)."""
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def _ns(duration: Any) -> int | None:
    ns = int(duration.nanoseconds)
    return None if ns >= 2**62 or ns < 0 else ns


class RecorderNode(Node):
    """Records every topic of the graph into one bag."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.p = RecorderParams.from_values(declare_parameters(self, PARAMETERS))
        if not self.p.bag_path:
            raise ConfigError(NODE_NAME, 'bag_path', 'required: the bag directory to create')
        self.stop_reason = ''
        self.exit_code = 0
        self.session = self.p.session
        self.last_step = 0  # the last step whose restoring force is in the bag
        self._seen_nodes: set[str] = set()
        self._absent_since: float | None = None
        self._last_msg = time.monotonic()
        self._owed: set[str] = set()  # while draining: topics that still lack announced messages
        self._expected = {n.strip().lstrip('/') for n in self.p.stop_after_nodes.split(',') if n.strip()}
        self._subs: dict[str, Any] = {}
        self._counts_topic = self.resolve_topic_name(topics.PUBLICATION_COUNTS)
        self._pace = [self.resolve_topic_name(t.strip()) for t in self.p.pace_topics.split(',') if t.strip()]
        self._pace_unreported = 0
        self._progress_topic = self.resolve_topic_name(topics.RECORD_PROGRESS)
        self._quiet_exempt = {self._progress_topic, self.resolve_topic_name(topics.HEARTBEAT)}
        self.account: dict[str, Any] = {}
        self.rec = Recording(Path(self.p.bag_path), self.p.storage.value, find_msg_file)
        self.key = run_key(self, self.p.key_file)
        self.ledger = PublicationLedger(self, self.session, key=self.key)  # its own status and configuration too
        self.status = StatusReporter(self, '', '', self.ledger)
        self._pub_config = None
        if self.p.run_config_file:
            cfg = Path(self.p.run_config_file)
            try:
                text = cfg.read_text()
                json.loads(text)
            except OSError as exc:
                raise ConfigError(NODE_NAME, 'run_config_file', f'cannot read {cfg} ({exc.strerror or exc})') from exc
            except ValueError as exc:
                raise ConfigError(NODE_NAME, 'run_config_file', f'{cfg} is not JSON ({exc})') from exc
            self.rec.set_custom('rlt.run_config', text)
            self._pub_config = self.ledger.publisher(String, topics.RUN_CONFIG, qos.LATCHED)
            self._pub_config.publish(String(data=text))
        # Flow control, not test data (as the heartbeats): not in the ledger. Best effort and repeated every
        # 50 ms from start-up, its first reports may precede the recorder's own subscription to them, and a
        # stop during start-up may close the bag before that subscription exists; counting them made such a
        # stop report a loss of its own progress reports (seen once in CI: 10 'lost').
        # Always: besides the paced streams' progress, the nodes whose statuses it has (the start gate's proof).
        self._pub_progress = sealed_publisher(self, RecordProgress, topics.RECORD_PROGRESS, qos.PROGRESS, self.key,
                                              self.session)
        self._status_topic = self.resolve_topic_name(topics.STATUS)
        self.heard: list[str] = []  # nodes whose statuses are in the bag
        self._force_topic = self.resolve_topic_name(topics.RESTORING_FORCE)
        self._session_topics: dict[str, Layout] = {}  # where each fenced topic's session is
        self._discover()
        self._timer = self.create_timer(self.p.discovery_period, self._discover)
        # Its heartbeat: the restart node stops the test when the recorder dies or hangs.
        self.heartbeats = Heartbeats(self, lambda: self.status.state, (), self.p.heartbeat_period, 3600.0,
                                     lambda _peer, _silence: None, fence=self.ledger.fence)
        # paced: the restart node waits on it (every 50 ms); otherwise for the gate and the tools only
        self._progress_timer = self.create_timer(0.05 if self._pace else 0.25,
                                                 lambda: self._report_progress(repeat=True))
        self.status.publish(TestStatus.STATE_READY, message=f'recording to {self.rec.path}')

    # -- discovery ---------------------------------------------------------------------------------------
    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if self.rec.has_topic(topic) or not types:
                continue
            infos = [i for i in self.get_publishers_info_by_topic(topic) if i.topic_type == types[0]]
            if not infos:
                continue  # no publisher yet: its QoS is unknown, look again later
            offered = [{'history': int(i.qos_profile.history), 'depth': int(i.qos_profile.depth),
                        'reliability': int(i.qos_profile.reliability), 'durability': int(i.qos_profile.durability),
                        'liveliness': int(i.qos_profile.liveliness), 'deadline_ns': _ns(i.qos_profile.deadline),
                        'lifespan_ns': _ns(i.qos_profile.lifespan),
                        'liveliness_lease_duration_ns': _ns(i.qos_profile.liveliness_lease_duration)}
                       for i in infos]
            try:
                cls = message_class(types[0])
            except (ImportError, AttributeError, ValueError):
                self.rec.skipped[topic] = f'{types[0]}: message type not importable'
                self.get_logger().warning(f'not recording {topic}: {types[0]} is not importable')
                continue
            if not self.rec.add_topic(topic, types[0], offered):
                self.get_logger().warning(f'not recording {topic}: {self.rec.skipped[topic]}')
                continue
            layout = AUTHENTICATED_TYPES.get(types[0])
            if types[0].startswith(SESSION_TYPES):
                self._session_topics[topic] = Layout.FIELDS
            if self.key is not None and layout is not None:
                self._session_topics[topic] = layout  # /diagnostics has its session in its authentication
                # forged or replayed: kept out of the bag
                self.rec.verifiers[topic] = self.key.verifier(topic, layout=layout)
            reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
            latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
            profile = QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=self.p.history_depth,
                reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
            self._subs[topic] = self.create_subscription(
                cls, topic, functools.partial(self._on_message, topic), profile, raw=True)

    def _report_progress(self, repeat: bool = False) -> None:
        """Tell the restart node how many messages of each paced stream are in the bag.

        Args:
            repeat: Send even if nothing was written since the last report (the reports are best effort).
        """
        if self.rec.closed or self.stop_reason or not (self._pace_unreported or repeat):
            return
        self._pace_unreported = 0
        self._progress_topic = self.resolve_topic_name(topics.RECORD_PROGRESS)
        msg = RecordProgress()
        msg.session = self.session
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.topics = list(self._pace)
        msg.recorded = [self.rec.accounts[t].recorded if t in self.rec.accounts else 0 for t in self._pace]
        msg.heard = list(self.heard)
        self._pub_progress.publish(msg)

    def recorded_topics(self) -> list[str]:
        return sorted(self._subs)

    def _on_message(self, topic: str, data: bytes) -> None:
        if self.rec.closed or self.rec.failed:
            return
        layout = self._session_topics.get(topic)
        if layout is not None and session_of(data, layout) != self.session:
            self.rec.foreign[topic] = self.rec.foreign.get(topic, 0) + 1
            self._busy_with(topic)
            if self.rec.foreign[topic] == 1:
                self.get_logger().warning(f'dropped a message of another session on {topic}: another run shares '
                                          'this ROS domain; its messages are kept out of this bag')
            return
        verifier = self.rec.verifiers.get(topic)
        if verifier is not None:
            verdict = verifier.check(data)
            if verdict is not Verdict.OK:
                self._busy_with(topic)
                if verifier.counts[verdict] == 1:
                    self.get_logger().warning(f'refused a {verdict.value} message on {topic}: it did not come from '
                                              "this run's graph; such messages are counted and kept out of the bag")
                return
        try:
            self.rec.write(topic, time.time_ns(), data)
        except BagError:
            self._fail()
            return
        if topic == self._status_topic:
            status: Any = self.rec.typestore.deserialize_cdr(data, 'rlt_msgs/msg/TestStatus')
            source = str(status.source)
            if source not in self.heard:
                self.heard.append(source)
                self._report_progress(repeat=True)  # the gate may be waiting for it
        if topic == self._force_topic:
            force: Any = self.rec.typestore.deserialize_cdr(data, 'rlt_msgs/msg/RestoringForce')
            self.last_step = max(self.last_step, int(force.step))
        if topic not in self._quiet_exempt:  # its own repeated reports, and heartbeats, never end: not traffic
            self._last_msg = time.monotonic()
        if topic in self._pace:
            self._pace_unreported += 1
            if self._pace_unreported >= PROGRESS_EVERY:
                self._report_progress()
        if topic == self._counts_topic and self._expected and not self.stop_reason and self._expected <= {
                n.lstrip('/') for n in self.rec.announcements}:
            self.stop_reason = 'test ended'

    def _fail(self) -> None:
        """The record cannot be written: stop the test (it must never go on unrecorded)."""
        why = f'{self.rec.failed} at step {self.last_step}'
        self.get_logger().error(f'{why}: the test is stopped')
        self.status.publish(TestStatus.STATE_ABORTED, step=self.last_step, message=why)
        self.status.wait_acked(1.0)
        self.exit_code = 1
        self.request_stop(f'write error: {why}')

    # -- stopping ----------------------------------------------------------------------------------------
    def stopping(self, signal_name: str) -> None:
        """A stop signal: the test must not go on unrecorded, so say ABORTED (the nodes stop the test with the
        specimen at rest) and go on recording their stop."""
        self.get_logger().info(f'{signal_name}: recording until the nodes have stopped')
        if self.status.state < TestStatus.STATE_FINISHED:
            self.status.publish(TestStatus.STATE_ABORTED, step=self.last_step,
                                message=f'recorder_node stopped by {signal_name}: the test is stopped')

    def request_stop(self, reason: str) -> None:
        if not self.stop_reason:
            self.stop_reason = reason

    def nodes_ended(self, supervised: bool) -> bool:
        """Every node of ``stop_after_nodes`` has ended: announced its counts; or, with no supervisor left
        to say so, been absent from the graph for a second after it was seen (killed)."""
        announced = {n.lstrip('/') for n in self.rec.announcements}
        if not self._expected or self._expected <= announced:
            return True
        if supervised:
            return False
        present = {n for n in self.get_node_names()} & self._expected
        self._seen_nodes |= present
        gone = (self._expected - announced) <= (self._seen_nodes - present)
        now = time.monotonic()
        if not gone:
            self._absent_since = None
            return False
        if self._absent_since is None:
            self._absent_since = now
        return now - self._absent_since > 1.0

    def quiet_for(self) -> float:
        return time.monotonic() - self._last_msg

    def _busy_with(self, topic: str) -> None:
        # A refused message on a topic that still lacks some of the graph's: the authentic ones may be queued
        # behind it (a stranger's flood, a loaded host), so it keeps the drain going like a recorded one.
        if topic in self._owed:
            self._last_msg = time.monotonic()

    def drain(self, executor: Any, exit_now: Callable[[], bool]) -> None:
        """Take what is still queued until the graph has been quiet for ``drain_time`` (at most 30 s).

        Quiet means no message recorded, and none refused on a topic that still lacks announced messages:
        behind a stranger's flood of forged ones, the graph's last statuses may wait in the queue longer than
        ``drain_time`` (seen once, on a loaded host, in the intruder test: the bag missed every node's end)."""
        import rclpy
        deadline = time.monotonic() + 30.0
        while rclpy.ok() and not exit_now() and time.monotonic() < deadline:
            self._owed = self.rec.owed_topics()
            if self.quiet_for() >= self.p.drain_time:
                break
            executor.spin_once(timeout_sec=0.05)
        self._owed = set()

    def close(self) -> dict[str, Any]:
        """Close the bag (idempotent); returns the loss account."""
        if self.rec.closed:
            return self.account
        self.rec.announcements[self.get_fully_qualified_name()] = self.ledger.counts()
        use = resource.getrusage(resource.RUSAGE_SELF)
        self.rec.set_custom('rlt.recorder_cpu_s', f'{use.ru_utime + use.ru_stime:.3f}')
        acc = self.account = self.rec.close(self.stop_reason or 'node destroyed')
        line = summary_line(acc)
        ok = acc['lossless'] or not acc['nodes_announced']
        (self.get_logger().info if ok else self.get_logger().error)(f'{self.rec.path}: {line}')
        self.status.publish(TestStatus.STATE_ABORTED if self.rec.failed else TestStatus.STATE_FINISHED,
                            step=self.last_step, message=line)
        return acc


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rlt_recorder recorder_node``.

    The Jazzy main pattern, with its own signal handling (see the module docstring): the context stays up
    while the nodes stop and the queues drain into the bag, and the bag is closed before it is shut down.
    """
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    from rlt_common.errors import RltError
    from rlt_common.stopping import StopSignals, watch_supervisor
    signals = StopSignals(prog=NODE_NAME).install(graph_ended=True)
    supervised = watch_supervisor()
    supervisor = os.getppid()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node: RecorderNode | None = None
    try:
        node = RecorderNode()
        executor = EventsExecutor()
        executor.add_node(node)
        stop_by: float | None = None
        while rclpy.ok() and not signals.exit_now:
            executor.spin_once(timeout_sec=0.1)
            if node.stop_reason and not signals.requested:
                break  # every node announced its counts, or the record failed
            if signals.graph_ended and not signals.requested:
                node.request_stop('graph ended')  # the supervisor: every node process has exited
                break
            if signals.requested:
                if stop_by is None:
                    stop_by = time.monotonic() + node.p.stop_timeout
                    node.stopping(signals.first)
                alive = supervised and os.getppid() == supervisor
                if signals.graph_ended or node.nodes_ended(alive) or time.monotonic() > stop_by:
                    node.stop_reason = signals.first  # what ended the recording, whoever announced meanwhile
                    break
        if not signals.exit_now:
            node.drain(executor, lambda: signals.exit_now)
        node.request_stop(', '.join(signals.names) or 'shut down')
        return node.exit_code or (130 if signals.requested else 0)
    except RltError as exc:
        log_one_line_error(NODE_NAME, exc)
        return 2
    finally:
        if node is not None:
            try:
                node.close()
            except BagError as exc:
                log_one_line_error(NODE_NAME, exc)
            node.heartbeats.stop()
            node.destroy_node()
        # The bag is closed: rlt's graph-ended notice (sent when the recorder has not exited within its grace)
        # means nothing now. Ignored, not handled: Python restores a handled signal's default action while the
        # interpreter finalizes, and SIGUSR2's default kills (a fresh-clone suite saw exit code -12 so).
        import signal

        from rlt_common.stopping import GRAPH_ENDED_SIGNAL
        signal.signal(GRAPH_ENDED_SIGNAL, signal.SIG_IGN)
        rclpy.try_shutdown()


if __name__ == '__main__':
    raise SystemExit(main())
