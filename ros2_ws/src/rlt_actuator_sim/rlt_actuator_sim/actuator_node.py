"""``actuator_node``: the actuator and specimen side as a ROS 2 lifecycle node.

Plays the blocks from ``rlt/setpoints`` on the hardware interface chosen by the ``hardware`` parameter
(``simulated``, or ``udp``: the bridge to an external real-time controller) and answers each on
``rlt/measurements`` (measured displacement, velocity and force per sample).

**Arming.** Nothing moves when the node merely starts: it is a managed (lifecycle) node. ``configure``
builds the hardware interface and checks its parameters; ``activate`` arms it (the hardware becomes
active at rest at its initial state; a controller still moving, or not at rest, refuses) and only then
subscribes to the setpoints. ``deactivate`` returns the specimen to rest and disarms. ``rlt run`` makes
the transitions; on a ROS install ``ros2 lifecycle set /actuator_node configure`` / ``activate`` do.

* Accelerated clock: each block is played when it arrives (the sample index is the only clock).
* Real-time clock with a controller that plays on its own clock (``hardware: udp``, ``bridge_mode: upload``):
  a forwarding thread uploads each checked block as it arrives and publishes the controller's feedback;
  the controller's queue is the look-ahead buffer (started once ``start_depth`` is uploaded).
* Real-time clock otherwise: blocks go into a look-ahead buffer (:class:`~rlt_actuator_sim.playback.Player`) and a
  dedicated thread plays one sample per tick of this node's own 1 kHz clock, on deadlines, measuring its
  lateness; an empty buffer holds the last command (an underrun, counted), and a stream that stays empty
  for ``starvation_limit`` makes the node return the specimen to its initial state and abort by itself.
  Playback timing, buffer depth and underruns go to ``/diagnostics``.

**Interlocks.** Every block is checked before it leaves the software (finite; stroke, velocity,
acceleration and jump limits, continued across blocks: :class:`~rlt_common.safety.LimitChecker`), every
measurement after it (finite; stroke and force limits). A violation, a refused command, the restart node's
heartbeat lost for ``heartbeat_timeout``, its (or any node's, in real time) ABORTED status, or the node
being stopped (Ctrl-C) makes a **controlled abort**: the command returns from where it is to the initial
state within ``abort_velocity`` and ``abort_acceleration`` (:class:`~rlt_common.safety.ReturnToRest`),
its commands and measurements are published on ``rlt/abort_setpoints`` and ``rlt/abort_measurements``, and
the status goes to ABORTED with the reason (exit code 1). A hardware that can no longer be commanded (a lost
controller) is told to return to rest on its own (``HardwareInterface.abort``).
"""

from __future__ import annotations

import copy
import gc
import math
import threading
import time
from collections import deque
from typing import Any

import numpy as np
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.task import Future

from rlt_actuator_sim.backends import create_hardware
from rlt_actuator_sim.hardware import HardwareInterface
from rlt_actuator_sim.params import PARAMETERS, ActuatorParams, check_abort_bounds
from rlt_actuator_sim.playback import Player, PlayerStats, end_outcome
from rlt_common import qos, topics
from rlt_common.convert import measurements_to_msg, setpoints_from_msg, setpoints_to_msg
from rlt_common.diagnostics import ERROR, OK, WARN, DiagnosticsPublisher
from rlt_common.errors import ProtocolError, RltError
from rlt_common.looptiming import LoopStats, loop_values, sleep_until
from rlt_common.modes import ClockMode
from rlt_common.ros import Heartbeats, PublicationLedger, StatusReporter, declare_parameters, run_node
from rlt_common.safety import LimitChecker, ReturnToRest, SafetyLimits
from rlt_common.stopping import ABORTING
from rlt_common.stream import Measurements, Phase, Setpoints
from rlt_common.timebase import seconds_to_samples
from rlt_msgs.msg import MeasurementBlock, SetpointBlock, TestStatus

NODE_NAME = 'actuator_node'


