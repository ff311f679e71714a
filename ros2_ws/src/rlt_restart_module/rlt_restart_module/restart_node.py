"""``restart_node``: the restart-loading module as a ROS 2 node.

Buffers targets from ``rlt/target``, streams setpoint blocks on ``rlt/setpoints``, collects
``rlt/measurements``, judges repeatability and returns forces on ``rlt/restoring_force``. Publishes
``rlt/status`` and, in accelerated mode, ``/clock`` in test time.

Accelerated: blocks of ``block_size`` samples, at most ``stream_window`` unanswered (credit flow control:
a slow actuator slows the stream, nothing is dropped).

Real time: a dedicated thread (:mod:`rlt_restart_module.realtime_stream`) wakes on deadlines every
``stream_period`` (and at once when a target or a judgment makes new commands known) and keeps
``stream_lead`` of known commands in flight beyond the measurements received, ``hold_lead`` when it can only
hold; its lateness, the lead left and the setpoint-to-measurement latency go to ``/diagnostics``.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock

from rlt_common import qos, topics
from rlt_common.convert import from_time, measurements_from_msg, setpoints_to_msg, to_time
from rlt_common.errors import RltError
from rlt_common.looptiming import LoopStats
from rlt_common.modes import ClockMode
from rlt_common.ros import (
    Heartbeats,
    PublicationLedger,
    StatusReporter,
    command_service,
    declare_parameters,
    endpoints_matched,
    run_key,
    run_node,
)
from rlt_common.stopping import ABORTING, FOLLOWED
from rlt_common.stream import Setpoints
from rlt_msgs.msg import LoadingTarget, MeasurementBlock, RecordProgress, RestoringForce, SetpointBlock, TestStatus
from rlt_restart_module.core import CycleJudged, Event, ForceReady, TestEnded, config_from_params, make_core
from rlt_restart_module.events import WindowChecked
from rlt_restart_module.judgment import Decision
from rlt_restart_module.params import PARAMETERS, RestartParams
from rlt_restart_module.realtime_stream import RealtimeStream
from rlt_restart_module.resume import restore_file

NODE_NAME = 'restart_node'


class RestartNode(Node):
    """Restart-loading node (also runs the conventional RTHT with ``method: rtht``)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.p = p = RestartParams.from_values(declare_parameters(self, PARAMETERS))
        self.realtime = p.clock is ClockMode.REALTIME
        self.core = make_core(p.method, config_from_params(p), paced=self.realtime)
        if p.resume_file:  # rlt resume: the core as it was at the end of the last accepted cycle's reset
            restore_file(self.core, p.method.value, p.resume_file)
        self.Ts = p.sample_period
        self.done: Future = Future()
        self.exit_code = 0
        self._lock = threading.RLock()
        self._in_flight: dict[int, tuple[np.ndarray, float]] = {}  # first sample -> (command, send time)
        self._step = len(self.core.targets)  # a resumed test goes on from its last accepted step
        self._last_answer = time.monotonic()
        self._connected = False
        self.session = p.session
        self._stopping = ''

        self.ledger = PublicationLedger(self, p.session, p.recorded, run_key(self, p.key_file))
        self.status = StatusReporter(self, p.method, p.clock, self.ledger)
        self.pub_sp = self.ledger.publisher(SetpointBlock, topics.SETPOINTS, qos.stream(p.clock))
        self.pub_force = self.ledger.publisher(RestoringForce, topics.RESTORING_FORCE, qos.LOCKSTEP)
        self.pub_clock = self.ledger.publisher(Clock, topics.CLOCK, qos.CLOCK) if not self.realtime else None
        self.sub_target = self.ledger.subscription(LoadingTarget, topics.TARGET, self._on_target, qos.LOCKSTEP)
        self.sub_meas = self.ledger.subscription(MeasurementBlock, topics.MEASUREMENTS, self._on_measurements,
                                                 qos.stream(p.clock))
        self.sub_status = self.ledger.subscription(TestStatus, topics.STATUS, self._on_status, qos.STATUS)
        # Pacing by the recorder (accelerated mode only: a real-time stream must never wait).
        self._record_window = 0 if self.realtime else p.record_window
        self._sent_blocks = 0
        self._answered_blocks = 0
        self._recorded = (0, 0)  # setpoint and measurement blocks the recorder reports written
        self._record_wait_since: float | None = None
        if self._record_window:
            self.sub_progress = self.ledger.subscription(RecordProgress, topics.RECORD_PROGRESS, self._on_progress,
                                                         qos.PROGRESS)
        self._timer = self.create_timer(0.05, self._watchdog)
        self.srv_stop = command_service(self.ledger.fence, topics.STOP, self._on_stop)
        # A recorded run stops when its recorder dies or hangs: a test must never go on unrecorded.
        peers = ('numerical_node', 'actuator_node') + (('recorder_node',) if p.recorded else ())
        self.heartbeats = Heartbeats(self, lambda: self.status.state, peers, p.heartbeat_period,
                                     p.heartbeat_timeout, self._on_peer_lost, fence=self.ledger.fence)
        self.stream: RealtimeStream | None = None
        if self.realtime:
            self.stream = RealtimeStream(self, self.core, p, self._lock, self.done, self.ledger, self.pub_sp,
                                         self._enter, lambda: self._sent_blocks, NODE_NAME)
        self.status.publish(TestStatus.STATE_STARTING, message=f'{p.method}, {p.clock} clock')

    @property
    def loop_stats(self) -> LoopStats:
        """The real-time stream thread's timing (real time only)."""
        if self.stream is None:
            raise AttributeError('loop_stats: the stream runs in real time only')
        return self.stream.loop_stats

    @property
    def latency(self) -> LoopStats:
        """Send to measurement received, per block (real time only)."""
        if self.stream is None:
            raise AttributeError('latency: the stream runs in real time only')
        return self.stream.latency

    def _wake_stream(self) -> None:
        """In real time, send new commands now rather than at the next tick."""
        if self.stream is not None:
            self.stream.wake()

    # -- connections and watchdog ----------------------------------------------------------------
    def _watchdog(self) -> None:
        with self._lock:
            if self.done.done():
                return
            if not self._connected:
                if endpoints_matched(self, 'actuator_node', self.pub_sp, self.sub_meas):
                    self._connected = True
                    self._last_answer = time.monotonic()
                    self.status.publish(TestStatus.STATE_READY, message='actuator connected')
                    if self.stream is not None:
                        self.stream.start()
                    else:
                        self._pump()
                elif time.monotonic() - self._last_answer > self.p.peer_timeout:
                    self._end(False, f'actuator did not connect within peer_timeout = {self.p.peer_timeout} s')
                return
            waiting = bool(self._in_flight) or (self.realtime and not self.core.finished)
            if waiting and time.monotonic() - self._last_answer > self.p.peer_timeout:
                self._end(False, f'no measurements for {self.p.peer_timeout} s (peer_timeout); actuator lost')
            elif (self._record_wait_since is not None
                  and time.monotonic() - self._record_wait_since > self.p.peer_timeout):
                self._end(False, f'the recorder reported no progress for {self.p.peer_timeout} s (peer_timeout); '
                                 'stopped with the specimen at rest rather than test without a record')

    def _on_stop(self, requester: str = '') -> tuple[bool, str]:
        """Operator stop (``rlt/stop``, for a request proved with the run key): a controlled abort, the specimen
        returned to the initial state; ``(accepted, answer)``."""
        with self._lock:
            if self.done.done() or self.core.ended is not None:
                return False, 'the test has already ended'
            self.get_logger().warning(f'operator stop requested (rlt/stop) by {requester or "?"}')
            self._abort('operator stop (rlt/stop)')
            self._pump()
        self._wake_stream()
        return True, 'stopping: returning the specimen to the initial state'

    def request_stop(self, reason: str) -> None:
        """Controlled stop (a signal, the supervisor's death): as an operator stop, the bounded return to the
        initial state streamed and measured, then ABORTED with ``reason``; the node ends whatever
        ``exit_on_finish`` says."""
        with self._lock:
            self._stopping = reason
            if self.done.done():
                return
            if self.core.finished or self.status.state >= TestStatus.STATE_FINISHED:
                self.done.set_result(False)  # it had ended already (exit_on_finish false): just exit
                return
            if not self._connected or self.core.ended is not None:
                self._end(False, reason if self._connected else f'{reason} before the actuator connected')
                return
            self.get_logger().warning(f'{reason}: returning the specimen to the initial state')
            self._abort(reason)
            self._stop_pacing()  # the return to rest waits for nothing
            self._pump()
        self._wake_stream()

    def stop_timeout(self) -> float:
        """Upper bound of :meth:`request_stop` (s): the streamed return, or the actuator's own abort, or the
        heartbeat watch of a silent actuator."""
        p = self.p
        ramp = 2.0 * p.stroke_limit / p.abort_velocity + 2.0 * p.abort_velocity / p.abort_acceleration
        return ramp + p.heartbeat_timeout + p.stream_lead + 5.0

    def exit_now(self, reason: str) -> None:
        """Exit without waiting; the actuator side returns to rest on its own watch."""
        self._stopping = self._stopping or reason

    def _on_peer_lost(self, peer: str, silence: float) -> None:
        why = self.heartbeats.lost_text(peer, silence)
        with self._lock:
            if self.done.done() or self.core.finished:
                return
            if peer == 'recorder_node':
                self._stop_pacing()
            if peer == 'actuator_node':
                # Nothing can be played any more; the actuator side returns to rest on its own watch.
                self._abort(why)
                self._end(False, why)
                return
            self._abort(why)
            self._pump()
        self._wake_stream()

    def destroy_node(self) -> None:
        """A test still under way when the node is stopped (Ctrl-C) is declared ABORTED first, so the actuator
        returns the specimen to rest at once."""
        if not self.done.done() and self._connected and not self.core.finished and self.context.ok():
            with self._lock:
                self._abort('restart_node stopped (interrupted)')
                self._end(False, 'restart_node stopped (interrupted)')
            self.status.wait_acked(1.0)
        if self.stream is not None:
            self.stream.close()  # it publishes: never while the node is destroyed under it
        self.heartbeats.stop()
        super().destroy_node()

    def _on_status(self, msg: TestStatus) -> None:
        if msg.source == self.get_name() or msg.state != TestStatus.STATE_ABORTED:
            return
        with self._lock:
            if self.core.finished or self.done.done():
                return
            if not self._connected:
                self._end(False, f'{msg.source} aborted before the test started: {msg.message}')
                return
            if msg.source == 'actuator_node' and msg.message.startswith(FOLLOWED):
                return  # it played this node's own return to its end: the end block's measurement ends the test
            if msg.source == 'actuator_node':
                # The actuator refused a command and holds; it will answer nothing more.
                self._end(False, f'actuator aborted: {msg.message}')
            else:
                if msg.source == 'recorder_node':
                    self._stop_pacing()  # the record is gone: the return to rest must not wait for it
                self._abort(f'{msg.source} aborted: {msg.message}')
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
                self._abort(str(exc))
            if self.status.state != TestStatus.STATE_RUNNING and not self.core.abort_reason:
                self.status.publish(TestStatus.STATE_RUNNING, total_steps=msg.total_steps, message='loading')
            self._pump()
        self._wake_stream()  # new commands may be known: send them now rather than at the next tick

    # -- accelerated stream -------------------------------------------------------------------------
    def _enter(self, sp: Setpoints) -> None:
        """Count a block sent and enter it in flight (the caller holds the lock)."""
        self._sent_blocks += 1
        self._in_flight[sp.sample_index] = (sp.command, time.monotonic())

    def _send(self, sp: Setpoints) -> None:
        self._enter(sp)
        self.pub_sp.publish(setpoints_to_msg(sp, self.Ts, session=self.session))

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

    def _stop_pacing(self) -> None:
        """Stop waiting for the recorder (it failed, or the test is being stopped)."""
        self._record_window = 0
        self._record_wait_since = None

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
        while len(self._in_flight) < self.p.stream_window and self._record_allows():
            sp = self.core.next_block(self.p.block_size)
            if sp is None:
                break
            self._send(sp)
            sent = True
        if sent and self.pub_clock is not None:  # test time only moves when samples are sent
            c = Clock()
            c.clock = to_time(self.core.test_time)
            self.pub_clock.publish(c)

    def _on_measurements(self, msg: MeasurementBlock) -> None:
        events: list[Event] = []
        with self._lock:
            if self.done.done():
                return
            now = time.monotonic()
            self._last_answer = now
            self._answered_blocks += 1
            command, t_sent = self._in_flight.pop(msg.sample_index, (None, now))
            if self.stream is not None:
                self.stream.latency.add(now - t_sent)
            try:
                events = self.core.on_measurements(measurements_from_msg(msg, command))
            except RltError as exc:
                self._end(False, str(exc))
                return
            for ev in events:
                self._handle(ev)
            self._pump()
        if events:
            self._wake_stream()

    def _handle(self, ev: object) -> None:
        if isinstance(ev, ForceReady):
            m = RestoringForce()
            m.session = self.session
            m.header.stamp = to_time(ev.test_time)
            m.step, m.force, m.displacement, m.velocity, m.command = (ev.step, ev.force, ev.displacement,
                                                                      ev.velocity, ev.command)
            m.attempts, m.repeatability_error, m.flagged = ev.attempts, ev.repeatability_error, ev.flagged
            m.window, m.window_check_error, m.window_checks_failed = (ev.window, ev.window_check_error,
                                                                      ev.window_checks_failed)
            m.repeats = ev.repeats
            for k, v in self.core.compensation_fields(ev).items():
                setattr(m, k, v)
            self.pub_force.publish(m)
            self._step = ev.step
            if ev.step % 100 == 0 or ev.step == self.core.total_steps:
                self.status.publish(TestStatus.STATE_RUNNING, step=ev.step, total_steps=self.core.total_steps or 0,
                                    cycle=ev.step, attempt=ev.attempts, samples=self.core.sample_clock,
                                    test_time=ev.test_time, message='loading')
        elif isinstance(ev, CycleJudged):
            if ev.replay:
                self.get_logger().info(f'cycle {ev.cycle} attempt {ev.attempt}: the compensator changed the commands; '
                                       'the load is played again before it is judged')
            elif ev.decision is not Decision.ACCEPT:
                why = f'load paused {ev.underruns} samples by underruns' if ev.underruns else \
                    f'repeatability error {ev.error:.4g}'
                self.get_logger().warning(f'cycle {ev.cycle} attempt {ev.attempt}: {why} -> {ev.decision.value}')
        elif isinstance(ev, WindowChecked):
            log = self.get_logger().info if ev.passed else self.get_logger().warning
            longer = f'{ev.check_window:g} s' if ev.check_window else 'a full restart'
            log(f'cycle {ev.cycle}: window check, W = {ev.window:g} s against {longer}: force error {ev.error:.3g}'
                + ('' if ev.passed else f' -> the window is now {longer}'))
        elif isinstance(ev, TestEnded):
            self._end(not ev.aborted, ev.reason or f'{self._step} steps loaded; specimen at rest')

    def _abort(self, reason: str) -> None:
        """The core's controlled stop (:meth:`StreamCore.abort`), announced once as it begins: a RUNNING status
        :data:`~rlt_common.stopping.ABORTING` the cause, which the actuator names when it has played the
        streamed return to its end. The caller holds the lock."""
        first = not self.core.abort_reason and self.core.ended is None
        self.core.abort(reason)
        if first and self.status.state < TestStatus.STATE_FINISHED:
            self.status.publish(TestStatus.STATE_RUNNING, step=self._step, total_steps=self.core.total_steps or 0,
                                samples=self.core.stats.samples, test_time=self.core.test_time,
                                message=f'{ABORTING}{self.core.abort_reason}')

    def _end(self, ok: bool, message: str) -> None:
        if self.done.done():
            return
        state = TestStatus.STATE_FINISHED if ok else TestStatus.STATE_ABORTED
        st = self.core.stats
        if self.stream is not None:
            self.stream.publish_diagnostics(final=True, ok=ok)
        extra = f', {st.underruns} underruns, {st.disturbed} disturbed loads' if self.realtime else ''
        self.status.publish(state, step=self._step, total_steps=self.core.total_steps or 0, samples=st.samples,
                            test_time=self.core.test_time,
                            message=f'{message} ({st.samples} samples, {st.attempts} loadings, {st.repeats} repeats'
                                    f'{extra})')
        (self.get_logger().info if ok else self.get_logger().error)(message)
        self.exit_code = 0 if ok else 1
        self.heartbeats.stop()  # the last one says how it ended
        if self.p.exit_on_finish or self._stopping:
            self.done.set_result(ok)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rlt_restart_module restart_node``."""
    return run_node(RestartNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())
