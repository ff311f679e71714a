"""The real-time driver on a controller's clock: checked blocks are forwarded to the controller as they arrive,
and its feedback is published as it comes (a :class:`~rlt_actuator_sim.hardware.QueuedHardware`: the bridge's
``upload`` mode).

The controller's queue is the look-ahead buffer: it starts once ``start_depth`` is uploaded (or that long after
the first block). The loop thread owns the link: it also keeps both watchdogs fed while waiting for the stream.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable

from rlt_actuator_sim.driver import ERROR, OK, WARN, Diagnosis, Emit, ThreadedDriver
from rlt_actuator_sim.hardware import QueuedHardware
from rlt_actuator_sim.params import ActuatorParams
from rlt_actuator_sim.playback import end_outcome
from rlt_common.errors import RltError
from rlt_common.looptiming import loop_values, sleep_until
from rlt_common.safety import LimitChecker, ReturnToRest
from rlt_common.stream import Setpoints
from rlt_common.timebase import seconds_to_samples


class ForwardDriver(ThreadedDriver):
    """Forwarding to a controller's clock (arguments: :class:`~rlt_actuator_sim.driver.Driver`; ``hw`` queues)."""

    thread_name = 'rlt-forward'

    def __init__(self, hw: QueuedHardware, limits: LimitChecker, rest: ReturnToRest, p: ActuatorParams,
                 emit: Emit, cause: Callable[[], str]) -> None:
        super().__init__(hw, limits, rest, p, emit, cause)
        self.queued = hw
        self.link: dict[str, float] = {'samples_played': 0, 'blocks_received': 0, 'underruns': 0,
                                       'buffer_level_samples': 0, 'buffer_level_min_samples': math.inf,
                                       'buffer_level_max_samples': 0}
        self._ahead = 0  # samples written and not yet measured

    def service(self) -> None:
        """Nothing: the loop thread owns the link (and feeds the watchdogs)."""

    def hardware_lost(self, why: str) -> None:
        self.hw_failed = why
        self.abort(why)

    def loop(self) -> None:
        """Every tick: checked blocks to the controller as trajectories, its feedback back as measurements."""
        Ts, hw, link, stats = self.Ts, self.queued, self.link, self.loop_stats
        start_level = seconds_to_samples(self.p.start_depth, Ts)
        reason, ok = '', False
        end_block: Setpoints | None = None
        try:
            while not self.first_block.wait(0.05):
                hw.read()  # heartbeats both ways while armed and waiting for the stream
        except RltError as exc:
            reason = str(exc)
        t_first = time.monotonic()
        gc.freeze()
        t0 = time.monotonic()
        self.t_start = t0
        k, started, draining = 0, False, False
        try:
            while not self.stop.is_set() and not reason:
                deadline = t0 + k * Ts
                wake = sleep_until(deadline, self.p.loop_spin)
                stats.add(wake - deadline, wake)
                k += 1
                if self.abort_request:
                    reason = self.abort_request
                    break
                while self.inbox:
                    sp = self.inbox.popleft()
                    self.limits.check_setpoints(sp)
                    hw.write(sp)
                    self._ahead += sp.count
                    link['blocks_received'] += 1
                    draining = draining or sp.end_of_test
                if not started and (self._ahead >= start_level or time.monotonic() - t_first >= self.p.start_depth):
                    hw.start()
                    started = True
                level = self._ahead
                link['buffer_level_samples'] = level
                if started and not draining:
                    link['buffer_level_min_samples'] = min(link['buffer_level_min_samples'], level)
                link['buffer_level_max_samples'] = max(link['buffer_level_max_samples'], level)
                for m in hw.read():
                    self._ahead -= m.setpoints.count
                    link['samples_played'] += m.setpoints.count
                    link['underruns'] += m.underruns
                    self.emit(m)
                    self.limits.check_measurements(m.displacement, m.force, f'sample {m.setpoints.sample_index}')
                    if m.setpoints.end_of_test:
                        ok = True
                        end_block = m.setpoints
                        self.stop.set()
                if k % 1000 == 0:
                    self.thread_cpu = time.thread_time()
        except RltError as exc:
            reason = str(exc)
        if ok:
            self.outcome = end_outcome(end_block, f'{int(link["samples_played"])} samples played by the controller '
                                                  f'({int(link["underruns"])} blocks it held before)', self.cause())
        else:
            hw.abort()  # the controller drops its queue and returns to the initial state on its own clock
            self.hw_failed = reason or 'actuator_node stopped'
            self.outcome = (False, f'{self.hw_failed}; the controller was told to return the specimen to the '
                                   'initial state on its own clock')

    def diagnostics(self) -> Diagnosis:
        link = dict(self.link)
        st = getattr(self.hw, 'stats', None)  # the UDP bridge's link statistics
        values: dict[str, float | int | str] = {
            'clock': 'controller', 'samples_played': int(link['samples_played']),
            'blocks_received': int(link['blocks_received']), 'underruns': int(link['underruns']),
            'underrun_events': int(link['underruns']),
            'buffer_capacity_samples': seconds_to_samples(self.p.buffer_depth, self.Ts),
            'buffer_level_samples': int(link['buffer_level_samples']),
            'buffer_level_min_samples': finite(link['buffer_level_min_samples']),
            'buffer_level_max_samples': int(link['buffer_level_max_samples']), 'inbox_blocks': len(self.inbox)}
        if st is not None:
            values.update({'datagrams_sent': st.sent, 'datagrams_received': st.received, 'resent': st.resent,
                           'timeouts': st.timeouts, 'duplicates': st.duplicates, 'reordered': st.reordered,
                           'sequence_gaps': st.seq_gaps, 'nacks': st.nacks, 'malformed': st.malformed,
                           'trajectories': st.trajectories})
        values.update(loop_values(self.loop_stats, self.t_start, self.thread_cpu))
        reason = self.hw_failed or self.abort_request
        level = ERROR if reason else WARN if link['underruns'] else OK
        return level, (f'aborted: {reason}' if reason else f'controller clock: {int(link["samples_played"])} samples '
                       f'back, {int(link["buffer_level_samples"])} uploaded ahead'), values


def finite(x: float) -> float:
    """``x``, or NaN where it is infinite (no sample yet)."""
    return x if math.isfinite(x) else math.nan
