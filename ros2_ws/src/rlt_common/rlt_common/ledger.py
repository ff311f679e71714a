"""Publication counting and session fencing of a node (rclpy glue): what each node publishes, counted and
announced at its end for the recorder's loss account, and subscriptions that see one run's messages only."""

# mypy: disallow-untyped-calls=False, warn-return-any=False
# (rclpy glue, as rlt_common.ros: rclpy is partly annotated, so strict calls into it cannot hold)

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rclpy.node import Node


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

