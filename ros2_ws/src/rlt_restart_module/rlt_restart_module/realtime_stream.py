"""The real-time setpoint stream of ``restart_node``: its deadline thread, the fill of the look-ahead, and the
``/diagnostics`` of its timing.

A dedicated thread wakes on deadlines every ``stream_period`` (and at once when a target or a judgment makes
new commands known: :meth:`RealtimeStream.wake`) and keeps ``stream_lead`` of known commands in flight beyond
the measurements received, ``hold_lead`` when it can only hold. The actuator plays them from its look-ahead
buffer on its own 1 kHz clock, so the stream is clocked by the actuator (no drift between hosts) and a stall
of this process shorter than the lead never reaches the specimen. The thread's lateness, the lead left and
the setpoint-to-measurement latency go to ``/diagnostics``.

The node keeps the core, the lock over it and the ledger of blocks in flight; this module keeps the loop and
its timing statistics.
"""

from __future__ import annotations

import gc
import math
import threading
import time
from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rclpy.task import Future

from rlt_common.convert import setpoints_to_msg
from rlt_common.diagnostics import ERROR, OK, WARN, DiagnosticsPublisher
from rlt_common.errors import ConfigError
from rlt_common.looptiming import LoopStats, loop_values
from rlt_common.qos import STREAM_REALTIME
from rlt_common.ros import PublicationLedger
from rlt_common.stream import Setpoints
from rlt_common.timebase import seconds_to_samples
from rlt_msgs.msg import SetpointBlock
from rlt_restart_module.params import RestartParams
from rlt_restart_module.stream_core import StreamCore


