"""Publication counting, session fencing and authentication of a node (rclpy glue): what each node publishes,
counted, tagged (:mod:`rlt_common.graphauth`) and announced at its end for the recorder's loss account, and
subscriptions that see one run's authentic messages only."""

# mypy: disallow-untyped-calls=False, warn-return-any=False
# (rclpy glue, as rlt_common.ros: rclpy is partly annotated, so strict calls into it cannot hold)

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

from rlt_common.graphauth import (
    AUTHENTICATED_TYPES,
    STREAM_TYPES,
    GraphKey,
    Layout,
    Order,
    Refusing,
    Sealer,
    Verdict,
    refusals,
    session_of,
    strip_auth,
)


def type_name(msg_type: type) -> str:
    """The ROS name of a message class (``rlt_msgs/msg/TestStatus``)."""
    return f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}'


def layout_of(msg_type: type) -> Layout | None:
    """Where the graph's authentication is in messages of ``msg_type``; ``None``: the type is not authenticated."""
    return AUTHENTICATED_TYPES.get(type_name(msg_type))


def authenticated(msg_type: type) -> bool:
    """Whether the graph authenticates messages of ``msg_type`` (:data:`rlt_common.graphauth.AUTHENTICATED_TYPES`)."""
    return layout_of(msg_type) is not None


def run_key(node: Node, key_file: str) -> GraphKey | None:
    """The run key a node's ``key_file`` parameter names, or ``None`` for none (logged: unauthenticated).

    Raises:
        ConfigError: One line naming the node, ``key_file`` and the file's problem (missing, open to others...).
    """
    from pathlib import Path

    from rlt_common.errors import ConfigError
    if not key_file:
        node.get_logger().warning('no key_file: this graph\'s messages are neither tagged nor checked, and its start '
                                  'and stop services take any request (rlt run gives every node a run key)')
        return None
    try:
        key = GraphKey.from_file(Path(key_file).expanduser())
    except ConfigError as exc:
        raise ConfigError(node.get_name(), 'key_file', str(exc)) from None
    node.get_logger().info(f'graph authenticated with run key {key.fingerprint}')
    return key


class CountedPublisher:
    """A publisher that counts what it publishes (see :class:`PublicationLedger`) and, given a sealer, numbers
    and tags each message (:class:`rlt_common.graphauth.Sealer`)."""

    def __init__(self, publisher: Any, sealer: Sealer | None = None) -> None:
        self.publisher = publisher
        self.count = 0
        self._sealer = sealer
        # its readers take each sealed message only as the next one: numbering and sending are one step
        self._order = threading.Lock()

    def publish(self, msg: Any) -> None:
        if self._sealer is None:
            self.publisher.publish(msg)
        else:
            with self._order:
                self._sealer.stamp(msg)
                self.publisher.publish(self._sealer.seal(serialize_message(msg)))
        self.count += 1

    @property
    def topic_name(self) -> str:
        return self.publisher.topic_name

    def get_subscription_count(self) -> int:
        return self.publisher.get_subscription_count()

    def wait_for_all_acked(self, timeout: Any) -> bool:
        return bool(self.publisher.wait_for_all_acked(timeout))


def sealed_publisher(node: Node, msg_type: type, topic: str, qos_profile: Any, key: GraphKey | None,
                     session: int = 0) -> CountedPublisher:
    """``node.create_publisher`` whose messages, of an authenticated type and with ``key``, are tagged as the
    node's (:meth:`rlt_common.graphauth.GraphKey.sealer`); counted, but in no ledger."""
    pub = node.create_publisher(msg_type, topic, qos_profile)
    layout = layout_of(msg_type)
    sealer = (key.sealer(pub.topic_name, node.get_fully_qualified_name(), layout, session)
              if key is not None and layout is not None else None)
    return CountedPublisher(pub, sealer)


