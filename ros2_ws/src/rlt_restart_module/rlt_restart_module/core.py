"""Stream state machines of the restart-loading node, pure Python.

:class:`RestartLoadingCore` implements restart loading (RTHT-RLT); :class:`ConventionalCore` implements the
conventional RTHT on the same stream (each target ramped over one step, holding when the next one is late).
Both turn targets into blocks of setpoints and measurements into restoring forces, and both are driven
the same way by the ROS node and by the offline runner:

* :meth:`StreamCore.add_target` when the numerical substructure delivers d_i;
* :meth:`StreamCore.next_block` to get the next setpoints (``None``: nothing can be sent yet);
* :meth:`StreamCore.on_measurements` with each block's measurements, in order; it returns
  :class:`ForceReady`, :class:`CycleJudged` and :class:`TestEnded` events.

Test time is the sample count times the sample period. Accelerated (``paced=False``), a wait is sized from the
target's availability stamp and sent as one held block; in real time (``paced=True``) the stream never stops: it
holds the last command, in blocks as long as the caller asks (the node streams ahead of the actuator). A real-time
load that the actuator paused in (underruns: the stream was late) is repeated as if it had failed the judgment.
A compensator (:mod:`rlt_restart_module.restart_compensator`) may replace a load's commands; a load it changed is
played twice before it is judged (docs/compensation.md).

Indexing: cycle i loads d_0 .. d_i; its force is the one read at the load's last sample (command d_i).
Waits after cycle i's reset carry cycle number i; cycle 0 is the wait for the first target.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np

from rlt_common.errors import ConfigError
from rlt_common.modes import Method
from rlt_common.stream import Measurements, Phase
from rlt_common.timebase import samples_until, seconds_to_samples
from rlt_restart_module.compensated_core import CompensatedCore
from rlt_restart_module.conventional import ConventionalCore
from rlt_restart_module.cycle_builder import check_period, fixed_period_wait
from rlt_restart_module.events import CycleJudged, Event, ForceReady, StreamStats, TestEnded, WindowChecked
from rlt_restart_module.judgment import Decision, decide, repeatability_error
from rlt_restart_module.params import config_from_params
from rlt_restart_module.stream_core import Segment, StreamConfig, StreamCore
from rlt_restart_module.window import LoadSpan, runup_refusal, shared, window_check_error

__all__ = ['ConventionalCore', 'CycleJudged', 'Event', 'ForceReady', 'RestartLoadingCore', 'StreamConfig',
           'StreamCore', 'StreamStats', 'TestEnded', 'WindowChecked', 'config_from_params', 'make_core']


class RestartLoadingCore(CompensatedCore):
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
        # The restart window (all 0: full restarts, the paper's path untouched).
        w = config.window
        w.validate(config.dt, config.sample_period)
        self._window_steps = round(w.window / config.dt) if w.enabled else 0  # current W / dt; 0: full
        self._runup_samples = seconds_to_samples(w.runup_duration, config.sample_period) if w.enabled else 0
        self._windowed_accepted = 0  # windowed cycles accepted so far (every K-th is checked)
        self._buf_span = LoadSpan(0, 0, 0)
        self._buf_check = False  # the attempt in the buffer is a window check's longer loading
        self._buf_window = 0  # its window in steps as loaded (0: from t = 0, also when the history was shorter)
        self._buf_nominal = 0  # the window it was asked for (steps)
        self._previous_span = LoadSpan(0, 0, 0)
        self._previous_window = 0  # the previous accepted load's window as loaded (steps; 0: from t = 0)
        self._widened = 0  # attempts of this cycle repeated with a longer window (not counted by the judgment)
        self._widening = False  # the REPEAT awaiting _plan is a reload with a longer window, not the judgment's
        self._repeats = 0  # this cycle's loads repeated by the judgment
        self._check_due: int | None = None  # window (steps, 0: full) of the check attempt to run next
        self._pending: ForceReady | None = None  # the windowed force awaiting its check
        self.window_history: list[WindowChecked] = []
        self._check_redos = 0  # disturbed loads of the check under way

    @property
    def load_span(self) -> LoadSpan:
        """Where the latest attempt's load sits on the history (one attempt is loaded at a time: the next one
        starts after this one's judgment, so the load being streamed is this one)."""
        return self._buf_span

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

    def _start_attempt(self, cycle: int, attempt: int, window_steps: int | None = None, check: bool = False) -> None:
        history = self.history(cycle)
        ws = self._window_steps if window_steps is None else window_steps
        if ws > 0:
            load, span = self.builder.windowed_load(history, ws, self._runup_samples, self.config.sample_period)
        else:
            load, span = self.builder.load(history), LoadSpan(0, 0, self.n * cycle)
        if span.offset and not self.compensator.active and not self._runup_within_limits(cycle, history, span):
            return
        # a replay plays the same commands again: the judgment compares two loads of one motion
        load, desired = (self._buf_command, self._buf_desired) if self._replay else \
            self.compensator.command(history, span, load)
        self._buf_replay, self._replay = self._replay, False
        reset = self._reset_from(history, float(load[-1]) if self.compensator.active else None)
        if self.compensator.active and not self._compensated_within_limits(cycle, attempt, load, reset):
            return
        self._buf_command, self._buf_desired, self._buf_disp = load, desired, np.empty(len(load))
        self._buf_span, self._buf_check, self._buf_window, self._buf_nominal = span, check, ws if span.offset else 0, ws
        self.stats.runup_samples += 0 if check else span.offset  # a check's run-up is the check's cost
        self.stats.check_samples += len(load) if check else 0
        self._queue.append(Segment(cycle, attempt, Phase.LOAD, 0, len(load), load))
        self._queue.append(Segment(cycle, attempt, Phase.RESET, -1, self.reset_samples, reset, end_of_cycle=True))
        self._cycle, self._attempt = cycle, attempt
        self._wait_cycle, self._wait_attempt = cycle, attempt
        self._load_reset_len = len(load) + self.reset_samples
        self._buf_key = (cycle, attempt)
        self._buf_force = np.empty(len(load))
        self._buf_filled = 0
        self._buf_disturbed = 0
        self._state = 'await_judgment'
        self.stats.attempts += 1

    def _runup_within_limits(self, cycle: int, history: np.ndarray, span: LoadSpan) -> bool:
        """A run-up faster than the actuator's limits is never sent: the test stops at rest (False)."""
        vmax, amax, why = runup_refusal(self.d0, history, span, self.n, self.config.dt, self.config.window)
        st = self.stats
        st.runup_velocity, st.runup_acceleration = max(st.runup_velocity, vmax), max(st.runup_acceleration, amax)
        return self._refuse(f'cycle {cycle}: {why}') if why else True

    def _plan(self) -> bool:
        if self._state == 'await_target':
            k = self._cycle
            if len(self.targets) <= k:
                return False
            if k == 0 and self.config.identification_run > 0 and self._pretest is None:
                return self._queue_pretest()
            self._queue_wait(self._wait_samples(self.available_at[k]))
            self._widened = self._repeats = 0
            self._replayed = False
            self._start_attempt(k + 1, 1)
            return True
        if self._state == 'await_judgment':
            decision = self._decisions.pop((self._cycle, self._attempt), None)
            if decision is None:
                return False
            if decision is Decision.REPEAT:
                if not self._widening:
                    self.stats.repeats += 1
                    self._repeats += 1
                self._widening = False
                self._queue_wait(self._wait_samples(None))
                self._start_attempt(self._cycle, self._attempt + 1)
                return True
            if self._check_due is not None:  # the windowed force is checked against a longer loading first
                ws, self._check_due = self._check_due, None
                self._queue_wait(self._wait_samples(None))
                self._start_attempt(self._cycle, self._attempt + 1, ws, check=True)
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
        if sp.cycle == 0 and self._pretest is not None:  # the identification run
            if self._pretest.take(sp.cycle_sample, m.displacement):
                self.pretest_fit = self.compensator.pretest(self._pretest.command, self._pretest.measured)
            return []
        if (sp.cycle, sp.attempt) != self._buf_key:
            return []
        start = sp.cycle_sample
        self._buf_force[start:start + sp.count] = m.force
        self._buf_disp[start:start + sp.count] = m.displacement
        self._buf_filled += sp.count
        if m.underruns and start > 0:
            self._buf_disturbed += m.underruns  # the specimen paused mid-load: not the dynamic response
        if self._buf_filled < len(self._buf_force):
            return []
        self._buf_last = (float(m.displacement[-1]), float(m.velocity[-1]))
        cycle, attempt = sp.cycle, sp.attempt
        self._observe(cycle, attempt)
        if self._buf_check:
            return self._on_check(m)
        error = self._repeatability()
        disturbed = self._buf_disturbed
        if not disturbed and self._commands_changed():
            return self._replay_load(cycle, attempt, error)
        decision = decide(math.inf if disturbed else error, attempt - self._widened, self.config.judgment)
        if math.isfinite(error):
            self.stats.max_repeatability_error = max(self.stats.max_repeatability_error, error)
        self.stats.disturbed += int(disturbed > 0)
        events: list[Event] = [CycleJudged(cycle, attempt, error, decision, disturbed)]
        self._buf_key = None
        if decision in (Decision.REPEAT, Decision.ABORT) and not disturbed and self._buf_window:
            # A windowed load that the previous accepted one does not repeat over the history both share: the
            # window is too short for this specimen (what it forgets differs as the window slides on), or the
            # specimen does not repeat at all. The window is doubled and the cycle loaded again, not counted as
            # an attempt; once the loads are from t = 0 the judgment alone decides, as in the paper.
            events.append(self._window_failed(WindowChecked(
                cycle, attempt, self._buf_window * self.config.dt, self._previous_window * self.config.dt,
                float(m.force[-1]), math.nan, error, False), 2 * self._buf_nominal))
            self._widened += 1
            self._widening = True
            self._decisions[(cycle, attempt)] = Decision.REPEAT
            # Which of the two forgot too much is not known: the longer load is judged against the next cycle.
            self._previous_force = None
            return events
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
        self._keep_as_previous()
        idx = self.sample_offset + sp.sample_index + sp.count - 1
        ready = ForceReady(cycle, float(m.force[-1]), self._buf_last[0], self._buf_last[1], float(sp.command[-1]),
                           attempt, error, flagged, idx, idx * self.config.sample_period,
                           window=self._buf_window * self.config.dt, window_checks_failed=self._failed_at(cycle),
                           repeats=self._repeats, tracking=self._buf_tracking,
                           replays=int(self._replayed))
        if self._buf_window and self._windowed_accepted % self.config.window.check_every == 0:
            self._pending, self._check_due = ready, 2 * self._buf_nominal  # a longer loading first
            return events
        self._windowed_accepted += int(self._buf_window > 0)
        self.stats.windowed += int(self._buf_window > 0)
        events.append(ready)
        return events

    def _failed_at(self, cycle: int) -> int:
        """Window checks of ``cycle`` that disagreed (the last few of the log: they are in cycle order)."""
        return sum(not c.passed for c in itertools.takewhile(lambda c: c.cycle == cycle, reversed(self.window_history)))

    def _window_failed(self, checked: WindowChecked, longer: int) -> WindowChecked:
        """Record a check that disagreed and make ``longer`` (steps) the window for the rest of the test; the
        next windowed cycle is checked again."""
        self.window_history.append(checked)
        self.stats.window_checks += 1
        self.stats.window_checks_failed += 1
        self._window_steps = longer
        self._windowed_accepted = 0
        return checked

    def _repeatability(self) -> float:
        """e_i over the history this load shares with the previous accepted one (run-ups excluded)."""
        if self._previous_force is None:
            return math.nan
        both = shared(self._buf_span, self._previous_span)
        if both is None:
            return math.nan
        return repeatability_error(self._buf_force[both[0]], self._previous_force[both[1]],
                                   self.config.judgment.force_floor)

    def _on_check(self, m: Measurements) -> list[Event]:
        """A check's longer loading has been measured: compare its force at d_i with the pending one's."""
        pending, sp, dt = self._pending, m.setpoints, self.config.dt
        assert pending is not None
        j = self.config.judgment
        self._decisions[(sp.cycle, sp.attempt)] = Decision.ACCEPT
        self._buf_key = None
        if self._buf_disturbed:  # the specimen paused in the check's load: its force says nothing; load it again
            self.stats.disturbed += 1
            self._check_redos += 1
            if self._check_redos >= j.max_attempts:
                self.abort(f'cycle {sp.cycle}: the window check\'s load paused for {self._buf_disturbed} samples '
                           f'(stream underrun) at every try')
                return []
            self._check_due = self._buf_nominal
            return []
        self._check_redos = 0
        check_force = float(m.force[-1])
        error = window_check_error(pending.force, check_force, j.force_floor)
        passed = error <= j.tolerance
        checked = WindowChecked(sp.cycle, sp.attempt, pending.window, self._buf_window * dt, pending.force,
                                check_force, error, passed)
        events: list[Event] = [checked]
        if passed:
            self.window_history.append(checked)
            self.stats.window_checks += 1
        else:
            # The window was too short for this specimen: the longer one is the window from now on, and its
            # force this cycle's; a windowed one is checked in turn, until two agree or one loads from t = 0.
            self._window_failed(checked, self._buf_nominal)
            self._keep_as_previous()
            idx = self.sample_offset + sp.sample_index + sp.count - 1
            pending = ForceReady(sp.cycle, check_force, self._buf_last[0], self._buf_last[1],
                                 float(sp.command[-1]), sp.attempt, pending.repeatability_error, pending.flagged,
                                 idx, idx * self.config.sample_period, window=self._buf_window * dt,
                                 repeats=self._repeats, tracking=self._buf_tracking,
                           replays=int(self._replayed))
            if self._buf_window:
                self._pending, self._check_due = pending, 2 * self._buf_nominal
                return events
        self._pending = None
        self._windowed_accepted += int(pending.window > 0)
        self.stats.windowed += int(pending.window > 0)
        events.append(dataclasses.replace(pending, attempts=sp.attempt, window_check_error=error,
                                          window_checks_failed=self._failed_at(sp.cycle)))
        return events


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
