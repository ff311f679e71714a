"""``recorder_node``: every topic of the graph to one rosbag2 bag.

Topics are discovered from the graph every ``discovery_period`` and subscribed with raw (serialized)
subscriptions whose QoS matches their publishers (reliable only if every publisher is, transient-local
only if every publisher is, a ``history_depth`` reader queue). The CDR bytes go to the bag untouched
(:class:`rlt_recorder.recording.Recording`).

Stopping never loses what was received: on SIGINT or SIGTERM (handled by the node, not by rclpy, so the
context stays up) or once every node named in ``stop_after_nodes`` has announced its publication counts,
the node keeps taking messages until the graph has been quiet for ``drain_time``, then writes the loss
account and the run configuration into the bag's metadata and closes it.
"""

from __future__ import annotations

import importlib
import json
import resource
import signal
import time
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rlt_msgs.msg import RecordProgress, TestStatus
from std_msgs.msg import String

from rlt_common import qos, topics
from rlt_common.errors import BagError, ConfigError
from rlt_common.ros import PublicationLedger, StatusReporter, declare_parameters, log_one_line_error
from rlt_recorder.params import PARAMETERS
from rlt_recorder.recording import Recording, summary_line

NODE_NAME = 'recorder_node'
PROGRESS_EVERY = 32  # paced messages written between two progress reports (the latest is repeated every 50 ms)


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
        self.p = declare_parameters(self, PARAMETERS)
        if not self.p['bag_path']:
            raise ConfigError(NODE_NAME, 'bag_path', 'required: the bag directory to create')
        self.stop_reason = ''
        self.exit_code = 0
        self._last_msg = time.monotonic()
        self._expected = {n.strip().lstrip('/') for n in self.p['stop_after_nodes'].split(',') if n.strip()}
        self._subs: dict[str, Any] = {}
        self._counts_topic = self.resolve_topic_name(topics.PUBLICATION_COUNTS)
        self._pace = [self.resolve_topic_name(t.strip()) for t in self.p['pace_topics'].split(',') if t.strip()]
        self._pace_unreported = 0
        self._progress_topic = self.resolve_topic_name(topics.RECORD_PROGRESS)
        self.account: dict[str, Any] = {}
        self.rec = Recording(Path(self.p['bag_path']), self.p['storage'], find_msg_file)
        self.ledger = PublicationLedger(self)  # its own status and configuration go into the account too
        self.status = StatusReporter(self, '', '', self.ledger)
        self._pub_config = None
        if self.p['run_config_file']:
            cfg = Path(self.p['run_config_file'])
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
        self._pub_progress = (self.ledger.publisher(RecordProgress, topics.RECORD_PROGRESS, qos.PROGRESS)
                              if self._pace else None)
        self._discover()
        self._timer = self.create_timer(self.p['discovery_period'], self._discover)
        if self._pub_progress is not None:
            self._progress_timer = self.create_timer(0.05, lambda: self._report_progress(repeat=True))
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
            reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
            latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
            profile = QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=self.p['history_depth'],
                reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
            self._subs[topic] = self.create_subscription(
                cls, topic, lambda data, t=topic: self._on_message(t, data), profile, raw=True)

    def _report_progress(self, repeat: bool = False) -> None:
        """Tell the restart node how many messages of each paced stream are in the bag.

        Args:
            repeat: Send even if nothing was written since the last report (the reports are best effort).
        """
        if (self._pub_progress is None or self.rec.closed or self.stop_reason
                or not (self._pace_unreported or repeat)):
            return
        self._pace_unreported = 0
        self._progress_topic = self.resolve_topic_name(topics.RECORD_PROGRESS)
        msg = RecordProgress()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.topics = list(self._pace)
        msg.recorded = [self.rec.accounts[t].recorded if t in self.rec.accounts else 0 for t in self._pace]
        self._pub_progress.publish(msg)

    def recorded_topics(self) -> list[str]:
        return sorted(self._subs)

    def _on_message(self, topic: str, data: bytes) -> None:
        if self.rec.closed:
            return
        self.rec.write(topic, time.time_ns(), data)
        if topic != self._progress_topic:  # its own repeated reports must not keep the drain from ending
            self._last_msg = time.monotonic()
        if topic in self._pace:
            self._pace_unreported += 1
            if self._pace_unreported >= PROGRESS_EVERY:
                self._report_progress()
        if topic == self._counts_topic and self._expected and not self.stop_reason and self._expected <= {
                n.lstrip('/') for n in self.rec.announcements}:
            self.stop_reason = 'test ended'

    # -- stopping ----------------------------------------------------------------------------------------
    def request_stop(self, reason: str) -> None:
        if not self.stop_reason:
            self.stop_reason = reason

    def quiet_for(self) -> float:
        return time.monotonic() - self._last_msg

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
        self.status.publish(TestStatus.STATE_FINISHED, message=line)
        return acc


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rlt_recorder recorder_node``.

    The Jazzy main pattern, with one difference: SIGINT and SIGTERM are handled here rather than by rclpy,
    so that the context stays usable while the queues drain into the bag.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    from rlt_common.errors import RltError
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node: RecorderNode | None = None
    holder: dict[str, str] = {}

    def on_signal(signum: int, _frame: Any) -> None:
        name = signal.Signals(signum).name
        holder.setdefault('signal', name)
        if node is not None:
            node.request_stop(name)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        node = RecorderNode()
        if 'signal' in holder:
            node.request_stop(holder['signal'])
        executor = EventsExecutor()
        executor.add_node(node)
        while rclpy.ok() and not node.stop_reason:
            executor.spin_once(timeout_sec=0.1)
        # Drain: take what is still queued until the graph has been quiet for drain_time (at most 30 s).
        deadline = time.monotonic() + 30.0
        while rclpy.ok() and node.quiet_for() < node.p['drain_time'] and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        return 0  # the bag is closed in the finally clause
    except RltError as exc:
        log_one_line_error(NODE_NAME, exc)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        if node is not None:
            try:
                node.close()
            except BagError as exc:
                log_one_line_error(NODE_NAME, exc)
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    raise SystemExit(main())
