"""``restart_node``: the restart-loading module as a ROS 2 node.

Buffers targets from ``rlt/target``, streams setpoint blocks on ``rlt/setpoints``, collects
``rlt/measurements``, judges repeatability and returns forces on ``rlt/restoring_force``. Publishes
``rlt/status`` and, in accelerated mode, ``/clock`` in test time.

Accelerated: blocks of ``block_size`` samples, at most ``stream_window`` unanswered (credit flow control:
a slow actuator slows the stream, nothing is dropped). Realtime: one sample per block from a dedicated
thread paced by the wall clock at the sample period.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from rlt_msgs.msg import LoadingTarget, MeasurementBlock, RecordProgress, RestoringForce, SetpointBlock, TestStatus

from rlt_common import qos, topics
from rlt_common.convert import from_time, measurements_from_msg, setpoints_to_msg, to_time
from rlt_common.errors import RltError
from rlt_common.ros import PublicationLedger, StatusReporter, declare_parameters, run_node
from rlt_common.stream import Setpoints
from rlt_restart_module.core import CycleJudged, ForceReady, TestEnded, config_from_params, make_core
from rlt_restart_module.judgment import Decision
from rlt_restart_module.params import PARAMETERS

NODE_NAME = 'restart_node'


class RestartNode(Node):
    """Restart-loading node (also runs the conventional RTHT with ``method: rtht``)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.p = declare_parameters(self, PARAMETERS)
        p = self.p
        self.realtime = p['clock'] == 'realtime'
        self.core = make_core(p['method'], config_from_params(p), paced=self.realtime)
        self.Ts = p['sample_period']
        self.done: Future = Future()
        self.exit_code = 0
        self._lock = threading.RLock()
        self._in_flight: dict[int, np.ndarray] = {}  # first sample index -> command, awaiting measurements
        self._step = 0
        self._last_answer = time.monotonic()
        self._connected = False
        self._thread: threading.Thread | None = None

        self.ledger = PublicationLedger(self)
        self.status = StatusReporter(self, p['method'], p['clock'], self.ledger)
        self.pub_sp = self.ledger.publisher(SetpointBlock, topics.SETPOINTS, qos.stream(p['clock']))
        self.pub_force = self.ledger.publisher(RestoringForce, topics.RESTORING_FORCE, qos.LOCKSTEP)
        self.pub_clock = self.ledger.publisher(Clock, topics.CLOCK, qos.CLOCK) if not self.realtime else None
        self.sub_target = self.create_subscription(LoadingTarget, topics.TARGET, self._on_target, qos.LOCKSTEP)
        self.sub_meas = self.create_subscription(MeasurementBlock, topics.MEASUREMENTS, self._on_measurements,
                                                 qos.stream(p['clock']))
        self.sub_status = self.create_subscription(TestStatus, topics.STATUS, self._on_status, qos.STATUS)
        # Pacing by the recorder (accelerated mode only: a real-time stream must never wait).
        self._record_window = 0 if self.realtime else p['record_window']
        self._sent_blocks = 0
        self._answered_blocks = 0
        self._recorded = (0, 0)  # setpoint and measurement blocks the recorder reports written
        self._record_wait_since: float | None = None
        if self._record_window:
            self.sub_progress = self.create_subscription(RecordProgress, topics.RECORD_PROGRESS, self._on_progress,
                                                         qos.PROGRESS)
        self._timer = self.create_timer(0.05, self._watchdog)
        self.status.publish(TestStatus.STATE_STARTING, message=f'{p["method"]}, {p["clock"]} clock')

    # -- connections and watchdog ----------------------------------------------------------------
    def _peer_connected(self) -> bool:
        return self.pub_sp.get_subscription_count() > 0 and self.sub_meas.get_publisher_count() > 0

    def _watchdog(self) -> None:
        with self._lock:
            if self.done.done():
                return
            if not self._connected:
                if self._peer_connected():
                    self._connected = True
                    self._last_answer = time.monotonic()
                    self.status.publish(TestStatus.STATE_READY, message='actuator connected')
                    if self.realtime:
                        self._thread = threading.Thread(target=self._stream_realtime, name='rlt-stream', daemon=True)
                        self._thread.start()
                    else:
                        self._pump()
                elif time.monotonic() - self._last_answer > self.p['peer_timeout']:
                    self._end(False, f'actuator did not connect within peer_timeout = {self.p["peer_timeout"]} s')
                return
            waiting = bool(self._in_flight) or (self.realtime and not self.core.finished)
            if waiting and time.monotonic() - self._last_answer > self.p['peer_timeout']:
                self._end(False, f'no measurements for {self.p["peer_timeout"]} s (peer_timeout); actuator lost')
            elif (self._record_wait_since is not None
                  and time.monotonic() - self._record_wait_since > self.p['peer_timeout']):
                self._end(False, f'the recorder reported no progress for {self.p["peer_timeout"]} s (peer_timeout); '
                                 'stopped with the specimen at rest rather than test without a record')

    def _on_status(self, msg: TestStatus) -> None:
        if msg.source == self.get_name() or msg.state != TestStatus.STATE_ABORTED:
            return
        with self._lock:
            if self.core.finished or self.done.done():
                return
            if msg.source == 'actuator_node':
                # The actuator refused a command and holds; it will answer nothing more.
                self._end(False, f'actuator aborted: {msg.message}')
            else:
                self.core.abort(f'{msg.source} aborted: {msg.message}')
                self._pump()

    # -- targets ----------------------------------------------------------------------------------
    def _on_target(self, msg: LoadingTarget) -> None:
        with self._lock:
            if self.done.done() or self.core.ended is not None:
                return
            try:
                self.core.add_target(msg.step, msg.displacement, from_time(msg.header.stamp), msg.total_steps)
            except RltError as exc:
                self.get_logger().error(str(exc))
                self.core.abort(str(exc))
            if self.status.state != TestStatus.STATE_RUNNING and not self.core.abort_reason:
                self.status.publish(TestStatus.STATE_RUNNING, total_steps=msg.total_steps, message='loading')
            self._pump()

    # -- accelerated stream -------------------------------------------------------------------------
    def _send(self, sp: Setpoints) -> None:
        self._sent_blocks += 1
        self._in_flight[sp.sample_index] = sp.command
        self.pub_sp.publish(setpoints_to_msg(sp, self.Ts))

    def _record_allows(self) -> bool:
        """The recorder is at most ``record_window`` blocks behind on both streams (always true without one)."""
        if not self._record_window:
            return True
        sp, me = self._recorded
        ok = (self._sent_blocks - sp < self._record_window and self._answered_blocks - me < self._record_window)
        if ok:
            self._record_wait_since = None
        elif self._record_wait_since is None:
            self._record_wait_since = time.monotonic()
        return ok

    def _on_progress(self, msg: RecordProgress) -> None:
        got = dict(zip(msg.topics, msg.recorded))
        with self._lock:
            self._recorded = (int(got.get(self.pub_sp.topic_name, 0)), int(got.get(self.sub_meas.topic_name, 0)))
            if not self.done.done():
                self._pump()

    def _pump(self) -> None:
        if self.realtime or not self._connected:
            return
        sent = False
        while len(self._in_flight) < self.p['stream_window'] and self._record_allows():
            sp = self.core.next_block(self.p['block_size'])
            if sp is None:
                break
            self._send(sp)
            sent = True
        if sent and self.pub_clock is not None:  # test time only moves when samples are sent
            c = Clock()
            c.clock = to_time(self.core.test_time)
            self.pub_clock.publish(c)

    def _on_measurements(self, msg: MeasurementBlock) -> None:
        with self._lock:
            if self.done.done():
                return
            self._last_answer = time.monotonic()
            self._answered_blocks += 1
            command = self._in_flight.pop(msg.sample_index, None)
            try:
                events = self.core.on_measurements(measurements_from_msg(msg, command))
            except RltError as exc:
                self._end(False, str(exc))
                return
            for ev in events:
                self._handle(ev)
            self._pump()

    def _handle(self, ev: object) -> None:
        if isinstance(ev, ForceReady):
            m = RestoringForce()
            m.header.stamp = to_time(ev.test_time)
            m.step, m.force, m.displacement, m.velocity, m.command = (ev.step, ev.force, ev.displacement,
                                                                      ev.velocity, ev.command)
            m.attempts, m.repeatability_error, m.flagged = ev.attempts, ev.repeatability_error, ev.flagged
            self.pub_force.publish(m)
            self._step = ev.step
            if ev.step % 100 == 0 or ev.step == self.core.total_steps:
                self.status.publish(TestStatus.STATE_RUNNING, step=ev.step, total_steps=self.core.total_steps or 0,
                                    cycle=ev.step, attempt=ev.attempts, samples=self.core.sample_clock,
                                    test_time=ev.test_time, message='loading')
        elif isinstance(ev, CycleJudged):
            if ev.decision is not Decision.ACCEPT:
                self.get_logger().warning(f'cycle {ev.cycle} attempt {ev.attempt}: repeatability error '
                                          f'{ev.error:.4g} -> {ev.decision.value}')
        elif isinstance(ev, TestEnded):
            self._end(not ev.aborted, ev.reason or f'{self._step} steps loaded; specimen at rest')

    def _end(self, ok: bool, message: str) -> None:
        if self.done.done():
            return
        state = TestStatus.STATE_FINISHED if ok else TestStatus.STATE_ABORTED
        st = self.core.stats
        self.status.publish(state, step=self._step, total_steps=self.core.total_steps or 0, samples=st.samples,
                            test_time=self.core.test_time,
                            message=f'{message} ({st.samples} samples, {st.attempts} loadings, {st.repeats} repeats)')
        (self.get_logger().info if ok else self.get_logger().error)(message)
        self.exit_code = 0 if ok else 1
        if self.p['exit_on_finish']:
            self.done.set_result(ok)

    # -- real-time stream ---------------------------------------------------------------------------
    def _stream_realtime(self) -> None:
        """Publish one sample per period, on deadlines (no drift: next = start + k Ts)."""
        t_start = time.monotonic()
        k = 0
        while rclpy.ok() and not self.done.done():
            with self._lock:
                if self.core.finished:
                    return
                sp = self.core.next_block(1)
                if sp is not None:
                    self._send(sp)
            k += 1
            delay = t_start + k * self.Ts - time.monotonic()
            if delay > 0:
                time.sleep(delay)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rlt_restart_module restart_node``."""
    return run_node(RestartNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())
