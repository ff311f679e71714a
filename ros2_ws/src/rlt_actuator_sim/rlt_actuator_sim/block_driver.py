"""The accelerated driver: each block is played when it arrives, at once (the sample index is the only clock)."""

from __future__ import annotations

from rlt_actuator_sim.driver import Driver
from rlt_actuator_sim.hardware import play_block
from rlt_actuator_sim.playback import end_outcome
from rlt_common.errors import RltError
from rlt_common.stream import Phase, Setpoints


class BlockDriver(Driver):
    """Block-synchronous playback from the executor (arguments: :class:`~rlt_actuator_sim.driver.Driver`).

    A block is checked, played, its measurements published and checked; a violation plays the bounded return to
    the initial state at once and ends ABORTED.
    """

    def push(self, sp: Setpoints) -> None:
        if self.outcome is not None:
            return
        try:
            self.limits.check_setpoints(sp)
            m = play_block(self.hw, sp)
        except RltError as exc:
            self.abort(str(exc))
            return
        self.emit(m)
        try:
            self.limits.check_measurements(m.displacement, m.force, f'cycle {sp.cycle}, sample {sp.sample_index}')
        except RltError as exc:
            self.abort(str(exc))
            return
        if sp.end_of_test:
            self.outcome = end_outcome(sp, f'{self.hw.samples_played} samples', self.cause())

    def abort(self, reason: str) -> None:
        """Play the bounded return to the initial state now; it is kept for the record (:attr:`abort_block`)."""
        if self.outcome is not None:
            return
        lim = self.limits
        note = 'specimen returned to the initial state and at rest'
        try:
            u = self.rest(lim.last_command, lim.before_last_command)
            sp = Setpoints(cycle=0, attempt=1, phase=Phase.RESET, sample_index=self.hw.samples_played, cycle_sample=0,
                           count=len(u), held=False, end_of_cycle=False, end_of_test=True, command=u)
            self.abort_block = play_block(self.hw, sp)
        except RltError as exc:
            self.hw.abort()
            note = f'the return to rest failed ({exc}); the hardware was told to return on its own'
        self.outcome = (False, f'{reason}; {note}')

    def hardware_lost(self, why: str) -> None:
        if self.outcome is None:
            self.outcome = (False, f'{why}; the controller returns the specimen to the initial state itself')
