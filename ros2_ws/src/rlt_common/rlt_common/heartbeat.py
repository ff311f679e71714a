"""A node's heartbeat and the watch of its peers' (rclpy glue around :class:`rlt_common.liveness.PeerWatch`)."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from typing import Any

from rclpy.node import Node

from rlt_common.ledger import PublicationLedger, SessionFence, sealed_publisher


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
        session: The run's session id (heartbeats of other sessions are ignored); defaults to the fence's, then the
            ledger's.
        fence: The node's session fence (:class:`rlt_common.ledger.SessionFence`, a ledger's ``fence``): with its
            run key, this node's heartbeats are tagged and its peers' checked, a forged or replayed one refused and
            counted with the node's refusals. ``None``: neither.
    """

    def __init__(self, node: Node, state: Callable[[], int], peers: Sequence[str], period: float, timeout: float,
                 on_lost: Callable[[str, float], None], ledger: PublicationLedger | None = None,
                 session: int | None = None, fence: SessionFence | None = None) -> None:
        import threading

        from rlt_common import qos, topics
        from rlt_common.liveness import PeerWatch, RunQueueWatch, StoppedWatch, process_start, this_host
        from rlt_msgs.msg import Heartbeat, TestStatus
        self._node = node
        self._state = state
        self._period = period
        self._finished = TestStatus.STATE_FINISHED
        self._msg = Heartbeat()
        self._msg.source = node.get_name()
        self.session = int(session if session is not None else fence.session if fence is not None
                           else ledger.session if ledger is not None else 0)
        self._msg.session = self.session
        # where a watcher on this host may look at this process (the evidence of a stopped or exited node)
        self._msg.host, self._msg.pid, self._msg.process_start = this_host(), os.getpid(), process_start()
        self._host = self._msg.host
        self._processes: dict[str, tuple[int, int]] = {}  # peer -> (pid, start), peers of this host only
        self._busy = 0.0
        key = fence.key if fence is not None else ledger.key if ledger is not None else None
        self._pub = (ledger.publisher(Heartbeat, topics.HEARTBEAT, qos.HEARTBEAT) if ledger is not None
                     else sealed_publisher(node, Heartbeat, topics.HEARTBEAT, qos.HEARTBEAT, key, self.session))
        self.watch = PeerWatch(tuple(peers), timeout)
        self.run_queue = RunQueueWatch()
        self.stopped = StoppedWatch()
        self._on_lost = on_lost
        self._reported = False
        self._sub = (fence.subscription(Heartbeat, topics.HEARTBEAT, self._on_heartbeat, qos.HEARTBEAT)
                     if fence is not None
                     else node.create_subscription(Heartbeat, topics.HEARTBEAT, self._on_heartbeat, qos.HEARTBEAT))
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
            m.busy_for = self._busy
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
        # every heartbeat of the run, this node's own among them, shows that heartbeats are delivered
        self.watch.observe(msg.source, time.monotonic(), finished=msg.state >= self._finished)  # or aborted
        self.watch.excuse(msg.source, float(getattr(msg, 'busy_for', 0.0)))
        if self._host and msg.host == self._host and msg.source in self.watch.peers:
            self._processes[msg.source] = (int(msg.pid), int(msg.process_start))
        if msg.source in self.watch.peers:
            self.run_queue.clear(msg.source)
            self.stopped.clear(msg.source)

    def process_of(self, peer: str) -> str | None:
        """What ``peer``'s process is doing, where it runs on this host (:func:`rlt_common.liveness.process_state`)."""
        from rlt_common.liveness import process_state
        pid, start = self._processes.get(peer, (0, 0))
        return process_state(pid, start)

    def describe(self, peer: str) -> str:
        """``'; its process N is stopped'`` (or exited, or running: alive but silent, hung) for a peer of this host;
        ``''`` for another host's."""
        state = self.process_of(peer)
        return f'; its process {self._processes[peer][0]} is {state}' if state is not None else ''

    def lost_text(self, peer: str, silence: float) -> str:
        """The one line that says ``peer`` is lost: its counted silence, the timeout with any excuse, and what its
        process is doing where it runs on this host (and how long of the silence it waited for a CPU)."""
        busy = self.watch.excused.get(peer, 0.0)
        excuse = f' + the {busy:.3g} s it announced for a computation' if busy else ''
        waited = self.run_queue.waited(peer)
        starved = f', {waited:.2f} s of the silence waiting for a CPU' if waited >= 0.01 else ''
        return (f'{peer} lost: no heartbeat for {silence:.2f} s (heartbeat_timeout {self.watch.timeout:g} s{excuse}'
                f'{self.describe(peer)}{starved})')

    def starved_for(self, peer: str) -> float:
        """The seconds of ``peer``'s silence that its running process on this host spent waiting for a CPU
        (:class:`rlt_common.liveness.RunQueueWatch`; 0 for a peer of another host, or stopped, or gone)."""
        if peer not in self._processes or self.process_of(peer) != 'running':
            return 0.0
        return self.run_queue.waited(peer)

    def _check(self) -> None:
        now = time.monotonic()
        for peer, (pid, _start) in self._processes.items():
            # a local peer: whether its process is stopped (a read of /proc/<pid>/stat per check), and, once it has
            # been silent for half its timeout, how long it waits for a CPU
            self.stopped.check(peer, self.process_of(peer) == 'stopped', now)
            if self.watch.silence(peer) > 0.5 * self.watch.timeout:
                self.run_queue.start(peer, pid)
        lost = self.watch.lost(now, self.starved_for)
        named = {peer for peer, _ in lost}
        lost += [(peer, max(self.watch.silence(peer), charged)) for peer, charged in self.stopped.charged.items()
                 if peer not in named and peer not in self.watch.finished
                 and charged > self.watch.timeout + self.watch.excused.get(peer, 0.0)]
        if lost and not self._reported:
            self._reported = True
            # of several silent peers, one whose process is seen stopped or gone is the one lost (the others may
            # only have fallen behind it); otherwise the one silent longest
            gone = [pl for pl in lost if self.process_of(pl[0]) in ('stopped', 'exited')]
            self._on_lost(*(gone or lost)[0])

    def busy(self, seconds: float) -> None:
        """Say, at once, that this node may be silent for ``seconds`` from now on (its heartbeats carry it until
        ``busy(0)``): call it before a computation that can hold Python's GIL, so that the heartbeat thread cannot
        run. Its peers add it to their timeout (:meth:`rlt_common.liveness.PeerWatch.excuse`)."""
        self._busy = max(0.0, float(seconds))
        if self._busy and not self._stop.is_set() and self._node.context.ok():
            self._publish()

    def stop(self) -> None:
        """Stop the heartbeat, sending a last one with the node's current state (a node calls this when its
        test has ended: its peers then stop watching it, and its publication counts are final)."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(timeout=1.0)
        if self._node.context.ok():
            self._publish()
