"""What the stream cores report: the events of :meth:`StreamCore.on_measurements
<rlt_restart_module.stream_core.StreamCore.on_measurements>` and the whole test's counters.

Pure data, no logic: the events are frozen (the ROS node turns them into messages, the offline runner into its
record); :class:`StreamStats` is counted up by the core as the test goes.
"""

from __future__ import annotations

from dataclasses import dataclass

from rlt_restart_module.judgment import Decision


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