class ActuatorNode(LifecycleNode):
    """Actuator/damper node over one :class:`~rlt_actuator_sim.hardware.HardwareInterface`."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.p = p = ActuatorParams.from_values(declare_parameters(self, PARAMETERS))
        check_abort_bounds(p, NODE_NAME)
        self.realtime = p.clock is ClockMode.REALTIME
        self.Ts = p.sample_period
        self._hw: HardwareInterface | None = None  # from configure to cleanup
        self._limits: LimitChecker | None = None  # once armed
        self.armed = False
        self.forwarding = False
        self.done: Future = Future()
        self.exit_code = 0
        self.session = p.session
        self._stopping = ''
        self._exiting_now = False
        self._stream_abort = ''  # the restart node's cause, once its controlled stop has begun
        self.ledger = PublicationLedger(self, p.session, p.recorded)
        self.status = StatusReporter(self, '', p.clock, self.ledger)
        self.pub_meas = self.ledger.publisher(MeasurementBlock, topics.MEASUREMENTS, qos.stream(p.clock))
        self.pub_abort_sp = self.ledger.publisher(SetpointBlock, topics.ABORT_SETPOINTS, qos.RECORD)
        self.pub_abort = self.ledger.publisher(MeasurementBlock, topics.ABORT_MEASUREMENTS, qos.RECORD)
        self.sub_sp = None
        self.sub_status = self.ledger.subscription(TestStatus, topics.STATUS, self._on_status, qos.STATUS)
        self.heartbeats = Heartbeats(self, lambda: self.status.state, ('restart_node',), p.heartbeat_period,
                                     p.heartbeat_timeout, self._on_peer_lost, session=self.session)
        self._service_timer: Any = None  # rclpy Timer while armed
        self._thread: threading.Thread | None = None
        self.status.publish(TestStatus.STATE_STARTING, message='unconfigured: configure, then activate to arm')

    # -- lifecycle ----------------------------------------------------------------------------------

    @property
    def hardware(self) -> HardwareInterface | None:
        """The hardware, or None before configure and after cleanup."""
        return self._hw

    @property
    def hw(self) -> HardwareInterface:
        """The hardware, from configure to cleanup."""
        if self._hw is None:
            raise ProtocolError(f'{NODE_NAME}: no hardware: the node is not configured')
        return self._hw

    @property
    def limits(self) -> LimitChecker:
        """The interlocks, once armed."""
        if self._limits is None:
            raise ProtocolError(f'{NODE_NAME}: no limits: the node is not armed')
        return self._limits
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        p = self.p
        try:
            self._hw = create_hardware(p)
            lim = SafetyLimits(p.stroke_limit, p.velocity_limit, p.acceleration_limit, p.jump_limit,
                               p.force_limit, self.Ts)
        except RltError as exc:
            self._refuse(str(exc))
            return TransitionCallbackReturn.FAILURE
        self._safety = lim
        self.status.publish(TestStatus.STATE_STARTING, message=f'configured ({p.hardware} hardware): activate '
                                                                'to arm')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        p = self.p
        try:
            self.hw.activate()  # at rest at the initial state, or refused
        except RltError as exc:
            self._refuse(f'cannot arm: {exc}')
            return TransitionCallbackReturn.FAILURE
        self.armed = True
        self._limits = LimitChecker(self._safety, self.hw.initial_position)
        self._rest = ReturnToRest(self.hw.initial_position, p.abort_velocity, p.abort_acceleration, self.Ts)
        self.forwarding = self.realtime and self.hw.plays_on_own_clock
        if self.forwarding:
            self._start_forwarding()  # the controller's clock plays; its thread owns the link
        elif self.realtime:
            self._start_playback()
        if not self.forwarding:
            self._service_timer = self.create_timer(0.05, self._service)
        # Only this session's blocks are ever played: another run's (or a stale one's) are dropped unread.
        self.sub_sp = self.ledger.subscription(SetpointBlock, topics.SETPOINTS, self._on_setpoints,
                                               qos.stream(p.clock))
        self.status.publish(TestStatus.STATE_READY, message=f'armed: {p.hardware} hardware active, at rest at '
                                                            f'{self.hw.initial_position:.6g} m')
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._disarm('deactivated')
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._hw = None
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._disarm('shut down')
        return TransitionCallbackReturn.SUCCESS

    def _refuse(self, message: str) -> None:
        """A configuration or arming error: one line, ABORTED, exit code 2; nothing has moved."""
        self.get_logger().error(message)
        self.status.publish(TestStatus.STATE_ABORTED, message=message)
        self.exit_code = 2
        if not self.done.done():
            self.done.set_result(False)

    def _disarm(self, why: str) -> None:
        """Bring a test still under way to rest (controlled abort), then disarm the hardware."""
        if not self.armed:
            return
        if self.realtime and self._thread is not None and self._thread.is_alive():
            self._abort_playback(f'actuator_node {why}')
            self._thread.join(timeout=self._stop_time() + 2.0)
            self._stop.set()
            self._thread.join(timeout=1.0)
            if self.context.ok():
                self._check_outcome()  # the executor may not spin again: say how it ended now
        elif not self.done.done():
            self._safe_stop(f'actuator_node {why}')
        if self.sub_sp is not None:
            self.destroy_subscription(self.sub_sp)
            self.sub_sp = None
        if self._service_timer is not None:
            self.destroy_timer(self._service_timer)
            self._service_timer = None
        self._release()

    def _release(self) -> None:
        if self.armed and self._hw is not None:
            self.armed = False
            self.hw.deactivate()

    def _stop_time(self) -> float:
        """Upper bound of an abort profile's duration from anywhere in the stroke (s)."""
        p = self.p
        v, a = p.abort_velocity, p.abort_acceleration
        return (p.velocity_limit / a) + 2.0 * p.stroke_limit / v + 2.0 * v / a

    # -- setpoints ----------------------------------------------------------------------------------
    def _on_setpoints(self, msg: SetpointBlock) -> None:
        if self.done.done() or not self.armed:
            return
        sp = setpoints_from_msg(msg)
        if self.realtime:
            self._inbox.append(sp)
            self._first_block.set()
            return
        try:
            self.limits.check_setpoints(sp)
            m = self.hw.apply(sp)
        except RltError as exc:
            self._safe_stop(str(exc))
            return
        self.pub_meas.publish(measurements_to_msg(m, msg.header.stamp, session=self.session))
        try:
            self.limits.check_measurements(m.displacement, m.force, f'cycle {sp.cycle}, sample {sp.sample_index}')
        except RltError as exc:
            self._safe_stop(str(exc))
            return
        if msg.end_of_test:
            self._finish(*end_outcome(sp, f'{self.hw.samples_played} samples', self._stream_abort))

    def _on_status(self, msg: TestStatus) -> None:
        if msg.source == 'restart_node' and msg.message.startswith(ABORTING):
            self._stream_abort = msg.message[len(ABORTING):]
        if msg.state != TestStatus.STATE_ABORTED or msg.source == self.get_name() or self.done.done():
            return
        if not self.armed:
            return
        if self.realtime:
            # Do not play what is buffered: return to the initial state from here, now.
            self._abort_playback(f'{msg.source} aborted: {msg.message}')
        elif msg.source in ('restart_node', 'rlt_monitor', 'recorder_node'):
            # The restart node ended without an end-of-test block (it lost a peer, or a node died), or the
            # record failed (a test never goes on unrecorded): stop here.
            self._safe_stop(f'{msg.source} aborted: {msg.message}')

    def _on_peer_lost(self, peer: str, silence: float) -> None:
        if self.done.done() or not self.armed:
            return
        why = f'{peer} lost: no heartbeat for {silence:.2f} s (heartbeat_timeout {self.p.heartbeat_timeout} s)'
        if self.realtime:
            self._abort_playback(why)
        else:
            self._safe_stop(why)

    def _service(self) -> None:
        """Hardware housekeeping (a bridge's heartbeats); a lost hardware ends the test."""
        if self._hw is None or not self.armed or self.done.done():
            return
        try:
            self.hw.service()
        except RltError as exc:
            self.hw.abort()  # it can no longer be commanded: it returns to rest on its own
            if self.realtime:
                self._hw_failed = str(exc)
                self._abort_playback(str(exc))
            else:
                self._finish(False, f'{exc}; the controller returns the specimen to the initial state itself')

    def _safe_stop(self, reason: str) -> None:
        """Accelerated: play the bounded return to the initial state, publish it, and end ABORTED."""
        if self.done.done():
            return
        lim = self.limits
        note = 'specimen returned to the initial state and at rest'
        try:
            u = self._rest(lim.last_command, lim.before_last_command)
            sp = Setpoints(cycle=0, attempt=1, phase=Phase.RESET, sample_index=self.hw.samples_played, cycle_sample=0,
                           count=len(u), held=False, end_of_cycle=False, end_of_test=True, command=u)
            m = self.hw.apply(sp)
            self._publish_abort(m)
        except RltError as exc:
            self.hw.abort()
            note = f'the return to rest failed ({exc}); the hardware was told to return on its own'
        self._finish(False, f'{reason}; {note}')

    def _publish_abort(self, m: Measurements) -> None:
        """The return to rest after an abort, for the record: its commands and what was measured."""
        stamp = m.setpoints.sample_index * self.Ts
        self.pub_abort_sp.publish(setpoints_to_msg(m.setpoints, self.Ts, session=self.session))
        self.pub_abort.publish(measurements_to_msg(m, stamp, session=self.session))

    # -- real time: the playback clock ----------------------------------------------------------------
    def _start_playback(self) -> None:
        p, Ts = self.p, self.Ts
        # The player belongs to the playback thread alone. The executor hands it blocks through a deque
        # (append and popleft are atomic) and abort requests through one attribute: no lock, so a
        # playback clock running late, tick after tick, cannot keep the executor waiting for one
        # (Python's locks are not fair).
        self._inbox: deque[Setpoints] = deque()
        self._abort_request = ''
        self._hw_failed = ''
        self._snapshot = PlayerStats()
        self.player = Player(self.hw, seconds_to_samples(p.buffer_depth, Ts),
                             max(1, seconds_to_samples(p.starvation_limit, Ts)), self._rest)
        self.loop_stats = LoopStats(Ts, window=max(10, round(p.diagnostics_period / Ts)))  # one report's ticks
        self._first_block = threading.Event()
        self._outcome: tuple[bool, str] | None = None  # set by the playback thread, acted on by the executor
        # Fewest and most samples buffered since the last report (the end's drain excluded; inf: no tick).
        self._level_window = [math.inf, -math.inf]
        self._t_start = 0.0
        self._thread_cpu = 0.0
        self._abort_block: Measurements | None = None
        self.diag = DiagnosticsPublisher(self, self.ledger)
        self._diag_timer = self.create_timer(p.diagnostics_period, self._publish_diagnostics)
        self._outcome_timer = self.create_timer(0.02, self._check_outcome)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._playback, name='rlt-playback', daemon=True)
        self._thread.start()

    def _abort_playback(self, reason: str) -> None:
        """Ask the playback thread to abort (it acts at its next tick); the first reason wins."""
        if not self._abort_request:
            self._abort_request = reason
        self._first_block.set()  # a player that never started stops at once

    def _drain_inbox(self) -> None:
        """Playback thread: check arrived blocks and move them into the player, then apply an abort request."""
        player, inbox = self.player, self._inbox
        while inbox:
            sp = inbox.popleft()
            try:
                if not player.abort_reason:
                    self.limits.check_setpoints(sp)
                player.push(sp)
            except RltError as exc:
                player.abort(str(exc))
        if self._abort_request:
            player.abort(self._abort_request)

    def _playback(self) -> None:
        """1 kHz deadline loop: tick ``k`` at ``t0 + k Ts`` (late ticks run back to back, never skipped)."""
        Ts = self.Ts
        spin = self.p.loop_spin
        player, stats = self.player, self.loop_stats
        self._first_block.wait()
        # Start with a margin: once start_depth is buffered, or start_depth after the first block.
        start_level = seconds_to_samples(self.p.start_depth, Ts)
        t_first = time.monotonic()
        self._drain_inbox()
        while (player.stats.level < start_level and time.monotonic() - t_first < self.p.start_depth
               and not player.abort_reason and not self._stop.is_set()):
            time.sleep(Ts)
            self._drain_inbox()
        gc.freeze()  # what exists now is never collected again: gen-2 passes get short
        t0 = time.monotonic()
        self._t_start = t0
        k = 0
        level_window = self._level_window
        msg = MeasurementBlock(session=self.session)  # filled in place for every block: no allocation per block
        ramp: list[tuple[float, float, float, float]] = []
        ramp_start = -1
        while not self._stop.is_set():
            deadline = t0 + k * Ts
            wake = sleep_until(deadline, spin)
            stats.add(wake - deadline, wake)
            k += 1
            if self._inbox or self._abort_request:
                self._drain_inbox()
            aborting = bool(player.abort_reason) and not player.stopped
            if aborting and ramp_start < 0:
                ramp_start = self.hw.samples_played
            try:
                out = player.tick()
            except RltError as exc:
                # The hardware cannot be commanded any more (a lost controller): it returns on its own.
                self._hw_failed = self._hw_failed or str(exc)
                self.hw.abort()
                player.abort(str(exc))
                break
            if aborting:
                ramp.append(self.hw_last)
            level = player.stats.level
            stopped = player.stopped
            if k % 100 == 0 or stopped:
                self._snapshot = copy.copy(player.stats)  # what /diagnostics reads, from the executor
                if k % 1000 == 0:
                    self._thread_cpu = time.thread_time()  # this thread's CPU, for /diagnostics
            if level < level_window[0] and not player.draining:
                level_window[0] = level
            if level > level_window[1]:
                level_window[1] = level
            if out is not None:
                self.pub_meas.publish(measurements_to_msg(out, out.setpoints.sample_index * Ts, msg, self.session))
                if not player.abort_reason:
                    try:
                        self.limits.check_measurements(out.displacement, out.force,
                                                       f'sample {out.setpoints.sample_index}')
                    except RltError as exc:
                        player.abort(str(exc))
            if stopped:
                break
        st = player.stats
        self._snapshot = copy.copy(st)
        if ramp:
            u = np.array([r[0] for r in ramp])
            sp = Setpoints(cycle=0, attempt=1, phase=Phase.RESET, sample_index=ramp_start, cycle_sample=0,
                           count=len(ramp), held=False, end_of_cycle=False, end_of_test=True, command=u)
            arr = np.array([r[1:] for r in ramp])
            self._abort_block = Measurements(setpoints=sp, displacement=arr[:, 0].copy(), velocity=arr[:, 1].copy(),
                                             force=arr[:, 2].copy())
        if self._hw_failed:
            self._outcome = (False, f'{player.abort_reason or self._hw_failed}; the hardware was told to return to '
                                    f'the initial state on its own ({st.samples} samples played)')
        elif player.abort_reason:
            self._outcome = (False, f'{player.abort_reason}; specimen returned to the initial state and at rest '
                                    f'({st.samples} samples played, {st.underruns} underruns)')
        elif player.finished:
            self._outcome = end_outcome(player.end_block, f'{st.samples} samples ({st.underruns} underruns)',
                                        self._stream_abort)

    # -- real time on the controller's clock: forward the stream, collect the feedback ------------------
    def _start_forwarding(self) -> None:
        p, Ts = self.p, self.Ts
        self._inbox = deque()
        self._abort_request = ''
        self._hw_failed = ''
        self._outcome = None
        self._abort_block = None
        self._first_block = threading.Event()
        self._stop = threading.Event()
        self.loop_stats = LoopStats(Ts, window=max(10, round(p.diagnostics_period / Ts)))
        self._link = {'samples_played': 0, 'blocks_received': 0, 'underruns': 0, 'buffer_level_samples': 0,
                      'buffer_level_min_samples': math.inf, 'buffer_level_max_samples': 0}
        self._t_start = 0.0
        self._thread_cpu = 0.0
        self.diag = DiagnosticsPublisher(self, self.ledger)
        self._diag_timer = self.create_timer(p.diagnostics_period, self._publish_link_diagnostics)
        self._outcome_timer = self.create_timer(0.02, self._check_outcome)
        self._thread = threading.Thread(target=self._forward, name='rlt-forward', daemon=True)
        self._thread.start()

    def _forward(self) -> None:
        """Every tick: checked blocks to the controller as trajectories, its feedback back as measurements.
        The controller starts once ``start_depth`` is uploaded (or that long after the first block)."""
        Ts, hw, link, stats = self.Ts, self.hw, self._link, self.loop_stats
        start_level = seconds_to_samples(self.p.start_depth, Ts)
        reason, ok = '', False
        end_block: Setpoints | None = None
        try:
            while not self._first_block.wait(0.05):
                hw.poll()  # heartbeats both ways while armed and waiting for the stream
        except RltError as exc:
            reason = str(exc)
        t_first = time.monotonic()
        gc.freeze()
        t0 = time.monotonic()
        self._t_start = t0
        k, started, draining, msg = 0, False, False, MeasurementBlock(session=self.session)
        try:
            while not self._stop.is_set() and not reason:
                deadline = t0 + k * Ts
                wake = sleep_until(deadline, self.p.loop_spin)
                stats.add(wake - deadline, wake)
                k += 1
                if self._abort_request:
                    reason = self._abort_request
                    break
                while self._inbox:
                    sp = self._inbox.popleft()
                    self.limits.check_setpoints(sp)
                    hw.submit(sp)
                    link['blocks_received'] += 1
                    draining = draining or sp.end_of_test
                if not started and (hw.uploaded_ahead >= start_level
                                    or time.monotonic() - t_first >= self.p.start_depth):
                    hw.start()
                    started = True
                level = hw.uploaded_ahead
                link['buffer_level_samples'] = level
                if started and not draining:
                    link['buffer_level_min_samples'] = min(link['buffer_level_min_samples'], level)
                link['buffer_level_max_samples'] = max(link['buffer_level_max_samples'], level)
                for m in hw.poll():
                    link['samples_played'] += m.setpoints.count
                    link['underruns'] += m.underruns
                    self.pub_meas.publish(measurements_to_msg(m, m.setpoints.sample_index * Ts, msg, self.session))
                    self.limits.check_measurements(m.displacement, m.force, f'sample {m.setpoints.sample_index}')
                    if m.setpoints.end_of_test:
                        ok = True
                        end_block = m.setpoints
                        self._stop.set()
                if k % 1000 == 0:
                    self._thread_cpu = time.thread_time()
        except RltError as exc:
            reason = str(exc)
        if ok:
            self._outcome = end_outcome(end_block, f'{link["samples_played"]} samples played by the controller '
                                                    f'({link["underruns"]} blocks it held before)', self._stream_abort)
        else:
            hw.abort()  # the controller drops its queue and returns to the initial state on its own clock
            self._hw_failed = reason or 'actuator_node stopped'
            self._outcome = (False, f'{self._hw_failed}; the controller was told to return the specimen to the '
                                    'initial state on its own clock')

    def _publish_link_diagnostics(self) -> None:
        link = dict(self._link)
        st = getattr(self._hw, 'stats', None)  # the UDP bridge's link statistics
        values: dict[str, float | int | str] = {
            'clock': 'controller', 'samples_played': link['samples_played'], 'blocks_received':
            link['blocks_received'], 'underruns': link['underruns'], 'underrun_events': link['underruns'],
            'buffer_capacity_samples': seconds_to_samples(self.p.buffer_depth, self.Ts),
            'buffer_level_samples': link['buffer_level_samples'],
            'buffer_level_min_samples': _finite(link['buffer_level_min_samples']),
            'buffer_level_max_samples': link['buffer_level_max_samples'], 'inbox_blocks': len(self._inbox)}
        if st is not None:
            values.update({'datagrams_sent': st.sent, 'datagrams_received': st.received, 'resent': st.resent,
                           'timeouts': st.timeouts, 'duplicates': st.duplicates, 'reordered': st.reordered,
                           'sequence_gaps': st.seq_gaps, 'nacks': st.nacks, 'malformed': st.malformed,
                           'trajectories': st.trajectories})
        values.update(loop_values(self.loop_stats, self._t_start, self._thread_cpu))
        reason = self._hw_failed or self._abort_request
        level = ERROR if reason else WARN if link['underruns'] else OK
        self.diag.publish('playback', level, f'aborted: {reason}' if reason else
                          f'controller clock: {link["samples_played"]} samples back, {link["buffer_level_samples"]} '
                          'uploaded ahead', values)

    @property
    def hw_last(self) -> tuple[float, float, float, float]:
        """Playback thread: (command, measured d, v, f) of the latest tick, for the abort record."""
        return (self.player.last_command, *self.player.last_measurement)

    def _check_outcome(self) -> None:
        if self._outcome is not None and not self.done.done():
            (self._publish_link_diagnostics if self.forwarding else self._publish_diagnostics)()
            if self._abort_block is not None and self.context.ok():
                self._publish_abort(self._abort_block)
            self._finish(*self._outcome)

    def _publish_diagnostics(self) -> None:
        st = self._snapshot  # the playback thread's latest copy (at most 100 ticks old)
        values: dict[str, float | int | str] = {
            'samples_played': st.samples, 'ticks': st.ticks, 'blocks_received': st.blocks,
            'underruns': st.underruns, 'underrun_events': st.underrun_events,
            'longest_starvation_samples': st.longest_starvation,
            'buffer_capacity_samples': self.player.capacity, 'buffer_level_samples': st.level,
            'buffer_level_min_samples': st.level_min, 'buffer_level_max_samples': st.level_max,
            'window_buffer_level_min_samples': _finite(self._level_window[0]),
            'window_buffer_level_max_samples': _finite(self._level_window[1]),
            'arrival_level_min_samples': st.arrival_level_min,
            'inbox_blocks': len(self._inbox), 'command_m': self.player.last_command,
        }
        self._level_window[:] = [math.inf, -math.inf]
        reason = self.player.abort_reason or self._abort_request
        values.update(loop_values(self.loop_stats, self._t_start, self._thread_cpu))
        level = ERROR if reason else WARN if st.underruns else OK
        msg = (f'aborted: {reason}' if reason else
               f'{st.underruns} underruns, {int(values["deadline_misses"])} late ticks, buffer {st.level} samples')
        self.diag.publish('playback', level, msg, values)

    # -- stopping -------------------------------------------------------------------------------------
    def request_stop(self, reason: str) -> None:
        """Controlled stop (a signal, the supervisor's death): the specimen returns from where it is to the
        initial state within the abort bounds (on the playback thread in real time, at once when
        accelerated), that return is published on the abort topics, and the status says ABORTED with
        ``reason``; the node then ends whatever ``exit_on_finish`` says. Unarmed, nothing has moved: it
        only says so."""
        self._stopping = reason
        if self.done.done():
            return
        if self.status.state >= TestStatus.STATE_FINISHED:
            self.done.set_result(False)  # the test had ended (exit_on_finish false): just exit
            return
        if not self.armed:
            self._finish(False, f'{reason} before it was armed; nothing moved')
        elif self.forwarding:
            self._abort_playback(reason)  # the forwarding thread tells the controller to return to rest
        elif self.realtime:
            self._abort_playback(reason)
        else:
            self._safe_stop(reason)

    def stop_timeout(self) -> float:
        """Upper bound of :meth:`request_stop` (s): the return from anywhere in the stroke, and a margin."""
        return self._stop_time() + 5.0

    def exit_now(self, reason: str) -> None:
        """Exit without waiting: the hardware is told to return to rest on its own (a controller does so on its
        own clock; the simulated model is dropped with the process)."""
        self._stopping = self._stopping or reason
        self._exiting_now = True
        if self.realtime and self._thread is not None:
            self._abort_playback(reason)
            self._stop.set()
        if self._hw is not None and self.armed:
            self.hw.abort()

    def destroy_node(self) -> None:
        """Stop the playback clock; a test still running is first returned to the initial state (the
        abort runs on the playback thread, or here when accelerated), unless the node exits at once."""
        if self.armed and not self.done.done() and not self._exiting_now:
            self._disarm('stopped (interrupted)')
        self._release()
        self.heartbeats.stop()
        super().destroy_node()

    def _finish(self, ok: bool, message: str) -> None:
        if self.done.done():
            return
        self._release()
        self.status.publish(TestStatus.STATE_FINISHED if ok else TestStatus.STATE_ABORTED,
                            samples=self._hw.samples_played if self._hw is not None else 0, message=message)
        (self.get_logger().info if ok else self.get_logger().error)(message)
        self.exit_code = 0 if ok else 1
        self.heartbeats.stop()  # the last one says how it ended
        if self.p.exit_on_finish or not ok or self._stopping:
            self.done.set_result(ok)


def _finite(x: float) -> float:
    return x if math.isfinite(x) else math.nan


def arm(node: ActuatorNode) -> bool:
    """Configure and activate ``node`` in-process (what ``rlt run`` does over the lifecycle services)."""
    from rclpy.lifecycle import TransitionCallbackReturn as R
    return node.trigger_configure() == R.SUCCESS and node.trigger_activate() == R.SUCCESS


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rlt_actuator_sim actuator_node``."""
    return run_node(ActuatorNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())
