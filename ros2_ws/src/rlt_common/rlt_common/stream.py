"""The setpoint/measurement stream as plain data (no rclpy): what the restart-loading core produces, what
a hardware interface consumes, and what comes back.

A block covers ``count`` consecutive samples at the sample period. It carries either one command value per
sample, or (``held``) one value kept for all ``count`` samples; a held block's measurement has one entry,
read at its last sample. Measurements are read at each sample's tick, before that sample's command acts.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from rlt_common.errors import ProtocolError

#: Blocks that may be in flight on a stream topic; the QoS history depth of the stream topics
#: (:data:`rlt_common.qos.STREAM`). The sender's credit window must stay below it.
STREAM_DEPTH = 256


class Phase(IntEnum):
    """Stage of a restart cycle (values match ``rlt_msgs/SetpointBlock.PHASE_*``)."""

    LOAD = 0
    RESET = 1
    WAIT = 2


@dataclass(frozen=True, kw_only=True)
class Setpoints:
    """A block of actuator commands, built by keyword; its shape is checked at construction.

    Attributes:
        cycle: RLT: step i whose history this cycle loads; RTHT: the step being ramped to.
        attempt: 1-based attempt of the cycle.
        phase: :class:`Phase`.
        sample_index: Index of the first sample since the start of the test.
        cycle_sample: Index of the first sample within the cycle.
        count: Number of samples covered.
        held: The single ``command`` value is kept for ``count`` samples.
        end_of_cycle: Last block of this attempt.
        end_of_test: Last block of the test (ends with the specimen at its initial state).
        command: Shape ``(count,)``, or ``(1,)`` if held; m.
        aborted: The test has been aborted; this block is part of the bounded return to rest (an
            ``end_of_test`` block with it ends an aborted test, not a finished one).
    """

    cycle: int
    attempt: int
    phase: Phase
    sample_index: int
    cycle_sample: int
    count: int
    command: np.ndarray
    held: bool = False
    end_of_cycle: bool = False
    end_of_test: bool = False
    aborted: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.phase, Phase):
            try:
                object.__setattr__(self, 'phase', Phase(self.phase))
            except ValueError:
                raise ProtocolError(f'Setpoints: no phase {self.phase!r} (sample {self.sample_index})') from None
        shape = np.shape(self.command)
        if self.count < 1:
            raise ProtocolError(f'Setpoints: count must be >= 1, got {self.count} (sample {self.sample_index})')
        want = (1,) if self.held else (self.count,)
        if shape != want:
            raise ProtocolError(f'Setpoints: command has shape {shape}, expected {want} for a '
                             f'{"held" if self.held else "streamed"} block of {self.count} samples '
                             f'(sample {self.sample_index})')


@dataclass(frozen=True, kw_only=True)
class Measurements:
    """Measurements for one :class:`Setpoints` block, same indexing; built by keyword, shapes checked.

    Attributes:
        setpoints: The block they answer.
        displacement: Shape ``(len(command),)``; m.
        velocity: Same shape; m/s.
        force: Same shape; N.
        underruns: Samples of the block that were not at the actuator in time and were played as a hold of
            the previous command instead (real time only; 0 when played as commanded).
    """

    setpoints: Setpoints
    displacement: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    underruns: int = 0

    def __post_init__(self) -> None:
        want = np.shape(self.setpoints.command)
        for name in ('displacement', 'velocity', 'force'):
            shape = np.shape(getattr(self, name))
            if shape != want:
                raise ProtocolError(f'Measurements: {name} has shape {shape}, expected {want} (the commands of '
                                 f'the block at sample {self.setpoints.sample_index})')
