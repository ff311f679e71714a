"""Real-time playback of the setpoint stream on the actuator side, pure Python.

The restart-loading node streams each restart cycle *ahead* of need (the whole cycle is known before it
starts). :class:`Player` keeps those setpoints in a bounded look-ahead buffer and plays one sample per tick
of the actuator side's own 1 kHz clock, so the ROS side's jitter (garbage collection, a stalled executor,
the host pausing every process for 65-560 ms) never reaches the specimen as long as the buffer holds.

Per tick:

* a sample is in the buffer: it is played (``TickedHardware.step``) and its measurement is stored;
  when a block's last sample has been played, the block's :class:`~rlt_common.stream.Measurements` are
  returned for publication (one per setpoint block, same indexing);
* the buffer is empty (an **underrun**): the previous command is held for this tick. The stream then
  resumes where it paused (the tick is inserted, the trajectory is not skipped, so the command never
  jumps); the next block's measurements report how many hold ticks preceded it (``underruns``), and the
  restart-loading core repeats a load disturbed this way. Underruns are counted;
* the stream has starved for ``starvation_ticks`` consecutive ticks (the node's ``starvation_limit``, in
  seconds): the player **aborts** on its own, with
  no help from the ROS side: it brings the command from where it is (position and velocity) back to the
  initial state along the ``stop`` profile (bounded velocity and acceleration,
  :class:`rlt_common.safety.ReturnToRest`) and stops at rest.

The player starts its clock at the first block and plays nothing before it (the specimen rests at d_0).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rlt_actuator_sim.hardware import TickedHardware, check_stroke
from rlt_common.errors import SafetyError
from rlt_common.stopping import FOLLOWED
from rlt_common.stream import Measurements, Setpoints

#: ``(last command, the command before it) -> commands to rest at the initial state`` (m), shape ``(n,)``.
StopProfile = Callable[[float, float], np.ndarray]  # e.g. a rlt_common.safety.ReturnToRest


@dataclass
class PlayerStats:
    """Counters of one playback (samples are ticks of the player's clock).

    Attributes:
        ticks: Ticks played (stream samples, holds and the abort ramp).
        samples: Stream samples played.
        blocks: Setpoint blocks received.
        underruns: Ticks held because the buffer was empty.
        underrun_events: Separate runs of consecutive underruns.
        longest_starvation: Longest run of consecutive underruns (ticks).
        level: Samples in the buffer now.
        level_min: Fewest samples in the buffer after a tick, from the first tick until the end-of-test
            block arrives (then the buffer drains by design): the margin left; underruns show as 0.
        level_max: Most samples in the buffer.
        arrival_level_min: Fewest samples queued ahead of a block when it arrived (how early the earliest-
            arriving-before-need block came, in ticks); NaN before any block.
    """

    ticks: int = 0
    samples: int = 0
    blocks: int = 0
    underruns: int = 0
    underrun_events: int = 0
    longest_starvation: int = 0
    level: int = 0
    level_min: int = 0
    level_max: int = 0
    arrival_level_min: float = math.nan


class Player:
    """Look-ahead buffer plus per-tick playback over one hardware interface.

    Args:
        hardware: An active :class:`~rlt_actuator_sim.hardware.TickedHardware`.
        capacity: Buffer depth (samples), >= 1; a block that would overflow it is refused.
        starvation_ticks: Consecutive underrun ticks after which the player aborts, >= 1.
        stop: The abort profile from the last two commands (a :class:`rlt_common.safety.ReturnToRest`).
        first_sample: Stream index of the first block (0: from the start of the test; a controller that
            queues trajectory after trajectory continues the test's count).
        held_command: Command held before the first block (m); default: the initial position.
    """

    def __init__(self, hardware: TickedHardware, capacity: int, starvation_ticks: int, stop: StopProfile,
                 first_sample: int = 0, held_command: float | None = None) -> None:
        if capacity < 1 or starvation_ticks < 1:
            raise ValueError(f'capacity {capacity} and starvation_ticks {starvation_ticks} must be >= 1')
        self.hw = hardware
        self.capacity = capacity
        self.starvation_ticks = starvation_ticks
        self.stop = stop
        self.d0 = hardware.initial_position
        self.stats = PlayerStats()
        self.started = False
        self.finished = False        # the end-of-test block has been played
        self.end_block: Setpoints | None = None  # that block (its ``aborted`` says how the test ended)
        self.abort_reason = ''
        self.stopped = False          # finished, or aborted and back at rest
        self.draining = False         # the end-of-test block is in the buffer: nothing more will come
        self._queue: deque[Setpoints] = deque()
        self._next_index = first_sample  # stream index the next arriving block must start at
        self._pos = 0                 # samples of the head block played
        self._d = np.empty(0)
        self._v = np.empty(0)
        self._f = np.empty(0)
        self._pending_underruns = 0
        self._run = 0                 # current run of consecutive underruns
        self._last = self.d0 if held_command is None else float(held_command)
        self.last_measurement = (math.nan, math.nan, math.nan)  # (d, v, f) read at the latest tick
        self._before_last = self._last  # the command before it (for the velocity the abort starts from)
        self._ramp: np.ndarray | None = None
        self._ramp_pos = 0

    # -- input (the subscription callback) --------------------------------------------------------
    def push(self, block: Setpoints) -> None:
        """Queue a block for playback.

        Raises:
            SafetyError: If the block is not the next in the stream, would overflow the buffer, or holds a
                command the hardware refuses; nothing of it is queued then.
        """
        if self.abort_reason or self.stopped:
            return  # playback has ended; what still arrives is not played
        if block.sample_index != self._next_index:
            raise SafetyError(f'setpoint stream gap: expected sample {self._next_index}, got {block.sample_index}')
        if self.stats.level + block.count > self.capacity:
            raise SafetyError(f'setpoint block at sample {block.sample_index} would overflow the look-ahead buffer '
                              f'({self.stats.level} + {block.count} > buffer_depth {self.capacity} samples): '
                              'the stream runs further ahead (restart_node.stream_lead) than the buffer holds')
        check_stroke(block, self.hw.stroke_limit)
        level = self.stats.level
        if not (level >= self.stats.arrival_level_min):  # also replaces the initial NaN
            self.stats.arrival_level_min = float(level)
        self._queue.append(block)
        self._next_index += block.count
        self.stats.blocks += 1
        self.stats.level += block.count
        self.stats.level_max = max(self.stats.level_max, self.stats.level)
        self.started = True
        self.draining = self.draining or block.end_of_test

    # -- output (the 1 kHz clock) -----------------------------------------------------------------
    def tick(self) -> Measurements | None:
        """Play one tick; return a block's measurements when its last sample has been played."""
        if self.stopped or not self.started:
            return None
        st = self.stats
        st.ticks += 1
        if self._ramp is not None:
            u = float(self._ramp[self._ramp_pos])
            self.last_measurement = self.hw.step(u)
            self._before_last, self._last = self._last, u
            self._ramp_pos += 1
            if self._ramp_pos == len(self._ramp):
                self.stopped = True
            return None
        if not self._queue:
            self.last_measurement = self.hw.step(self._last)
            self._before_last = self._last
            st.underruns += 1
            if self._run == 0:
                st.underrun_events += 1
            self._run += 1
            self._pending_underruns += 1
            st.longest_starvation = max(st.longest_starvation, self._run)
            st.level_min = 0
            if self._run >= self.starvation_ticks:
                self.abort(f'setpoint stream starved for {self._run} ticks (starvation limit '
                           f'{self.starvation_ticks}) after stream sample {self._next_index - 1}; '
                           f'{st.underruns} underruns in all')
            return None
        self._run = 0
        block = self._queue[0]
        j = self._pos
        if j == 0:
            n = 1 if block.held else block.count
            self._d, self._v, self._f = np.empty(n), np.empty(n), np.empty(n)
        u = float(block.command[0] if block.held else block.command[j])
        d, v, f = self.last_measurement = self.hw.step(u)
        self._before_last, self._last = self._last, u
        self._pos = j + 1
        last = self._pos == block.count
        if not block.held:
            self._d[j], self._v[j], self._f[j] = d, v, f
        elif last:
            self._d[0], self._v[0], self._f[0] = d, v, f
        st.samples += 1
        st.level -= 1
        if (st.level < st.level_min or st.ticks == 1) and not self.draining:
            st.level_min = st.level
        if not last:
            return None
        self._queue.popleft()
        self._pos = 0
        out = Measurements(setpoints=block, displacement=self._d, velocity=self._v, force=self._f,
                           underruns=self._pending_underruns)
        self._pending_underruns = 0
        if block.end_of_test:
            self.finished = True
            self.end_block = block
            self.stopped = True
        return out

    # -- abort ------------------------------------------------------------------------------------
    def abort(self, reason: str) -> None:
        """Drop the buffer and return to the initial state from the last command, then stop at rest.

        A second call keeps the first reason. Before the first block, or once stopped, nothing moves.
        """
        if self.abort_reason:
            return
        self.abort_reason = reason
        self._queue.clear()
        self.stats.level = 0
        if not self.started or self.stopped:
            self.stopped = True
            return
        self._ramp = self.stop(self._last, self._before_last)
        self._ramp_pos = 0

    @property
    def last_command(self) -> float:
        """The command played at the latest tick (m)."""
        if self._ramp is not None and self._ramp_pos:
            return float(self._ramp[self._ramp_pos - 1])
        return self._last


def end_outcome(end: Setpoints | None, played: str, cause: str = '') -> tuple[bool, str]:
    """How the actuator's part ended when the stream reached its end block (``played``: how much was played).

    The stream's end leaves the specimen at d_0, at rest, either way. At the test's end that is FINISHED; at
    the end of the restart node's bounded return to rest after it aborted the test (the block says so) it is
    ABORTED, the message beginning with :data:`~rlt_common.stopping.FOLLOWED` and naming ``cause`` (the
    restart node's reason, when its status has told it).
    """
    if end is not None and end.aborted:
        why = cause or 'its status gives the cause'
        return False, (f'{FOLLOWED} ({why}): its streamed return to rest was played to the end ({played}): '
                       'specimen returned to the initial state and at rest')
    return True, f'end of test after {played}; specimen at rest'
