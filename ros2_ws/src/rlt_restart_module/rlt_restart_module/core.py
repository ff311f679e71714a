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

import numpy as np

from rlt_common.errors import ConfigError
from rlt_common.modes import Method
from rlt_common.stream import Measurements, Phase
from rlt_common.timebase import samples_until
from rlt_restart_module.cycle_builder import check_period, fixed_period_wait
from rlt_restart_module.events import CycleJudged, Event, ForceReady, StreamStats, TestEnded
from rlt_restart_module.judgment import Decision, JudgmentConfig, decide, repeatability_error
from rlt_restart_module.params import RestartParams
from rlt_restart_module.stream_core import Segment, StreamConfig, StreamCore

# The events, the counters and the base are imported from here by the node, the offline runner and the tests.
__all__ = ['ConventionalCore', 'CycleJudged', 'Event', 'ForceReady', 'RestartLoadingCore', 'StreamConfig',
           'StreamCore', 'StreamStats', 'TestEnded', 'config_from_params', 'make_core']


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
        self._queue.append(Segment(cycle, attempt, Phase.LOAD, 0, len(load), load))
        self._queue.append(Segment(cycle, attempt, Phase.RESET, -1, self.reset_samples,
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
            self._queue.append(Segment(self._cycle, self._attempt, Phase.WAIT, -1, count, None, self.d0))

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
                self._queue.append(Segment(k, 1, Phase.WAIT, -1, w, None, self._last_command))
            d_from = self.targets[k - 1] if k > 0 else self.d0
            ramp = self.builder.ramp(d_from, self.targets[k])
            self._queue.append(Segment(k + 1, 1, Phase.LOAD, 0, len(ramp), ramp, end_of_cycle=True))
            self._state = 'await_force'
            self._ramp_filled = 0
            self._ramp_disturbed = 0
            return True
        if self._state == 'advance':
            self._step += 1
            self._wait_cycle = self._step
            if self._step == self.total_steps:
                self._queue.append(Segment(self._step, 1, Phase.RESET, -1, self.reset_samples,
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
