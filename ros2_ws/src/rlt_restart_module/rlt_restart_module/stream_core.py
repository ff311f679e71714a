"""The machinery shared by the stream cores, pure Python: settings, target buffer, segment queue, slicing
into blocks of setpoints, measurement bookkeeping and the controlled abort.

:class:`StreamCore` is the base of the two methods (:mod:`rlt_restart_module.core`): a method plans
:class:`Segment` s (loads, resets, waits) into the queue and judges the loads' measurements; this module
turns the queue into :class:`~rlt_common.stream.Setpoints` blocks, in order, and checks that measurements
come back in stream order.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rlt_common.errors import ProtocolError, SafetyError
from rlt_common.safety import ReturnToRest, command_before_last
from rlt_common.stream import Measurements, Phase, Setpoints
from rlt_common.timebase import samples_per_step, seconds_to_samples
from rlt_restart_module.compensation import CompensationConfig
from rlt_restart_module.cycle_builder import CycleBuilder
from rlt_restart_module.events import Event, ForceReady, StreamStats, TestEnded
from rlt_restart_module.judgment import JudgmentConfig
from rlt_restart_module.restart_compensator import force_fields
from rlt_restart_module.window import WindowConfig


@dataclass(frozen=True)
class StreamConfig:
    """Settings shared by both methods.

    Attributes:
        sample_period: Ts (s).
        dt: Integration step of the numerical substructure (s); a whole multiple of Ts.
        initial_displacement: d_0 (m).
        reset_duration: Length of the reset (s).
        reset_profile: Name of the reset profile.
        cycle_period: Fixed restart period P (s); 0 for none (RLT only).
        settle_time: Least wait at the initial state after a reset (s).
        stroke_limit: Largest |target| accepted (m).
        abort_velocity: Speed bound of the return to the initial state on an abort (m/s).
        abort_acceleration: Acceleration bound of that return (m/s^2).
        judgment: Repeatability-check settings (RLT only).
        window: The restart window (RLT only; disabled by default: full restarts as in the paper).
        compensation: The lag compensator (none by default: the paper's commands).
        identify_every: Identify the loading system's model from the first load and every K-th after it (0: never).
        jump_limit: The actuator's largest change between consecutive setpoints (m): compensated loads are
            checked against it, and against the stroke, velocity and acceleration limits, before they start.
        replay_tolerance: A compensated load whose commands over the judged history differ from the previous
            accepted load's by more than this (RMS, relative to the motion's) is played again before it is judged.
        identification_run: Duration (s) of a pre-test identification run before the first cycle (0: none): a chirp
            of ``identification_amplitude`` (m) about d_0 up to ``identification_max_frequency`` (Hz).
        fitting: The loading system is identified from the measurements (a plan, which has none, turns it off).
    """

    sample_period: float = 0.001
    dt: float = 0.01
    initial_displacement: float = 0.0
    reset_duration: float = 1.0
    reset_profile: str = 'quadratic'
    cycle_period: float = 0.0
    settle_time: float = 0.0
    stroke_limit: float = 0.25
    abort_velocity: float = 0.05
    abort_acceleration: float = 10.0
    judgment: JudgmentConfig = field(default_factory=JudgmentConfig)
    window: WindowConfig = field(default_factory=WindowConfig)
    compensation: CompensationConfig = field(default_factory=CompensationConfig)
    identify_every: int = 0
    jump_limit: float = math.inf
    replay_tolerance: float = 0.002
    identification_run: float = 0.0
    identification_amplitude: float = 0.0005
    identification_max_frequency: float = 20.0
    fitting: bool = True


@dataclass
class Segment:
    """A run of samples of one phase in the queue, sliced into blocks as it is sent.

    Attributes:
        cycle: Cycle number the samples carry.
        attempt: Attempt number within the cycle.
        phase: Load, reset or wait.
        cycle_sample: Index within the cycle of the first sample; -1: continue the cycle's count.
        count: Samples in the segment.
        values: The commands (m); ``None``: ``held_value`` held.
        held_value: The command of a held segment (m).
        end_of_cycle: Its last sample ends the cycle.
        end_of_test: Its last sample ends the test.
        emitted: Samples sent so far.
    """

    cycle: int
    attempt: int
    phase: Phase
    cycle_sample: int
    count: int
    values: np.ndarray | None
    held_value: float = 0.0
    end_of_cycle: bool = False
    end_of_test: bool = False
    emitted: int = 0


class StreamCore:
    """Common machinery: target buffer, segment queue, slicing into blocks, abort.

    Args:
        config: Settings.
        paced: True in real time (open-ended waits, one sample per block), False when accelerated.
    """

    method = ''

    def __init__(self, config: StreamConfig, paced: bool) -> None:
        self.config = config
        self.paced = paced
        self.n = samples_per_step(config.dt, config.sample_period, 'restart_node')
        self.reset_samples = seconds_to_samples(config.reset_duration, config.sample_period)
        self.settle_samples = seconds_to_samples(config.settle_time, config.sample_period)
        self.period_samples = seconds_to_samples(config.cycle_period, config.sample_period)
        self.builder = CycleBuilder(self.n, self.reset_samples, config.initial_displacement, config.reset_profile)
        self.d0 = config.initial_displacement
        self.targets: list[float] = []
        self._history = np.empty(64)  # the targets again, as an array (grown by doubling): each cycle reads it
        self.available_at: list[float] = []
        self.total_steps: int | None = None
        self.stats = StreamStats()
        self.ended: TestEnded | None = None
        self.abort_reason = ''
        self._queue: deque[Segment] = deque()
        self._clock = 0           # next sample index to emit
        self._measured = 0        # next sample index expected in measurements
        self._last_command = self.d0
        self._prev_command = self.d0  # the command before the last (the velocity an abort starts from)
        self._end_queued = False
        self._wait_cycle = 0      # cycle number carried by open waits
        self._wait_attempt = 1
        self._cycle_used = 0      # samples emitted in the current cycle attempt (for the fixed period)
        # Samples of the test before this stream began: a resumed run's stream (its blocks' sample_index) counts
        # from 0 for the hardware, its test time and its forces' indices from the test's start (rlt resume).
        self.sample_offset = 0

    # -- inputs ---------------------------------------------------------------------------------
    @property
    def sample_clock(self) -> int:
        """Index of the next sample to be emitted (= samples emitted so far)."""
        return self._clock

    @property
    def samples_measured(self) -> int:
        """Samples whose measurements have been received."""
        return self._measured

    @property
    def test_time(self) -> float:
        """Test time of the next sample (s), from the test's start (a resumed run's too)."""
        return (self.sample_offset + self._clock) * self.config.sample_period

    def add_target(self, step: int, displacement: float, available_at: float, total_steps: int) -> None:
        """Buffer target d_step, available from test time ``available_at`` (s).

        Raises:
            SafetyError: If the target is not finite or outside the stroke.
            ProtocolError: If ``step`` is not the next one expected.
            ConfigError: If the fixed cycle period cannot hold this test's last cycle.
        """
        expected = len(self.targets) + 1
        if step != expected:
            raise ProtocolError(f'target for step {step} arrived, expected step {expected}')
        if not math.isfinite(displacement):
            raise SafetyError(f'target d_{step} is not finite ({displacement!r}); holding the specimen at rest')
        if abs(displacement) > self.config.stroke_limit:
            raise SafetyError(f'target d_{step} = {displacement:.6g} m is outside the stroke limit '
                              f'{self.config.stroke_limit:.6g} m; holding the specimen at rest')
        if self.total_steps is None:
            if total_steps < 1:
                raise ProtocolError(f'target reports total_steps = {total_steps}')
            self._check_config(total_steps)
            self.total_steps = total_steps
        if len(self.targets) == len(self._history):
            self._history = np.concatenate((self._history, np.empty(len(self._history))))
        self._history[len(self.targets)] = displacement
        self.targets.append(float(displacement))
        self.available_at.append(float(available_at))

    def history(self, steps: int) -> np.ndarray:
        """d_1 .. d_steps (m), shape ``(steps,)``, without copying: a read-only view."""
        if not 0 <= steps <= len(self.targets):
            raise IndexError(f'history of {steps} steps asked for; {len(self.targets)} targets buffered')
        view = self._history[:steps]
        view.flags.writeable = False
        return view

    def _check_config(self, total_steps: int) -> None:
        """Hook for method-specific checks once the test length is known."""

    # -- output -----------------------------------------------------------------------------------
    def next_block(self, max_samples: int, hold: bool = True) -> Setpoints | None:
        """Next setpoints to send, at most ``max_samples`` samples; ``None`` if nothing can be sent.

        In paced mode a blocked stream yields a hold of the last command for ``max_samples`` samples
        instead of ``None`` when ``hold`` is true (until the end block has been sent); planned holds (waits)
        are sliced to ``max_samples`` too.
        """
        while not self._queue:
            if self._end_queued or not self._plan():
                if self._end_queued or not self.paced or not hold:
                    return None
                seg = Segment(self._wait_cycle, self._wait_attempt, Phase.WAIT, -1, max(1, max_samples), None,
                               self._last_command)
                self._queue.append(seg)
                break
        seg = self._queue[0]
        if seg.cycle_sample < 0:
            seg.cycle_sample = self._cycle_used
        remaining = seg.count - seg.emitted
        if seg.values is None:
            k = min(remaining, max(1, max_samples)) if self.paced else remaining
            command = np.array([seg.held_value])
        else:
            k = min(remaining, max(1, max_samples))
            command = seg.values[seg.emitted:seg.emitted + k]
        last = seg.emitted + k == seg.count
        block = Setpoints(cycle=seg.cycle, attempt=seg.attempt, phase=seg.phase, sample_index=self._clock,
                          cycle_sample=seg.cycle_sample + seg.emitted, count=k, held=seg.values is None,
                          end_of_cycle=seg.end_of_cycle and last, end_of_test=seg.end_of_test and last,
                          command=command, aborted=bool(self.abort_reason))
        seg.emitted += k
        if last:
            self._queue.popleft()
        self._clock += k
        self._cycle_used = seg.cycle_sample + seg.emitted
        self._prev_command = command_before_last(command, k, self._last_command)
        self._last_command = float(command[-1])
        self.stats.samples += k
        self.stats.blocks += 1
        if seg.phase is Phase.LOAD:
            self.stats.load_samples += k
        elif seg.phase is Phase.RESET:
            self.stats.reset_samples += k
        else:
            self.stats.wait_samples += k
        return block

    def _reset_from(self, history: np.ndarray, last: float | None = None) -> np.ndarray:
        """The reset after a load through ``history`` (d_1 .. d_i, m), from d_i with the last step's velocity, or
        from ``last``, a compensated load's last command (m)."""
        d_prev = float(history[-2]) if len(history) > 1 else self.d0
        v = (float(history[-1]) - d_prev) / self.config.dt
        return self.builder.reset(float(history[-1]) if last is None else last, v, self.config.sample_period)

    def compensation_fields(self, ev: ForceReady) -> dict[str, Any]:
        """The compensation fields of the ``rlt_msgs/RestoringForce`` of ``ev``, by name
        (:func:`~rlt_restart_module.restart_compensator.force_fields`)."""
        return force_fields(ev.tracking, None, ev.replays, self.config.compensation.mode)

    def _plan(self) -> bool:
        """Append the next segments if they can be determined now; return whether any were added."""
        raise NotImplementedError

    def _queue_end(self) -> None:
        # Hold at the initial state for a reset duration (at least the settle time) so that the specimen
        # is at rest, not just commanded there, when the test ends.
        count = max(1, self.reset_samples, self.settle_samples)
        self._queue.append(Segment(self._wait_cycle, self._wait_attempt, Phase.WAIT, -1, count, None,
                                    self.d0, end_of_cycle=True, end_of_test=True))
        self._end_queued = True

    # -- measurements -----------------------------------------------------------------------------
    def on_measurements(self, m: Measurements) -> list[Event]:
        """Consume one block's measurements (in stream order) and return the resulting events.

        Raises:
            ProtocolError: If the block is not the next one in the stream.
        """
        sp = m.setpoints
        if sp.sample_index != self._measured:
            raise ProtocolError(f'measurements for sample {sp.sample_index} arrived, expected sample {self._measured}')
        if sp.sample_index + sp.count > self._clock:
            raise ProtocolError(f'measurements for samples never sent (up to {sp.sample_index + sp.count})')
        self._measured += sp.count
        if m.underruns:
            self.stats.underruns += m.underruns
        events: list[Event] = []
        if sp.phase is Phase.LOAD and not self._end_queued:
            events.extend(self._on_load(m))
        if sp.end_of_test:
            self.ended = TestEnded(bool(self.abort_reason), self.abort_reason, self.sample_offset + sp.sample_index)
            events.append(self.ended)
        return events

    def _on_load(self, m: Measurements) -> list[Event]:
        raise NotImplementedError

    # -- abort ------------------------------------------------------------------------------------
    def abort(self, reason: str) -> None:
        """Stop the test: drop what is not yet sent, return to the initial state from the last command and
        its velocity within ``abort_velocity`` and ``abort_acceleration``
        (:class:`rlt_common.safety.ReturnToRest`), then send the end block."""
        if self._end_queued:
            if not self.abort_reason:
                self.abort_reason = reason
            return
        self.abort_reason = reason
        self._queue.clear()
        c = self.config
        if self._last_command != self.d0 or self._prev_command != self.d0:
            # no settle hold here: the end block that follows holds d_0 until the actuator has stopped
            rest = ReturnToRest(self.d0, c.abort_velocity, c.abort_acceleration, c.sample_period, settle_time=0.0)
            stop = rest(self._last_command, self._prev_command)
            self._queue.append(Segment(self._wait_cycle, self._wait_attempt, Phase.RESET, -1, len(stop), stop))
        self._queue_end()

    @property
    def stream_complete(self) -> bool:
        """The end block has been emitted: nothing more will be sent."""
        return self._end_queued and not self._queue

    @property
    def finished(self) -> bool:
        """The end block has been measured."""
        return self.ended is not None

