"""The real-time driver on the host's clock: a look-ahead buffer (:class:`~rlt_actuator_sim.playback.Player`)
played one sample per tick of the actuator node's own 1 kHz clock, on deadlines, measuring its lateness.

An empty buffer holds the last command (an underrun, counted); a stream that stays empty for
``starvation_limit`` makes the player return the specimen to its initial state and abort by itself. Playback
timing, buffer depth and underruns go to ``/diagnostics``.
"""

from __future__ import annotations

import copy
import gc
import math
import time
from collections.abc import Callable

import numpy as np

from rlt_actuator_sim.driver import ERROR, OK, WARN, Diagnosis, Emit, ThreadedDriver
from rlt_actuator_sim.hardware import TickedHardware
from rlt_actuator_sim.params import ActuatorParams
from rlt_actuator_sim.playback import Player, PlayerStats, end_outcome
from rlt_common.errors import RltError
from rlt_common.looptiming import loop_values, sleep_until
from rlt_common.safety import LimitChecker, ReturnToRest
from rlt_common.stream import Measurements, Phase, Setpoints
from rlt_common.timebase import seconds_to_samples


class ClockedDriver(ThreadedDriver):
    """Host-clocked 1 kHz playback (arguments: :class:`~rlt_actuator_sim.driver.Driver`; ``hw`` plays ticks).

    Attributes:
        player: The look-ahead buffer and per-tick playback (the loop thread's alone).
    """

    def __init__(self, hw: TickedHardware, limits: LimitChecker, rest: ReturnToRest, p: ActuatorParams,
                 emit: Emit, cause: Callable[[], str]) -> None:
        super().__init__(hw, limits, rest, p, emit, cause)
        self.player = Player(hw, seconds_to_samples(p.buffer_depth, self.Ts),
                             max(1, seconds_to_samples(p.starvation_limit, self.Ts)), rest)
        self._snapshot = PlayerStats()  # the loop's latest copy of the player's counters (at most 100 ticks old)
        # Fewest and most samples buffered since the last report (the end's drain excluded; inf: no tick).
        self._level_window = [math.inf, -math.inf]

    def hardware_lost(self, why: str) -> None:
        self.hw_failed = why
        self.abort(why)

    def _drain_inbox(self) -> None:
        """Loop thread: check arrived blocks and move them into the player, then apply an abort request."""
        player, inbox = self.player, self.inbox
        while inbox:
            sp = inbox.popleft()
            try:
                if not player.abort_reason:
                    self.limits.check_setpoints(sp)
                player.push(sp)
            except RltError as exc:
                player.abort(str(exc))
        if self.abort_request:
            player.abort(self.abort_request)

    def loop(self) -> None:
        """1 kHz deadline loop: tick ``k`` at ``t0 + k Ts`` (late ticks run back to back, never skipped)."""
        Ts, spin = self.Ts, self.p.loop_spin
        player, stats = self.player, self.loop_stats
        self.first_block.wait()
        # Start with a margin: once start_depth is buffered, or start_depth after the first block.
        start_level = seconds_to_samples(self.p.start_depth, Ts)
        t_first = time.monotonic()
        self._drain_inbox()
        while (player.stats.level < start_level and time.monotonic() - t_first < self.p.start_depth
               and not player.abort_reason and not self.stop.is_set()):
            time.sleep(Ts)
            self._drain_inbox()
        gc.freeze()  # what exists now is never collected again: gen-2 passes get short
        t0 = time.monotonic()
        self.t_start = t0
        k = 0
        level_window = self._level_window
        ramp: list[tuple[float, float, float, float]] = []
        ramp_start = -1
        while not self.stop.is_set():
            deadline = t0 + k * Ts
            wake = sleep_until(deadline, spin)
            stats.add(wake - deadline, wake)
            k += 1
            if self.inbox or self.abort_request:
                self._drain_inbox()
            aborting = bool(player.abort_reason) and not player.stopped
            if aborting and ramp_start < 0:
                ramp_start = self.hw.samples_played
            try:
                out = player.tick()
            except RltError as exc:
                # The hardware cannot be commanded any more (a lost controller): it returns on its own.
                self.hw_failed = self.hw_failed or str(exc)
                self.hw.abort()
                player.abort(str(exc))
                break
            if aborting:
                ramp.append((player.last_command, *player.last_measurement))
            level = player.stats.level
            stopped = player.stopped
            if k % 100 == 0 or stopped:
                self._snapshot = copy.copy(player.stats)  # what /diagnostics reads, from the executor
                if k % 1000 == 0:
                    self.thread_cpu = time.thread_time()
            if level < level_window[0] and not player.draining:
                level_window[0] = level
            if level > level_window[1]:
                level_window[1] = level
            if out is not None:
                self.emit(out)
                if not player.abort_reason:
                    try:
                        self.limits.check_measurements(out.displacement, out.force,
                                                       f'sample {out.setpoints.sample_index}')
                    except RltError as exc:
                        player.abort(str(exc))
            if stopped:
                break
        self._snapshot = copy.copy(player.stats)
        if ramp:
            self.abort_block = _ramp_record(ramp, ramp_start)
        self.outcome = self._how_it_ended()

    def _how_it_ended(self) -> tuple[bool, str] | None:
        player, st = self.player, self.player.stats
        if self.hw_failed:
            return (False, f'{player.abort_reason or self.hw_failed}; the hardware was told to return to the initial '
                           f'state on its own ({st.samples} samples played)')
        if player.abort_reason:
            return (False, f'{player.abort_reason}; specimen returned to the initial state and at rest '
                           f'({st.samples} samples played, {st.underruns} underruns)')
        if player.finished:
            return end_outcome(player.end_block, f'{st.samples} samples ({st.underruns} underruns)', self.cause())
        return None

    def diagnostics(self) -> Diagnosis:
        st = self._snapshot
        values: dict[str, float | int | str] = {
            'samples_played': st.samples, 'ticks': st.ticks, 'blocks_received': st.blocks,
            'underruns': st.underruns, 'underrun_events': st.underrun_events,
            'longest_starvation_samples': st.longest_starvation,
            'buffer_capacity_samples': self.player.capacity, 'buffer_level_samples': st.level,
            'buffer_level_min_samples': st.level_min, 'buffer_level_max_samples': st.level_max,
            'window_buffer_level_min_samples': finite(self._level_window[0]),
            'window_buffer_level_max_samples': finite(self._level_window[1]),
            'arrival_level_min_samples': st.arrival_level_min,
            'inbox_blocks': len(self.inbox), 'command_m': self.player.last_command,
        }
        self._level_window[:] = [math.inf, -math.inf]
        reason = self.player.abort_reason or self.abort_request
        values.update(loop_values(self.loop_stats, self.t_start, self.thread_cpu))
        level = ERROR if reason else WARN if st.underruns else OK
        msg = (f'aborted: {reason}' if reason else
               f'{st.underruns} underruns, {int(values["deadline_misses"])} late ticks, buffer {st.level} samples')
        return level, msg, values


def _ramp_record(ramp: list[tuple[float, float, float, float]], first: int) -> Measurements:
    """The return to rest as played: ``ramp`` holds (command, d, v, f) per tick from stream sample ``first``."""
    u = np.array([r[0] for r in ramp])
    sp = Setpoints(cycle=0, attempt=1, phase=Phase.RESET, sample_index=first, cycle_sample=0, count=len(ramp),
                   held=False, end_of_cycle=False, end_of_test=True, command=u)
    arr = np.array([r[1:] for r in ramp])
    return Measurements(setpoints=sp, displacement=arr[:, 0].copy(), velocity=arr[:, 1].copy(),
                        force=arr[:, 2].copy())


def finite(x: float) -> float:
    """``x``, or NaN where it is infinite (a window with no tick)."""
    return x if math.isfinite(x) else math.nan
