"""The compensated loads of restart loading's core, pure Python: the part of
:class:`~rlt_restart_module.core.RestartLoadingCore` that asks the compensator
(:class:`~rlt_restart_module.restart_compensator.RestartCompensator`) for a load's commands, refuses commands over the
actuator's limits before they start, plays a load the compensator changed twice so the judgment compares two loads
of one motion (docs/compensation.md), runs the pre-test identification run and counts each load's tracking.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rlt_common.stream import Phase
from rlt_restart_module.compensation import limit_violation, preload_scipy
from rlt_restart_module.events import CycleJudged, Event, ForceReady
from rlt_restart_module.identification import ModelFit, PretestRun
from rlt_restart_module.judgment import Decision
from rlt_restart_module.restart_compensator import LoadTracking, RestartCompensator, command_change, force_fields
from rlt_restart_module.stream_core import Segment, StreamConfig, StreamCore
from rlt_restart_module.window import LoadSpan, shared


class CompensatedCore(StreamCore):
    """The base of :class:`~rlt_restart_module.core.RestartLoadingCore`: its compensation (see the module's text).

    The attributes annotated here are the restart core's buffer (the load being measured) and the judgment's
    previous accepted load, which that class sets as a test goes.
    """

    _state: str
    _cycle: int
    _attempt: int
    _decisions: dict[tuple[int, int], Decision]
    _buf_key: tuple[int, int] | None
    _buf_force: np.ndarray
    _buf_span: LoadSpan
    _buf_window: int
    _previous_force: np.ndarray | None
    _previous_span: LoadSpan
    _previous_window: int
    _widened: int
    _widening: bool

    def __init__(self, config: StreamConfig, paced: bool) -> None:
        super().__init__(config, paced)
        self.compensator = RestartCompensator(config.compensation, self.n, config.sample_period, config.dt, self.d0,
                                              config.identify_every if config.fitting else 0, config.fitting)
        if config.identification_run > 0:
            preload_scipy()  # the pre-test run's fit, at cycle 0: imported now, before the test
        self.tracking_log: list[LoadTracking] = []  # every measured load's, in order
        self._buf_command = self._buf_desired = self._buf_disp = self._previous_command = np.empty(0)
        self._buf_tracking: LoadTracking | None = None
        self._pretest: PretestRun | None = None
        self.pretest_fit: ModelFit | None = None  # the identification run's
        # the next attempt replays the last load; the one in the buffer is a replay; this cycle has been replayed
        self._replay = self._buf_replay = self._replayed = False

    def compensation_fields(self, ev: ForceReady) -> dict[str, Any]:  # with the latest identification
        return force_fields(ev.tracking, self.compensator.latest_fit, ev.replays)

    def _compensated_within_limits(self, cycle: int, attempt: int, load: np.ndarray, reset: np.ndarray) -> bool:
        """A compensated load that would break one of the actuator's limits is never sent: the test stops at rest."""
        c, w = self.config, self.config.window
        why = limit_violation(np.concatenate((load, reset[:2])), self.d0, c.sample_period, c.stroke_limit,
                              w.velocity_limit, w.acceleration_limit, c.jump_limit)
        return self._refuse(f'cycle {cycle}, attempt {attempt}: the {self.compensator.mode.value} compensator\'s '
                            f'load is refused before it starts: {why}') if why else True

    def _refuse(self, reason: str) -> bool:
        """Stop the test at rest for ``reason`` before anything of the planned load is sent (False)."""
        self.abort(reason)
        self._state = 'done'
        return False

    def _queue_wait(self, count: int) -> None:
        if count > 0:
            self._queue.append(Segment(self._cycle, self._attempt, Phase.WAIT, -1, count, None, self.d0))

    def _queue_pretest(self) -> bool:
        """The pre-test identification run as cycle 0's load, then a settle at rest; its fit sets the model."""
        c, w = self.config, self.config.window
        run = self._pretest = PretestRun(c.identification_run, c.identification_amplitude,
                                         c.identification_max_frequency, c.sample_period, self.d0)
        why = limit_violation(run.command, self.d0, c.sample_period, c.stroke_limit, w.velocity_limit,
                              w.acceleration_limit, c.jump_limit)
        if why:
            return not self._refuse(f'the identification run is refused before it starts: {why}: lower '
                                    'identification_amplitude or identification_max_frequency')
        self._queue.append(Segment(0, 1, Phase.LOAD, 0, len(run.command), run.command))
        self._queue_wait(max(self.reset_samples, self.settle_samples))
        return True

    def _commands_changed(self) -> bool:
        """The commands changed over the judged history by more than ``replay_tolerance``: once per cycle."""
        both = shared(self._buf_span, self._previous_span) if self._previous_force is not None else None
        if not self.compensator.active or self._replayed or both is None:
            return False
        now, before = self._buf_command[both[0]], self._previous_command[both[1]]
        return command_change(now, before, self.d0) > self.config.replay_tolerance

    def _keep_as_previous(self) -> None:
        """The load in the buffer is the one the next judgment compares with."""
        self._previous_force, self._previous_span = self._buf_force, self._buf_span
        self._previous_window, self._previous_command = self._buf_window, self._buf_command

    def _replay_load(self, cycle: int, attempt: int, error: float) -> list[Event]:
        """This load becomes the judgment's reference and its commands are played again (not an attempt): what
        must repeat is the specimen's force under one motion."""
        self._keep_as_previous()
        self._replay = self._replayed = self._widening = True
        self._widened += 1
        self.stats.replays += 1
        self._buf_key = None
        self._decisions[(cycle, attempt)] = Decision.REPEAT
        return [CycleJudged(cycle, attempt, error, Decision.REPEAT, replay=True)]

    def _observe(self, cycle: int, attempt: int) -> None:
        """The compensator learns from the measured load; its tracking is counted."""
        tr = self.compensator.observe(cycle, attempt, self._buf_span, self._buf_command, self._buf_desired,
                                      self._buf_disp, self._buf_replay)
        self._buf_tracking = tr
        self.tracking_log.append(tr)
        self.stats.add_tracking(tr)