class SessionFence:
    """Subscriptions that see only one session's messages (the first field of every ``rlt_msgs`` message) and,
    with the run key, only authentic ones.

    A message of another session (another run in the same ROS domain, or a stale transient-local sample of
    an earlier one) is dropped unread and counted in :attr:`dropped`; the first on each topic is logged as
    a warning. With ``key``, a message of an authenticated type (:func:`authenticated`) is checked on its raw
    bytes before it is deserialized: one unauthenticated or replayed is refused, counted by its topic's verifier
    (:attr:`refused`: per topic and verdict) and logged the first time on each topic.

    Args:
        node: The node.
        session: The run's session id; 0 for none (a graph started by hand: it drops other sessions too).
        key: The run key; ``None``: nothing is checked.
    """

    def __init__(self, node: Node, session: int, key: GraphKey | None = None) -> None:
        self._node = self.node = node
        self.session = int(session)
        self.key = key
        self.dropped: dict[str, int] = {}
        self.verifiers: dict[str, Refusing] = {}

    @property
    def refused(self) -> dict[str, dict[str, int]]:
        """What the checked subscriptions refused: ``{topic: {'unauthenticated': n, 'replayed': n}}``."""
        return refusals(self.verifiers)

    def subscription(self, msg_type: type, topic: str, callback: Callable[[Any], None], qos_profile: Any) -> Any:
        """``node.create_subscription`` whose callback sees only this session's (authentic) messages."""
        session = self.session
        dropped = self.dropped
        name = self._node.resolve_topic_name(topic)
        layout = layout_of(msg_type)
        if self.key is not None and layout is not None:
            return self._checked(msg_type, name, callback, qos_profile, layout)

        if 'session' not in getattr(msg_type, 'get_fields_and_field_types', dict)():
            return self._node.create_subscription(msg_type, topic, callback, qos_profile)  # a ROS type, no key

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

    def _checked(self, msg_type: type, name: str, callback: Callable[[Any], None], qos_profile: Any,
                 layout: Layout) -> Any:
        assert self.key is not None
        fingerprint = self.key.fingerprint
        # the data topics in order; state topics (statuses, heartbeats...) newer than their publisher's last
        order = Order.IN_ORDER if type_name(msg_type) in STREAM_TYPES else Order.INCREASING
        verifier = self.key.verifier(name, order=order, layout=layout)
        self.verifiers[name] = verifier
        session = self.session
        dropped = self.dropped
        logger = self._node.get_logger()

        def admit_raw(data: bytes) -> None:
            if session_of(data, layout) != session:  # checked on the bytes (the session is inside the tag)
                n = dropped.get(name, 0)
                dropped[name] = n + 1
                if n == 0:
                    logger.warning(f'dropped a message of another session on {name} (this run is '
                                   f'{self.session:#x}): another run shares this ROS domain; its messages are '
                                   'counted and ignored')
                return
            verdict = verifier.check(data)
            if verdict is Verdict.OK:
                callback(strip_auth(deserialize_message(data, msg_type)))
                return
            if verifier.counts[verdict] == 1:
                logger.warning(f'refused a {verdict.value} message on {name}: it did not come from this run\'s '
                               'graph (run key ' + fingerprint + '); such messages are counted and ignored')
        return self._node.create_subscription(msg_type, name, admit_raw, qos_profile, raw=True)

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
        key: The run key: what the node publishes of an authenticated type is tagged, what it receives is
            checked (:class:`SessionFence`); ``None``: neither.
    """

    def __init__(self, node: Node, session: int = 0, recorded: bool = False, key: GraphKey | None = None) -> None:
        from rlt_common import qos, topics
        from rlt_msgs.msg import PublicationCount
        self._node = node
        self.key = key
        self.fence = SessionFence(node, session, key)
        self.session = self.fence.session
        self.dropped = self.fence.dropped
        self.recorded = recorded
        self._msg_type = PublicationCount
        self._publishers: list[CountedPublisher] = []
        self._also: dict[str, Callable[[], int]] = {}
        self._announce = sealed_publisher(node, PublicationCount, topics.PUBLICATION_COUNTS, qos.LATCHED, key,
                                          self.session)
        self.announced = False

    def publisher(self, msg_type: type, topic: str, qos_profile: Any) -> CountedPublisher:
        """``node.create_publisher`` with counting."""
        p = sealed_publisher(self._node, msg_type, topic, qos_profile, self.key, self.session)
        self._publishers.append(p)
        return p

    def subscription(self, msg_type: type, topic: str, callback: Callable[[Any], None], qos_profile: Any) -> Any:
        """A subscription that sees only this session's messages (:meth:`SessionFence.subscription`)."""
        return self.fence.subscription(msg_type, topic, callback, qos_profile)

    def count_heard(self, msg_type: type, topic: str, depth: int = 10) -> Any:
        """Announce what this node hears on ``topic`` as published by it: a writer of a library's in this node
        (rcl_lifecycle's transition events), which its own subscription hears at once (one participant).

        Returns:
            The counting subscription.
        """
        heard = [0]

        def count(_msg: Any) -> None:
            heard[0] += 1
        sub = self._node.create_subscription(msg_type, topic, count, depth)
        self._also[sub.topic_name] = lambda: heard[0]
        return sub

    def counts(self) -> dict[str, int]:
        """Messages published so far per fully qualified topic name."""
        out: dict[str, int] = {}
        for p in self._publishers:
            out[p.topic_name] = out.get(p.topic_name, 0) + p.count
        for topic, count in self._also.items():
            out[topic] = out.get(topic, 0) + int(count())
        return out

    def wait_for_recorder(self, timeout: float, recorder: str = 'recorder_node') -> bool:
        """Wait (up to ``timeout`` s) until ``recorder`` subscribes to every topic this node published on.

        A node stopped during start-up may end before the recorder has started (a loaded host once started it
        2.5 s after the restart node had stopped): its latched statuses reach the bag only if this node is still
        there when the recorder subscribes. A recorder that was seen and has gone is not waited for.

        Returns:
            True when it has (or when the run is not recorded).
        """
        if not self.recorded:
            return True
        deadline = time.monotonic() + timeout
        topics = ({p.topic_name for p in self._publishers if p.count} | {t for t, c in self._also.items() if c()}
                  | {self._announce.topic_name})
        seen = False
        while True:
            missing = [t for t in topics if recorder not in
                       {i.node_name for i in self._node.get_subscriptions_info_by_topic(t)}]
            if not missing or time.monotonic() > deadline:
                return not missing
            present = recorder in self._node.get_node_names()
            if seen and not present:
                return False  # it was there and is gone (killed): nothing will subscribe
            seen = seen or present
            time.sleep(0.02)

    def announce(self, timeout: float = 10.0) -> bool:
        """Wait (up to ``timeout`` s in all) for every reader to acknowledge, then publish the counts once.

        Returns:
            True when every reliable reader acknowledged every message within the timeout.
        """
        from rclpy.duration import Duration
        if self.announced:
            return True
        self.announced = True
        deadline = time.monotonic() + timeout
        self.wait_for_recorder(0.8 * timeout)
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
        msg.authenticated = self.key is not None
        refused = self.fence.refused
        msg.refused_topics = list(refused)
        msg.refused_unauthenticated = [c['unauthenticated'] for c in refused.values()]
        msg.refused_replayed = [c['replayed'] for c in refused.values()]
        self._announce.publish(msg)
        left = max(0.5, deadline - time.monotonic())
        return self._announce.wait_for_all_acked(Duration(seconds=left)) and complete

