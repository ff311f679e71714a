"""Stream state machines of the restart-loading node, pure Python.

:class:`RestartLoadingCore` implements restart loading (RTHT-RLT); :class:`ConventionalCore` implements the
conventional RTHT on the same stream (each target ramped over one step, holding when the next one is late).
Both turn targets into blocks of setpoints and measurements into restoring forces, and both are driven
the same way by the ROS node and by the offline runner:

* :meth:`StreamCore.add_target` when the numerical substructure delivers d_i;
* :meth:`StreamCore.next_block` to get the next setpoints (``None``: nothing can be sent yet);
* :meth:`StreamCore.on_measurements` with each block's measurements, in order; it returns
  :class:`ForceReady`, :class:`CycleJudged` and :class:`TestEnded` events.

Test time is the sample count times the sample period. In accelerated mode (``paced=False``) a wait is
sized from the target's availability stamp and sent as one held block; in real time (``paced=True``) the
stream never stops: while it cannot go on it holds the last command, in blocks of whatever length the
caller asks for (the real-time node streams ahead of the actuator, so it decides how far it commits to a
hold). A real-time block whose measurements report underruns (the actuator paused before it because the
stream was late) in the middle of a load disturbed that load: the attempt is repeated as if it had failed
the repeatability check.

Indexing: cycle i loads d_0 .. d_i; its force is the one read at the load's last sample (command d_i).
Waits after cycle i's reset carry cycle number i; cycle 0 is the wait for the first target.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from rlt_common.errors import ConfigError, ProtocolError, SafetyError
from rlt_common.modes import Method
from rlt_common.safety import ReturnToRest, command_before_last
from rlt_common.stream import Measurements, Phase, Setpoints
from rlt_common.timebase import samples_per_step, samples_until, seconds_to_samples
from rlt_restart_module.cycle_builder import CycleBuilder, check_period, fixed_period_wait
from rlt_restart_module.judgment import Decision, JudgmentConfig, decide, repeatability_error
from rlt_restart_module.params import RestartParams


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


@dataclass(frozen=True)
class ForceReady:
    """The restoring force at target d_step, ready for the numerical substructure."""

    step: int
    force: float
    displacement: float
    velocity: float
    command: float
    attempts: int
    repeatability_error: float
    flagged: bool
    sample_index: int
    test_time: float


@dataclass(frozen=True)
class CycleJudged:
    """Outcome of one attempt's repeatability check."""

    cycle: int
    attempt: int
    error: float
    decision: Decision
    underruns: int = 0


@dataclass(frozen=True)
class TestEnded:
    """The last block has been measured: the specimen is at rest at the initial state."""

    aborted: bool
    reason: str
    sample_index: int


Event = ForceReady | CycleJudged | TestEnded


@dataclass
class _Segment:
    cycle: int
    attempt: int
    phase: Phase
    cycle_sample: int          # index within the cycle of the first sample; -1: continue the cycle's count
    count: int
    values: np.ndarray | None  # None: held
    held_value: float = 0.0
    end_of_cycle: bool = False
    end_of_test: bool = False
    emitted: int = 0


