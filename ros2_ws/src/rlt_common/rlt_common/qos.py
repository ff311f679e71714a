"""Named QoS profiles of the graph, in one place.

Each profile says what it does when a reader is slow or late: whether it may lose messages, and whether
it can block the writer. The stream and lock-step protocols above DDS bound the number of messages in
flight, so the depths below are never reached by a conforming peer.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rlt_common.stream import STREAM_DEPTH  # re-exported: the depth the stream window is bounded by

#: Targets and restoring forces: a lock-step exchange with one message in flight per step between the
#: peers. Reliable (no loss); transient-local so a message written before the reader matched still arrives.
#: The depth is for the readers that do not take part in the exchange (the recorder, a monitor): one that
#: lags by up to 1000 steps loses nothing (a recorder starved of CPU lost forces with a 16-deep history).
#: The writer never blocks.
LOCKSTEP = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Setpoint and measurement blocks in accelerated mode. Reliable (no loss) with a deep history: the
#: sender keeps at most ``stream_window`` blocks unacknowledged, so a slow reader delays the stream (flow
#: control) but the history is never overwritten. Transient-local covers the moment between start-up and
#: matching. Blocks are large (tens of kB), so the depth is kept to what the window needs.
STREAM = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: The same topics in real time: blocks of ``stream_period`` samples (10 by default) sent ahead of need and
#: no flow control beyond the look-ahead (the specimen must keep moving), so the history must absorb a
#: stalled reader: 4096 blocks (41 s of stream at 10 samples per block, under 2 MB) is far more than the
#: look-ahead in flight (75 blocks by default) plus the host stalls seen here (0.065-0.56 s). A longer stall
#: of a reader loses the oldest blocks: the actuator detects the gap and aborts, the recorder's account says so.
STREAM_REALTIME = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=4096,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def stream(clock: str) -> QoSProfile:
    """The stream profile for a test clock (``accelerated`` or ``realtime``)."""
    return STREAM_REALTIME if clock == 'realtime' else STREAM


#: Records for post-test analysis (numerical state, one per step). Reliable with a deep history: a
#: reader stalled for more than 1000 steps would lose the oldest; the writer never blocks.
#: Transient-local, so a recorder that matches after the first state was written still gets it (a
#: volatile history lost the state of step 0 once here).
RECORD = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Test status, latched: a late joiner gets each node's recent states. A node publishes a few dozen per
#: test, so depth 100 keeps them all for the recorder; a reader stalled for longer loses the oldest
#: (status is state, the latest wins). Never blocks.
STATUS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: ``/clock`` in test time, as ROS 2's own clock QoS: best effort, latest only. Losing a tick only
#: delays a tool's notion of test time; it must never slow the test.
CLOCK = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)

#: Announcements made once per node and needed by late joiners (publication counts, the run's
#: configuration): reliable and transient-local so a reader matched afterwards still gets them. Each
#: writer sends one or a few messages, so depth 8 is never filled: no loss, no blocking.
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=8,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: The recorder's progress on the paced streams: state, the latest wins. Best effort, depth 1: a lost report
#: is superseded by the next one, and the recorder repeats its latest every 50 ms, so a loss can only delay
#: the stream briefly; a reliable writer cost 0.6 ms per report here. Never blocks.
PROGRESS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)

#: ``/diagnostics``: stream timing once a second. Reliable with depth 100 (a reader stalled for 100 s
#: loses the oldest; each message is a cumulative summary, so the latest still tells the whole run) and
#: transient-local so a monitor that joins late gets the latest. Compatible with the ROS tools' default
#: (reliable, volatile) readers. Never blocks.
DIAGNOSTICS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Heartbeats, ten a second per node. Reliable, volatile, depth 10: a heartbeat that is lost would be a
#: false alarm (the watcher aborts after heartbeat_timeout of silence), and a reader stalled for more than
#: a second only loses the oldest (the latest says the peer is alive). Never blocks.
HEARTBEAT = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
