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

#: Blocks that may be in flight on a stream topic; the QoS history depth of the stream topics
#: (:data:`rlt_common.qos.STREAM`). The sender's credit window must stay below it.
STREAM_DEPTH = 256


class Phase(IntEnum):
    """Stage of a restart cycle (values match ``rlt_msgs/SetpointBlock.PHASE_*``)."""

    LOAD = 0
    RESET = 1
    WAIT = 2


@dataclass(frozen=True)
class Setpoints:
    """A block of actuator commands.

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
    held: bool
    end_of_cycle: bool
    end_of_test: bool
    command: np.ndarray
    aborted: bool = False


@dataclass(frozen=True)
class Measurements:
    """Measurements for one :class:`Setpoints` block, same indexing.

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
