"""``actuator_node``: the actuator and specimen side as a ROS 2 node.

Plays the blocks from ``rlt/setpoints`` on the hardware interface chosen by the ``hardware`` parameter
and answers each on ``rlt/measurements`` (measured displacement, velocity and force per sample).

* Accelerated clock: each block is played when it arrives (the sample index is the only clock).
* Real-time clock: blocks go into a look-ahead buffer (:class:`~rlt_actuator_sim.playback.Player`) and a
  dedicated thread plays one sample per tick of this node's own 1 kHz clock, on deadlines, measuring its
  lateness; an empty buffer holds the last command (an underrun, counted), and a stream that stays empty
  for ``starvation_limit`` makes the node return the specimen to its initial state and abort by itself.
  Playback timing, buffer depth and underruns go to ``/diagnostics``.

A command the hardware refuses (not finite, beyond the stroke, out of sequence) stops the node with the
specimen at rest (held where it is when accelerated; ramped back to the initial state in real time), and
an ABORTED status naming the problem. So does an ABORTED status of another node in real time.
"""

from __future__ import annotations

import copy
import gc
import math
import threading
import time
from collections import deque

from rclpy.node import Node
from rclpy.task import Future
from rlt_msgs.msg import MeasurementBlock, SetpointBlock, TestStatus

from rlt_actuator_sim.hardware import create_hardware
from rlt_actuator_sim.params import PARAMETERS
from rlt_actuator_sim.playback import Player, PlayerStats
from rlt_common import qos, topics
from rlt_common.convert import measurements_to_msg, setpoints_from_msg
from rlt_common.diagnostics import ERROR, OK, WARN, DiagnosticsPublisher
from rlt_common.errors import RltError
from rlt_common.looptiming import LoopStats, encode_histogram, sleep_until
from rlt_common.ros import PublicationLedger, StatusReporter, declare_parameters, run_node
from rlt_common.stream import Setpoints
from rlt_common.timebase import seconds_to_samples

NODE_NAME = 'actuator_node'


