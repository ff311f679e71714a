"""Thin rclpy glue shared by the nodes: typed parameter declaration, status, and the node main loop."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol, cast

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.node import Node

from rlt_common.params import ParamSpec, ParamValue

_ROS_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
              float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}
_INT64_MAX = 2**63 - 1


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """Build the ``ParameterDescriptor`` (type, description with unit, range, read-only) for ``spec``."""
    unit = f' [{spec.unit}]' if spec.unit else ''
    choices = f' One of: {", ".join(spec.choices)}.' if spec.choices else ''
    d = ParameterDescriptor(
        name=spec.name, type=_ROS_TYPES[spec.type], description=spec.description + unit + choices,
        read_only=True, dynamic_typing=spec.type is float)
    if spec.type is float and (spec.minimum is not None or spec.maximum is not None):
        d.floating_point_range = [FloatingPointRange(
            from_value=float(spec.minimum if spec.minimum is not None else -sys.float_info.max),
            to_value=float(spec.maximum if spec.maximum is not None else sys.float_info.max), step=0.0)]
    elif spec.type is int and (spec.minimum is not None or spec.maximum is not None):
        d.integer_range = [IntegerRange(
            from_value=int(spec.minimum if spec.minimum is not None else -_INT64_MAX),
            to_value=int(spec.maximum if spec.maximum is not None else _INT64_MAX), step=0)]
    return d


def declare_parameters(node: Node, specs: Sequence[ParamSpec]) -> dict[str, ParamValue]:
    """Declare every spec on ``node`` and return the validated values.

    Floats are declared with dynamic typing so that a YAML ``1620000`` (an integer) is accepted for a
    double parameter; :meth:`ParamSpec.check` then coerces and range-checks every value.

    Raises:
        rlt_common.errors.ConfigError: naming the node and parameter, on a bad value.
    """
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    from rlt_common.errors import ConfigError
    out: dict[str, ParamValue] = {}
    for spec in specs:
        try:
            value = node.declare_parameter(spec.name, spec.default, descriptor(spec)).value
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            given = getattr(node, '_parameter_overrides', {}).get(spec.name)
            if given is not None:
                spec.check(given.value, node.get_name())  # raises with the spec's own wording
            raise ConfigError(node.get_name(), spec.name, str(exc).splitlines()[0]) from exc
        out[spec.name] = spec.check(value, node.get_name())
    return out


class CountedPublisher:
    """A publisher that counts what it publishes (see :class:`PublicationLedger`)."""

    def __init__(self, publisher: Any) -> None:
        self.publisher = publisher
        self.count = 0

    def publish(self, msg: Any) -> None:
        self.publisher.publish(msg)
        self.count += 1

    @property
    def topic_name(self) -> str:
        return self.publisher.topic_name

    def get_subscription_count(self) -> int:
        return self.publisher.get_subscription_count()

    def wait_for_all_acked(self, timeout: Any) -> bool:
        return bool(self.publisher.wait_for_all_acked(timeout))


class SessionFence:
    """Subscriptions that see only one session's messages (the first field of every ``rlt_msgs`` message).

    A message of another session (another run in the same ROS domain, or a stale transient-local sample of
    an earlier one) is dropped unread and counted in :attr:`dropped`; the first on each topic is logged as
    a warning.

    Args:
        node: The node.
        session: The run's session id; 0 for none (a graph started by hand: it drops other sessions too).
    """

    def __init__(self, node: Node, session: int) -> None:
        self._node = node
        self.session = int(session)
        self.dropped: dict[str, int] = {}

    def subscription(self, msg_type: type, topic: str, callback: Callable[[Any], None], qos_profile: Any) -> Any:
        """``node.create_subscription`` whose callback sees only this session's messages."""
        session = self.session
        dropped = self.dropped
        name = self._node.resolve_topic_name(topic)

        def admit(msg: Any) -> None:
            if msg.session == session:
                callback(msg)
                return
            n = dropped.get(name, 0)
            dropped[name] = n + 1
            if n == 0:
                self._node.get_logger().warning(
                    f'dropped a message of session {msg.session:#x} on {name} (this run is {session:#x}): another '
                    'run shares this ROS domain; its messages are counted and ignored')
        return self._node.create_subscription(msg_type, topic, admit, qos_profile)