class RealtimeStream:
    """The real-time stream of one node: a deadline thread that keeps the actuator's look-ahead filled.

    Args:
        node: The node (its timers, its context, the ``/diagnostics`` publisher's owner).
        core: The node's stream core.
        p: The node's parameters.
        lock: The node's lock over the core and its ledger of blocks in flight.
        done: The node's end: the loop stops once it is set.
        ledger: The node's publication ledger.
        publisher: The ``rlt/setpoints`` publisher.
        enter: Enters a block in the node's ledger of blocks in flight as it is taken (called under the lock).
        sent_blocks: The blocks the node has sent so far.
        node_name: The node's name, as a configuration error names it.

    Attributes:
        loop_stats: The thread's timing: lateness of each tick, over a window of one diagnostics period.
        latency: Send to measurement received, per block (s).

    Raises:
        ConfigError: If ``stream_lead`` is more blocks in flight than the stream QoS history holds.
    """

    def __init__(self, node: Node, core: StreamCore, p: RestartParams, lock: threading.RLock, done: Future,
                 ledger: PublicationLedger, publisher: Any, enter: Callable[[Setpoints], None],
                 sent_blocks: Callable[[], int], node_name: str) -> None:
        Ts = p.sample_period
        self._node, self._core, self._p, self._lock, self._done = node, core, p, lock, done
        self._pub, self._enter, self._sent_blocks = publisher, enter, sent_blocks
        self._lead = seconds_to_samples(p.stream_lead, Ts)
        self._hold_lead = min(self._lead, max(1, seconds_to_samples(p.hold_lead, Ts)))
        self._block = max(1, seconds_to_samples(p.stream_period, Ts))
        if self._lead // self._block + 2 > STREAM_REALTIME.depth:
            raise ConfigError(node_name, 'stream_lead', f'{p.stream_lead} s is {self._lead // self._block} '
                              f'blocks in flight; the stream QoS history holds {STREAM_REALTIME.depth}')
        # One message filled in place (publishing serialises it before returning).
        self._msg = SetpointBlock(session=p.session)
        self._wake = threading.Event()
        self._thread: threading.Thread | None = None
        self._closing = False
        # Recent-window figures over one diagnostics period of ticks.
        self.loop_stats = LoopStats(p.stream_period, window=max(10, round(p.diagnostics_period /
                                                                             p.stream_period)))
        self.latency = LoopStats(float('inf'))  # send -> measurement received, per block
        self._lead_window = math.inf  # fewest samples in flight since the last report (inf: none sent)
        self._t_start = 0.0
        self._thread_cpu = 0.0
        self.diag = DiagnosticsPublisher(node, ledger)
        self._diag_timer = node.create_timer(p.diagnostics_period, self.publish_diagnostics)

    def start(self) -> None:
        """Start the stream thread (once the actuator has connected)."""
        self._thread = threading.Thread(target=self._run, name='rlt-stream', daemon=True)
        self._thread.start()

    def wake(self) -> None:
        """Send now rather than at the next tick: new commands may be known."""
        self._wake.set()

    def close(self) -> None:
        """Stop the thread and wait for it (it publishes: never while the node is destroyed under it)."""
        self._closing = True
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        """Deadline loop (tick ``k`` at ``t0 + k stream_period``, no drift), woken early by new commands.

        Each pass sends known commands while fewer than ``stream_lead`` samples are unanswered, and holds
        while fewer than ``hold_lead`` are. Nothing is logged here; timing goes to :attr:`loop_stats`.
        """
        period, spin = self._p.stream_period, self._p.loop_spin
        lead, hold_lead, block = self._lead, self._hold_lead, self._block
        stats, core, lock, wake_ev = self.loop_stats, self._core, self._lock, self._wake
        context, done, pub, Ts, msg = self._node.context, self._done, self._pub, self._p.sample_period, self._msg
        gc.freeze()  # what exists now is never collected again: gen-2 passes get short
        t0 = time.monotonic()
        self._t_start = t0
        k = 0
        while context.ok() and not done.done() and not self._closing:
            if core.finished:
                return
            # Take the lock only when there is room to send (the counters are read without it: a stale
            # value only defers the send to the next pass). A pass that takes the lock every time could
            # starve the executor's measurement callbacks while it runs late, pass after pass.
            if core.sample_clock - core.samples_measured < lead:
                with lock:
                    if core.finished or done.done() or self._closing:
                        return
                    blocks = self._fill(lead, hold_lead, block)
                for sp in blocks:  # outside the lock: a slow transport must not hold up the executor
                    pub.publish(setpoints_to_msg(sp, Ts, msg))
            # Sleep to the next deadline unless woken by a target or a judgment (then send, same deadline).
            deadline = t0 + (k + 1) * period
            left = deadline - time.monotonic() - spin
            if left > 0 and wake_ev.wait(left):
                wake_ev.clear()
                continue
            now = time.monotonic()
            while now < deadline:
                now = time.monotonic()
            k += 1
            stats.add(now - deadline, now)  # late passes run back to back, as in the floor loop of bench/
            if k % 100 == 0:
                self._thread_cpu = time.thread_time()  # this thread's CPU, for /diagnostics

    def _fill(self, lead: int, hold_lead: int, block: int) -> list[Setpoints]:
        """Take known commands up to ``lead`` samples in flight, holds up to ``hold_lead`` (under the lock),
        and enter them in flight; the caller publishes them, in order."""
        core = self._core
        out: list[Setpoints] = []
        in_flight = core.sample_clock - core.samples_measured
        while in_flight < lead:
            sp = core.next_block(min(block, lead - in_flight), hold=False)
            if sp is None and in_flight < hold_lead:
                sp = core.next_block(min(block, hold_lead - in_flight), hold=True)
            if sp is None:
                break
            self._enter(sp)
            out.append(sp)
            in_flight += sp.count
        if in_flight < self._lead_window and not core.stream_complete:  # the end drains it by design
            self._lead_window = in_flight
        return out

    def publish_diagnostics(self, final: bool = False, ok: bool = True) -> None:
        """Publish the stream's state and timing on ``/diagnostics`` (each diagnostics period, and once at the end).

        Args:
            final: The last report (the test has ended).
            ok: The test ended as it should (false: an error level).
        """
        core = self._core
        with self._lock:
            st = core.stats
            in_flight = core.sample_clock - core.samples_measured
            values: dict[str, float | int | str] = {
                'samples_sent': core.sample_clock, 'samples_measured': core.samples_measured,
                'blocks_sent': self._sent_blocks(), 'in_flight_samples': in_flight,
                'window_in_flight_min_samples': self._lead_window if self._lead_window < math.inf else math.nan,
                'stream_lead_samples': self._lead,
                'hold_lead_samples': self._hold_lead, 'underruns': st.underruns, 'disturbed_loads': st.disturbed,
                'repeats': st.repeats,
            }
            self._lead_window = math.inf
        values.update(loop_values(self.loop_stats, self._t_start, self._thread_cpu))
        lat = self.latency
        values.update({'latency_p50_s': lat.percentile(50.0), 'latency_p99_s': lat.percentile(99.0),
                       'latency_max_s': lat.max if lat.ticks else float('nan')})
        values['final'] = int(final)
        aborted = bool(core.abort_reason) or not ok
        level = ERROR if aborted else WARN if st.underruns else OK
        self.diag.publish('setpoint stream', level, f'{st.underruns} underruns reported by the actuator, '
                          f'{int(values["deadline_misses"])} late ticks, {in_flight} samples in flight', values)
