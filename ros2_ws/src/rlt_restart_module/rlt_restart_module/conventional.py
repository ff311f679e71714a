"""The conventional RTHT's stream state machine, pure Python: each target ramped over one step, continuing from
the last, holding when the next one is late; driven as :class:`rlt_restart_module.core.RestartLoadingCore` is
(the node and the offline runner import both from :mod:`rlt_restart_module.core`)."""

from __future__ import annotations

import math

import numpy as np

from rlt_common.stream import Measurements, Phase
from rlt_common.timebase import samples_until
from rlt_restart_module.compensation import Compensation, limit_violation
from rlt_restart_module.events import Event, ForceReady
from rlt_restart_module.rtht_compensation import AdaptiveTimeSeries, PolynomialExtrapolation, lead_of
from rlt_restart_module.stream_core import Segment, StreamConfig, StreamCore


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
        c = config
        comp = c.compensation
        lead = lead_of(comp.model, c.sample_period)
        self.compensator: PolynomialExtrapolation | AdaptiveTimeSeries | None = None
        if comp.mode is Compensation.POLYNOMIAL:
            self.compensator = PolynomialExtrapolation(lead, c.dt, self.n, self.d0)
        elif comp.mode is Compensation.ATS:
            self.compensator = AdaptiveTimeSeries(lead, c.dt, self.n, c.sample_period, self.d0)
        self._ramp_command = np.empty(self.n)
        self._ramp_disp = np.empty(self.n)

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
            held = (self._last_command,) * 2 if w > 0 else (self._prev_command, self._last_command)
            if self.compensator is not None and not self._compensated_within_limits(k + 1, ramp, held):
                return True
            self._queue.append(Segment(k + 1, 1, Phase.LOAD, 0, len(ramp), ramp, end_of_cycle=True))
            self._state = 'await_force'
            self._ramp_filled = 0
            self._ramp_disturbed = 0
            return True
        if self._state == 'advance':
            self._step += 1
            self._wait_cycle = self._step
            if self._step == self.total_steps:
                last = self._last_command if self.compensator is not None else None  # a compensated ramp's end
                self._queue.append(Segment(self._step, 1, Phase.RESET, -1, self.reset_samples,
                                            self._reset_from(self.history(len(self.targets)), last)))
                self._queue_end()
                self._state = 'done'
                return True
            self._state = 'await_target'
            return self._plan()
        return False

    def _compensated_within_limits(self, step: int, ramp: np.ndarray, before: tuple[float, float]) -> bool:
        """Compensate ``ramp`` in place (``before``: the two commands before it, m); a ramp that would break one of
        the actuator's limits is never sent: the test stops, returning to rest from where it is."""
        assert self.compensator is not None
        ramp[:] = self.compensator.ramp(float(ramp[-1]))
        c, w = self.config, self.config.window
        why = limit_violation(ramp, self.d0, c.sample_period, c.stroke_limit, w.velocity_limit, w.acceleration_limit,
                              c.jump_limit, before=before)
        if not why:
            return True
        self.abort(f'step {step}: the {c.compensation.mode.value} compensator\'s ramp is refused before it starts: '
                   f'{why.replace("load sample", "ramp sample")}')
        self._state = 'done'
        return False

    def _on_load(self, m: Measurements) -> list[Event]:
        sp = m.setpoints
        if sp.cycle != self._step + 1:
            return []
        if isinstance(self.compensator, AdaptiveTimeSeries):
            j = sp.cycle_sample
            self._ramp_command[j:j + sp.count] = sp.command
            self._ramp_disp[j:j + sp.count] = m.displacement
            if j + sp.count == self.n:
                self.compensator.observe(self._ramp_command, self._ramp_disp)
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
        idx = self.sample_offset + sp.sample_index + sp.count - 1
        return [ForceReady(sp.cycle, float(m.force[-1]), float(m.displacement[-1]), float(m.velocity[-1]),
                           float(sp.command[-1]), 1, math.nan, flagged, idx, idx * self.config.sample_period)]