class PublicationLedger:
    """Counts every message a node publishes, per topic, and announces the counts when the node ends; fences
    the node off from other runs' messages (:class:`SessionFence`).

    The announcement (``rlt_msgs/PublicationCount`` on :data:`rlt_common.topics.PUBLICATION_COUNTS`) is made
    only after every reliable reader has acknowledged the node's data, so a recorder that receives it can
    compare the counts with what it wrote and state any loss. It also says how many messages of another
    session the node received and dropped.

    Args:
        node: The node.
        session: The run's session id (``rlt_msgs`` messages carry it as their first field); 0 for none.
        recorded: The run is recorded by ``recorder_node``: before announcing, wait until it has subscribed
            to every topic this node publishes (a node stopped during start-up may end before the recorder
            has seen its topics; their transient-local history then still reaches the bag).
    """

    def __init__(self, node: Node, session: int = 0, recorded: bool = False) -> None:
        from rlt_common import qos, topics
        from rlt_msgs.msg import PublicationCount
        self._node = node
        self.fence = SessionFence(node, session)
        self.session = self.fence.session
        self.dropped = self.fence.dropped
        self.recorded = recorded
        self._msg_type = PublicationCount
        self._publishers: list[CountedPublisher] = []
        self._announce = node.create_publisher(PublicationCount, topics.PUBLICATION_COUNTS, qos.LATCHED)
        self.announced = False

    def publisher(self, msg_type: type, topic: str, qos_profile: Any) -> CountedPublisher:
        """``node.create_publisher`` with counting."""
        p = CountedPublisher(self._node.create_publisher(msg_type, topic, qos_profile))
        self._publishers.append(p)
        return p

    def subscription(self, msg_type: type, topic: str, callback: Callable[[Any], None], qos_profile: Any) -> Any:
        """A subscription that sees only this session's messages (:meth:`SessionFence.subscription`)."""
        return self.fence.subscription(msg_type, topic, callback, qos_profile)

    def counts(self) -> dict[str, int]:
        """Messages published so far per fully qualified topic name."""
        out: dict[str, int] = {}
        for p in self._publishers:
            out[p.topic_name] = out.get(p.topic_name, 0) + p.count
        return out

    def wait_for_recorder(self, timeout: float, recorder: str = 'recorder_node') -> bool:
        """Wait (up to ``timeout`` s) until ``recorder`` subscribes to every topic this node published on.

        Returns:
            True when it has (or when the run is not recorded).
        """
        if not self.recorded:
            return True
        deadline = time.monotonic() + timeout
        topics = {p.topic_name for p in self._publishers if p.count} | {self._announce.topic_name}
        while True:
            missing = [t for t in topics if recorder not in
                       {i.node_name for i in self._node.get_subscriptions_info_by_topic(t)}]
            if not missing or time.monotonic() > deadline:
                return not missing
            time.sleep(0.02)

    def announce(self, timeout: float = 5.0) -> bool:
        """Wait (up to ``timeout`` s in all) for every reader to acknowledge, then publish the counts once.

        Returns:
            True when every reliable reader acknowledged every message within the timeout.
        """
        from rclpy.duration import Duration
        if self.announced:
            return True
        self.announced = True
        deadline = time.monotonic() + timeout
        self.wait_for_recorder(0.6 * timeout)
        complete = True
        for p in self._publishers:
            left = max(0.0, deadline - time.monotonic())
            complete &= p.wait_for_all_acked(Duration(seconds=left))
        msg = self._msg_type()
        msg.session = self.session
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.node = self._node.get_fully_qualified_name()
        counts = self.counts()
        msg.topics = list(counts)
        msg.counts = [int(c) for c in counts.values()]
        msg.complete = complete
        msg.dropped_topics = list(self.dropped)
        msg.dropped_counts = [int(c) for c in self.dropped.values()]
        self._announce.publish(msg)
        left = max(0.5, deadline - time.monotonic())
        return bool(self._announce.wait_for_all_acked(Duration(seconds=left))) and complete


