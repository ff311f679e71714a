"""The conventional RTHT's stream state machine, pure Python: each target ramped over one step, continuing from
the last, holding when the next one is late; driven as :class:`rlt_restart_module.core.RestartLoadingCore` is
(the node and the offline runner import both from :mod:`rlt_restart_module.core`)."""

from __future__ import annotations

import math

from rlt_common.stream import Measurements, Phase
from rlt_common.timebase import samples_until
from rlt_restart_module.events import Event, ForceReady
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
                                            self._reset_from(self.history(len(self.targets)))))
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