@dataclass
class StreamStats:
    """Counters over the whole test."""

    samples: int = 0
    blocks: int = 0
    load_samples: int = 0
    reset_samples: int = 0
    wait_samples: int = 0
    attempts: int = 0
    repeats: int = 0
    flagged: int = 0
    max_repeatability_error: float = 0.0
    underruns: int = 0
    disturbed: int = 0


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
        self.available_at: list[float] = []
        self.total_steps: int | None = None
        self.stats = StreamStats()
        self.ended: TestEnded | None = None
        self.abort_reason = ''
        self._queue: deque[_Segment] = deque()
        self._clock = 0           # next sample index to emit
        self._measured = 0        # next sample index expected in measurements
        self._last_command = self.d0
        self._prev_command = self.d0  # the command before the last (the velocity an abort starts from)
        self._end_queued = False
        self._wait_cycle = 0      # cycle number carried by open waits
        self._wait_attempt = 1
        self._cycle_used = 0      # samples emitted in the current cycle attempt (for the fixed period)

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
        """Test time of the next sample (s)."""
        return self._clock * self.config.sample_period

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
        self.targets.append(float(displacement))
        self.available_at.append(float(available_at))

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
                seg = _Segment(self._wait_cycle, self._wait_attempt, Phase.WAIT, -1, max(1, max_samples), None,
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

    def _plan(self) -> bool:
        """Append the next segments if they can be determined now; return whether any were added."""
        raise NotImplementedError

    def _queue_end(self) -> None:
        # Hold at the initial state for a reset duration (at least the settle time) so that the specimen
        # is at rest, not just commanded there, when the test ends.
        count = max(1, self.reset_samples, self.settle_samples)
        self._queue.append(_Segment(self._wait_cycle, self._wait_attempt, Phase.WAIT, -1, count, None,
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
            self.ended = TestEnded(bool(self.abort_reason), self.abort_reason, sp.sample_index)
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
            self._queue.append(_Segment(self._wait_cycle, self._wait_attempt, Phase.RESET, -1, len(stop), stop))
        self._queue_end()

    @property
    def stream_complete(self) -> bool:
        """The end block has been emitted: nothing more will be sent."""
        return self._end_queued and not self._queue

    @property
    def finished(self) -> bool:
        """The end block has been measured."""
        return self.ended is not None


class RestartLoadingCore(StreamCore):
    """RTHT with restart loading: every target reloads the whole history from the initial state."""

    method = 'rlt'

    def __init__(self, config: StreamConfig, paced: bool) -> None:
        super().__init__(config, paced)
        self._state = 'await_target'
        self._cycle = 0
        self._attempt = 1
        self._decisions: dict[tuple[int, int], Decision] = {}
        self._buf_key: tuple[int, int] | None = None
        self._buf_force = np.empty(0)
        self._buf_last: tuple[float, float] = (0.0, 0.0)
        self._buf_filled = 0
        self._buf_disturbed = 0
        self._previous_force: np.ndarray | None = None
        self._load_reset_len = 0

    def _check_config(self, total_steps: int) -> None:
        check_period(self.config.cycle_period, total_steps, self.config.dt, self.config.reset_duration,
                     'restart_node')

    def _wait_samples(self, arrival: float | None) -> int:
        waited = self._cycle_used - self._load_reset_len
        w = 0
        if self._cycle > 0:
            w = max(fixed_period_wait(self._cycle_used, self.period_samples), self.settle_samples - waited)
        if arrival is not None and not self.paced:
            w = max(w, samples_until(arrival, self.test_time, self.config.sample_period))
        return max(0, w)

    def _start_attempt(self, cycle: int, attempt: int) -> None:
        history = np.asarray(self.targets[:cycle])
        load = self.builder.load(history)
        self._queue.append(_Segment(cycle, attempt, Phase.LOAD, 0, len(load), load))
        self._queue.append(_Segment(cycle, attempt, Phase.RESET, -1, self.reset_samples,
                                    self.builder.reset(history[-1]), end_of_cycle=True))
        self._cycle, self._attempt = cycle, attempt
        self._wait_cycle, self._wait_attempt = cycle, attempt
        self._load_reset_len = len(load) + self.reset_samples
        self._buf_key = (cycle, attempt)
        self._buf_force = np.empty(len(load))
        self._buf_filled = 0
        self._buf_disturbed = 0
        self._state = 'await_judgment'
        self.stats.attempts += 1

    def _queue_wait(self, count: int) -> None:
        if count > 0:
            self._queue.append(_Segment(self._cycle, self._attempt, Phase.WAIT, -1, count, None, self.d0))

    def _plan(self) -> bool:
        if self._state == 'await_target':
            k = self._cycle
            if len(self.targets) <= k:
                return False
            self._queue_wait(self._wait_samples(self.available_at[k]))
            self._start_attempt(k + 1, 1)
            return True
        if self._state == 'await_judgment':
            decision = self._decisions.pop((self._cycle, self._attempt), None)
            if decision is None:
                return False
            if decision is Decision.REPEAT:
                self.stats.repeats += 1
                self._queue_wait(self._wait_samples(None))
                self._start_attempt(self._cycle, self._attempt + 1)
                return True
            if self._cycle == self.total_steps:
                self._queue_end()
                self._state = 'done'
                return True
            self._state = 'await_target'
            return self._plan()
        return False

    def _on_load(self, m: Measurements) -> list[Event]:
        sp = m.setpoints
        if (sp.cycle, sp.attempt) != self._buf_key:
            return []
        start = sp.cycle_sample
        self._buf_force[start:start + sp.count] = m.force
        self._buf_filled += sp.count
        if m.underruns and start > 0:
            self._buf_disturbed += m.underruns  # the specimen paused mid-load: not the dynamic response
        if self._buf_filled < len(self._buf_force):
            return []
        self._buf_last = (float(m.displacement[-1]), float(m.velocity[-1]))
        cycle, attempt = sp.cycle, sp.attempt
        error = repeatability_error(self._buf_force, self._previous_force, self.config.judgment.force_floor)
        disturbed = self._buf_disturbed
        decision = decide(math.inf if disturbed else error, attempt, self.config.judgment)
        if math.isfinite(error):
            self.stats.max_repeatability_error = max(self.stats.max_repeatability_error, error)
        self.stats.disturbed += int(disturbed > 0)
        events: list[Event] = [CycleJudged(cycle, attempt, error, decision, disturbed)]
        self._buf_key = None
        if decision is Decision.ABORT:
            why = (f'the load paused for {disturbed} samples (stream underrun)' if disturbed else
                   f'repeatability error {error:.4g} above tolerance {self.config.judgment.tolerance:.4g}')
            self.abort(f'cycle {cycle}: {why} after {attempt} attempts')
            return events
        self._decisions[(cycle, attempt)] = decision
        if decision is Decision.REPEAT:
            return events
        flagged = decision is Decision.ACCEPT_FLAGGED
        self.stats.flagged += int(flagged)
        self._previous_force = self._buf_force
        idx = sp.sample_index + sp.count - 1
        events.append(ForceReady(cycle, float(m.force[-1]), self._buf_last[0], self._buf_last[1],
                                 float(sp.command[-1]), attempt, error, flagged, idx,
                                 idx * self.config.sample_period))
        return events


class ConventionalCore(StreamCore):
    """Conventional RTHT: each target is ramped over one step, continuing from the last; when the next
    target is late the actuator holds (pause and go). The test ends with a reset to the initial state."""

    method = 'rtht'

    def __init__(self, config: StreamConfig, paced: bool) -> None:
        super().__init__(config, paced)
        self._state = 'await_target'
        self._step = 0
        self._ramp_filled = 0
        self._ramp_disturbed = 0

    def _plan(self) -> bool:
        if self._state == 'await_target':
            k = self._step
            if len(self.targets) <= k:
                return False
            w = 0 if self.paced else samples_until(self.available_at[k], self.test_time, self.config.sample_period)
            if k == 0 and self._clock == 0:
                w = max(w, 1)  # sample 0 sits at d_0, as in a restart cycle, so the force samples align
            if w > 0:
                self._queue.append(_Segment(k, 1, Phase.WAIT, -1, w, None, self._last_command))
            d_from = self.targets[k - 1] if k > 0 else self.d0
            ramp = self.builder.ramp(d_from, self.targets[k])
            self._queue.append(_Segment(k + 1, 1, Phase.LOAD, 0, len(ramp), ramp, end_of_cycle=True))
            self._state = 'await_force'
            self._ramp_filled = 0
            self._ramp_disturbed = 0
            return True
        if self._state == 'advance':
            self._step += 1
            self._wait_cycle = self._step
            if self._step == self.total_steps:
                self._queue.append(_Segment(self._step, 1, Phase.RESET, -1, self.reset_samples,
                                            self.builder.reset(self.targets[-1])))
                self._queue_end()
                self._state = 'done'
                return True
            self._state = 'await_target'
            return self._plan()
        return False

    def _on_load(self, m: Measurements) -> list[Event]:
        sp = m.setpoints
        if sp.cycle != self._step + 1:
            return []
        self._ramp_filled += sp.count
        if m.underruns and sp.cycle_sample > 0:
            self._ramp_disturbed += m.underruns  # paused mid-ramp (a pause before a ramp is the RTHT's own)
        if self._ramp_filled < self.n:
            return []
        self.stats.attempts += 1
        flagged = self._ramp_disturbed > 0
        self.stats.flagged += int(flagged)
        self.stats.disturbed += int(flagged)
        self._state = 'advance'
        idx = sp.sample_index + sp.count - 1
        return [ForceReady(sp.cycle, float(m.force[-1]), float(m.displacement[-1]), float(m.velocity[-1]),
                           float(sp.command[-1]), 1, math.nan, flagged, idx, idx * self.config.sample_period)]


def config_from_params(p: RestartParams) -> StreamConfig:
    """StreamConfig from the restart node's parameters (the fixed period applies to restart loading only)."""
    return StreamConfig(
        sample_period=p.sample_period, dt=p.dt, initial_displacement=p.initial_displacement,
        reset_duration=p.reset_duration, reset_profile=p.reset_profile.value,
        cycle_period=p.cycle_period if p.method is Method.RLT else 0.0, settle_time=p.settle_time,
        stroke_limit=p.stroke_limit, abort_velocity=p.abort_velocity, abort_acceleration=p.abort_acceleration,
        judgment=JudgmentConfig(p.repeat_tolerance, p.force_floor, p.max_attempts, p.exhausted_policy))


def make_core(method: Method | str, config: StreamConfig, paced: bool) -> StreamCore:
    """The stream core for ``method`` (``rlt`` or ``rtht``).

    Raises:
        ConfigError: On an unknown method.
    """
    try:
        m = Method(method)
    except ValueError:
        raise ConfigError('restart_node', 'method', f'unknown method {method!r} (known: rlt, rtht)') from None
    return RestartLoadingCore(config, paced) if m is Method.RLT else ConventionalCore(config, paced)