class StatusReporter:
    """Publishes ``rlt_msgs/TestStatus`` for one node on the shared status topic (latched QoS).

    Args:
        session: The run's session id; defaults to the ledger's.
    """

    def __init__(self, node: Node, method: str, clock: str, ledger: PublicationLedger | None = None,
                 session: int | None = None) -> None:
        from rlt_common import qos, topics
        from rlt_msgs.msg import TestStatus
        self._msg_type = TestStatus
        self._node = node
        self._pub = (ledger.publisher(TestStatus, topics.STATUS, qos.STATUS) if ledger is not None
                     else node.create_publisher(TestStatus, topics.STATUS, qos.STATUS))
        self.session = int(session if session is not None else ledger.session if ledger is not None else 0)
        self.method = method
        self.clock = clock
        self.state = TestStatus.STATE_STARTING

    def publish(self, state: int, *, step: int = 0, total_steps: int = 0, cycle: int = 0, attempt: int = 0,
                samples: int = 0, test_time: float = 0.0, message: str = '') -> None:
        from rlt_common.convert import to_time
        msg = self._msg_type()
        msg.session = self.session
        msg.header.stamp = to_time(max(0.0, test_time))
        msg.source = self._node.get_name()
        msg.state = state
        msg.method = self.method
        msg.clock = self.clock
        msg.step, msg.total_steps, msg.cycle, msg.attempt = step, total_steps, cycle, attempt
        msg.samples = samples
        msg.test_time = test_time
        msg.message = message
        self.state = state
        self._pub.publish(msg)

    def wait_acked(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for every reader to acknowledge the statuses published so far."""
        from rclpy.duration import Duration
        return bool(self._pub.wait_for_all_acked(Duration(seconds=timeout)))


def log_one_line_error(name: str, exc: BaseException) -> None:
    """Print an error as one line on stderr (used before a node exists or after it is gone)."""
    print(f'[{name}] error: {exc}', file=sys.stderr, flush=True)


#: Exit code of a node stopped by a signal (after its controlled stop), as a shell reports SIGINT.
EXIT_SIGNALLED = 130
#: How often the main loop of a node looks at the signals received (s): the latency of a stop request.
SIGNAL_POLL = 0.05


class GraphNode(Protocol):
    """What :func:`run_node` needs of a node of the graph, beyond ``rclpy.node.Node`` (see there)."""

    done: Any  # rclpy.task.Future
    exit_code: int
    ledger: PublicationLedger

    @property
    def context(self) -> Any: ...
    def request_stop(self, reason: str) -> None: ...
    def exit_now(self, reason: str) -> None: ...
    def stop_timeout(self) -> float: ...
    def destroy_node(self) -> Any: ...
    def get_logger(self) -> Any: ...


def run_node(factory: Callable[[], GraphNode], name: str, args: list[str] | None = None) -> int:
    """The Jazzy ``main()`` of every node: init, spin until the node is done, always clean up.

    The node must expose ``done`` (a Future), ``exit_code``, ``ledger`` (:class:`PublicationLedger`) and
    the stop protocol: ``request_stop(reason)`` begins a controlled stop (the specimen returned to rest,
    that return published, the status ABORTED with ``reason``) that sets ``done`` within
    ``stop_timeout()`` seconds; ``exit_now(reason)`` tells the hardware to return to rest on its own and
    waits for nothing.

    Signals are the node's own (rclpy's handler is off, so the context stays up for the controlled stop):
    the first SIGINT/SIGTERM/SIGHUP requests the stop, a second changes nothing, a third or SIGUSR1 exits at
    once (:mod:`rlt_common.stopping`); a stopped node exits with code 130 once the stop is done, its counts
    announced and the node destroyed, and only then is the context shut down. The node also stops when the
    ``rlt`` that started it dies. A user error (:class:`RltError`) raised while the node is built is printed
    as one line and gives exit code 2.
    """
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    from rlt_common.errors import RltError
    from rlt_common.stopping import StopSignals, watch_supervisor
    signals = StopSignals(prog=name).install()
    watch_supervisor()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = factory()
        executor = EventsExecutor()
        executor.add_node(cast(Node, node))  # a GraphNode is an rclpy Node too
        stop_by: float | None = None
        while not node.done.done() and node.context.ok():
            if signals.exit_now:
                node.exit_now(f'{name} exited at once ({", ".join(signals.names)})')
                break
            if signals.requested and stop_by is None:
                node.request_stop(f'{name} stopped by {signals.first}')
                stop_by = time.monotonic() + node.stop_timeout()
            if stop_by is not None and time.monotonic() > stop_by:
                node.get_logger().error(f'the controlled stop did not end within {node.stop_timeout():.1f} s')
                node.exit_now(f'{name}: the controlled stop did not end in time')
                break
            executor.spin_until_future_complete(node.done, timeout_sec=SIGNAL_POLL)
        return EXIT_SIGNALLED if signals.requested else int(node.exit_code)
    except RltError as exc:
        log_one_line_error(name, exc)
        return 2
    finally:
        if node is not None:
            if not signals.exit_now and node.context.ok():
                # Let the recorder receive everything, then say what was published (it checks for loss).
                node.ledger.announce()
            node.destroy_node()
        rclpy.try_shutdown()


class Heartbeats:
    """This node's heartbeat on :data:`rlt_common.topics.HEARTBEAT`, sent from a thread of its own, and the
    watch of its peers' heartbeats (:class:`rlt_common.liveness.PeerWatch`).

    Args:
        node: The node.
        state: Returns the node's ``TestStatus.STATE_*`` (read by the heartbeat thread).
        peers: Node names whose silence matters to this node.
        period: Heartbeat period (s).
        timeout: Silence of a peer that counts as lost (s).
        on_lost: Called once, in the executor, with ``(peer, silence s)`` for the first peer lost.
        ledger: Counts the heartbeats published. The nodes pass none: heartbeats start with the node, before
            the recorder has matched, so their first ones are never in the bag, and a loss account of them
            would report that every time; they are recorded, but liveness is not test data.
        session: The run's session id (heartbeats of other sessions are ignored); defaults to the ledger's.
    """

    def __init__(self, node: Node, state: Callable[[], int], peers: Sequence[str], period: float, timeout: float,
                 on_lost: Callable[[str, float], None], ledger: PublicationLedger | None = None,
                 session: int | None = None) -> None:
        import threading

        from rlt_common import qos, topics
        from rlt_common.liveness import PeerWatch
        from rlt_msgs.msg import Heartbeat, TestStatus
        self._node = node
        self._state = state
        self._period = period
        self._finished = TestStatus.STATE_FINISHED
        self._msg = Heartbeat()
        self._msg.source = node.get_name()
        self.session = int(session if session is not None else ledger.session if ledger is not None else 0)
        self._msg.session = self.session
        self._pub = (ledger.publisher(Heartbeat, topics.HEARTBEAT, qos.HEARTBEAT) if ledger is not None
                     else node.create_publisher(Heartbeat, topics.HEARTBEAT, qos.HEARTBEAT))
        self.watch = PeerWatch(tuple(peers), timeout)
        self._on_lost = on_lost
        self._reported = False
        self._sub = node.create_subscription(Heartbeat, topics.HEARTBEAT, self._on_heartbeat, qos.HEARTBEAT)
        self._timer = node.create_timer(period, self._check)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._beat, name='rlt-heartbeat', daemon=True)
        self._thread.start()

    def _publish(self) -> None:
        from rlt_common.convert import to_time
        with self._lock:  # the thread and stop() may both publish; the sequence stays ordered
            m = self._msg
            m.header.stamp = to_time(time.time())
            m.state = int(self._state())
            self._pub.publish(m)
            m.sequence += 1

    def _beat(self) -> None:
        while not self._stop.wait(self._period):
            if not self._node.context.ok():
                return
            try:
                self._publish()
            except Exception:  # noqa: BLE001 - the context went away under the thread at shutdown
                return

    def _on_heartbeat(self, msg: Any) -> None:
        if msg.session != self.session:
            return  # another run's node of the same name must not keep a lost peer alive
        self.watch.observe(msg.source, time.monotonic(), finished=msg.state >= self._finished)  # or aborted

    def _check(self) -> None:
        lost = self.watch.lost(time.monotonic())
        if lost and not self._reported:
            self._reported = True
            self._on_lost(*lost[0])

    def stop(self) -> None:
        """Stop the heartbeat, sending a last one with the node's current state (a node calls this when its
        test has ended: its peers then stop watching it, and its publication counts are final)."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(timeout=1.0)
        if self._node.context.ok():
            self._publish()