class ActuatorNode(Node):
    """Actuator/damper node over one :class:`~rlt_actuator_sim.hardware.HardwareInterface`."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.p = declare_parameters(self, PARAMETERS)
        p = self.p
        self.hw = create_hardware(p)
        self.realtime = p['clock'] == 'realtime'
        self.done: Future = Future()
        self.exit_code = 0
        self.ledger = PublicationLedger(self)
        self.status = StatusReporter(self, '', p['clock'], self.ledger)
        self.pub_meas = self.ledger.publisher(MeasurementBlock, topics.MEASUREMENTS, qos.stream(p['clock']))
        self.sub_sp = self.create_subscription(SetpointBlock, topics.SETPOINTS, self._on_setpoints,
                                               qos.stream(p['clock']))
        self.sub_status = self.create_subscription(TestStatus, topics.STATUS, self._on_status, qos.STATUS)
        self.hw.activate()
        if self.realtime:
            Ts = p['sample_period']
            # The player belongs to the playback thread alone. The executor hands it blocks through a deque
            # (append and popleft are atomic) and abort requests through one attribute: no lock, so a
            # playback clock running late, tick after tick, cannot keep the executor waiting for one
            # (Python's locks are not fair).
            self._inbox: deque[Setpoints] = deque()
            self._abort_request = ''
            self._snapshot = PlayerStats()
            self.player = Player(self.hw, seconds_to_samples(p['buffer_depth'], Ts),
                                 max(1, seconds_to_samples(p['starvation_limit'], Ts)),
                                 max(1, seconds_to_samples(p['abort_ramp_duration'], Ts)))
            self.loop_stats = LoopStats(Ts, window=max(10, round(p['diagnostics_period'] / Ts)))  # one report's ticks
            self._first_block = threading.Event()
            self._outcome: tuple[bool, str] | None = None  # set by the playback thread, acted on by the executor
            # Fewest and most samples buffered since the last report (the end's drain excluded; inf: no tick).
            self._level_window = [math.inf, -math.inf]
            self._t_start = 0.0
            self._thread_cpu = 0.0
            self.diag = DiagnosticsPublisher(self, self.ledger)
            self._diag_timer = self.create_timer(p['diagnostics_period'], self._publish_diagnostics)
            self._outcome_timer = self.create_timer(0.02, self._check_outcome)
            self._stop = threading.Event()
            self._thread = threading.Thread(target=self._playback, name='rlt-playback', daemon=True)
            self._thread.start()
        self.status.publish(TestStatus.STATE_READY, message=f'{p["hardware"]} hardware active, at rest')

    # -- accelerated: play on arrival ---------------------------------------------------------------
    def _on_setpoints(self, msg: SetpointBlock) -> None:
        if self.done.done():
            return
        if self.realtime:
            self._inbox.append(setpoints_from_msg(msg))
            self._first_block.set()
            return
        try:
            m = self.hw.apply(setpoints_from_msg(msg))
        except RltError as exc:
            self._finish(False, str(exc))
            return
        self.pub_meas.publish(measurements_to_msg(m, msg.header.stamp))
        if msg.end_of_test:
            self._finish(True, f'end of test after {self.hw.samples_played} samples; specimen at rest')

    def _on_status(self, msg: TestStatus) -> None:
        if msg.state != TestStatus.STATE_ABORTED or msg.source == self.get_name() or self.done.done():
            return
        if self.realtime:
            # Do not play what is buffered: return to the initial state from here, now.
            self._abort_playback(f'{msg.source} aborted: {msg.message}')
        elif msg.source == 'restart_node':
            # The restart node ended without an end-of-test block (e.g. it lost a peer): stop too.
            self._finish(False, f'restart_node aborted: {msg.message}')

    # -- real time: the playback clock ----------------------------------------------------------------
    def _abort_playback(self, reason: str) -> None:
        """Ask the playback thread to abort (it acts at its next tick); the first reason wins."""
        if not self._abort_request:
            self._abort_request = reason
        self._first_block.set()  # a player that never started stops at once

    def _drain_inbox(self) -> None:
        """Playback thread: move arrived blocks into the player, then apply an abort request."""
        player, inbox = self.player, self._inbox
        while inbox:
            try:
                player.push(inbox.popleft())
            except RltError as exc:
                player.abort(str(exc))
        if self._abort_request:
            player.abort(self._abort_request)

    def _playback(self) -> None:
        """1 kHz deadline loop: tick ``k`` at ``t0 + k Ts`` (late ticks run back to back, never skipped)."""
        Ts = self.p['sample_period']
        spin = self.p['loop_spin']
        player, stats = self.player, self.loop_stats
        self._first_block.wait()
        # Start with a margin: once start_depth is buffered, or start_depth after the first block.
        start_level = seconds_to_samples(self.p['start_depth'], Ts)
        t_first = time.monotonic()
        self._drain_inbox()
        while (player.stats.level < start_level and time.monotonic() - t_first < self.p['start_depth']
               and not player.abort_reason and not self._stop.is_set()):
            time.sleep(Ts)
            self._drain_inbox()
        gc.freeze()  # what exists now is never collected again: gen-2 passes get short
        t0 = time.monotonic()
        self._t_start = t0
        k = 0
        level_window = self._level_window
        msg = MeasurementBlock()  # filled in place for every block: no message allocation per block
        while not self._stop.is_set():
            deadline = t0 + k * Ts
            wake = sleep_until(deadline, spin)
            stats.add(wake - deadline, wake)
            k += 1
            if self._inbox or self._abort_request:
                self._drain_inbox()
            out = player.tick()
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
                self.pub_meas.publish(measurements_to_msg(out, out.setpoints.sample_index * Ts, msg))
            if stopped:
                break
        st = player.stats
        self._snapshot = copy.copy(st)
        if player.abort_reason:
            self._outcome = (False, f'{player.abort_reason}; specimen returned to the initial state and at rest '
                                    f'({st.samples} samples played, {st.underruns} underruns)')
        elif player.finished:
            self._outcome = (True, f'end of test after {st.samples} samples ({st.underruns} underruns); specimen at '
                                   'rest')

    def _check_outcome(self) -> None:
        if self._outcome is not None and not self.done.done():
            self._publish_diagnostics()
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
        values.update(self.loop_stats.summary())
        values['deadline_misses'] = values.pop('misses')
        values['elapsed_s'] = time.monotonic() - self._t_start if self._t_start else 0.0
        values['thread_cpu_s'] = self._thread_cpu
        values['process_cpu_s'] = time.process_time()
        values['lateness_histogram'] = encode_histogram(self.loop_stats.hist)
        level = ERROR if reason else WARN if st.underruns else OK
        msg = (f'aborted: {reason}' if reason else
               f'{st.underruns} underruns, {int(values["deadline_misses"])} late ticks, buffer {st.level} samples')
        self.diag.publish('playback', level, msg, values)

    def destroy_node(self) -> None:
        """Stop the playback clock; a test still running is first returned to the initial state (the
        abort ramp runs on the playback thread, publishing nothing, so it works after a shutdown too)."""
        if self.realtime and self._thread.is_alive():
            self._abort_playback('actuator_node stopped (interrupted)')
            self._thread.join(timeout=self.p['abort_ramp_duration'] + 2.0)
            self._stop.set()
            self._thread.join(timeout=1.0)
        super().destroy_node()

    def _finish(self, ok: bool, message: str) -> None:
        if self.done.done():
            return
        self.hw.deactivate()
        self.status.publish(TestStatus.STATE_FINISHED if ok else TestStatus.STATE_ABORTED,
                            samples=self.hw.samples_played, message=message)
        (self.get_logger().info if ok else self.get_logger().error)(message)
        self.exit_code = 0 if ok else 1
        if self.p['exit_on_finish'] or not ok:
            self.done.set_result(ok)


def _finite(x: float) -> float:
    return x if math.isfinite(x) else math.nan


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rlt_actuator_sim actuator_node``."""
    return run_node(ActuatorNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())
