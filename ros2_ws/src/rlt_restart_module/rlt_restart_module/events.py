"""What the stream cores report: the events of :meth:`StreamCore.on_measurements
<rlt_restart_module.stream_core.StreamCore.on_measurements>` and the whole test's counters.

Pure data, no logic: the events are frozen (the ROS node turns them into messages, the offline runner into its
record); :class:`StreamStats` is counted up by the core as the test goes.
"""

from __future__ import annotations

from dataclasses import dataclass

from rlt_restart_module.judgment import Decision
from rlt_restart_module.restart_compensator import LoadTracking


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
    window: float = 0.0  #: W of the load that gave the force (s); 0: a full restart
    window_check_error: float = float('nan')  #: the window check's error at this step; NaN: not checked
    window_checks_failed: int = 0  #: checks at this step that disagreed (each made the window longer)
    repeats: int = 0  #: loads of this step that the repeatability judgment asked for again (not the window's)
    tracking: LoadTracking | None = None  #: how the load that gave the force tracked its desired path
    replays: int = 0  #: loads of this step played again because the compensator had changed their commands


@dataclass(frozen=True)
class CycleJudged:
    """Outcome of one attempt's repeatability check."""

    cycle: int
    attempt: int
    error: float
    decision: Decision
    underruns: int = 0
    replay: bool = False  #: the compensator changed the commands: the load is played again, not judged


@dataclass(frozen=True)
class WindowChecked:
    """A window check at cycle ``cycle``: the force at d_i from the window against a longer loading's.

    Attributes:
        window: W of the checked force (s).
        check_window: The longer loading's window (s); 0: a full restart from t = 0.
        force: The checked force (N).
        check_force: The longer loading's (N).
        error: |force - check_force| / max(|check_force|, F_floor) (-).
        passed: ``error`` within the judgment's tolerance; otherwise the window becomes ``check_window``.
    """

    cycle: int
    attempt: int
    window: float
    check_window: float
    force: float
    check_force: float
    error: float
    passed: bool


@dataclass(frozen=True)
class TestEnded:
    """The last block has been measured: the specimen is at rest at the initial state."""

    aborted: bool
    reason: str
    sample_index: int


Event = ForceReady | CycleJudged | WindowChecked | TestEnded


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
    windowed: int = 0  #: cycles whose force came from a window (accepted attempts)
    runup_samples: int = 0  #: load samples that were run-ups
    window_checks: int = 0
    window_checks_failed: int = 0
    check_samples: int = 0  #: load samples of the check attempts
    runup_velocity: float = 0.0  #: largest |velocity| of the run-ups (m/s, of the continuous quintic)
    runup_acceleration: float = 0.0  #: largest |acceleration| of the run-ups (m/s^2)
    replays: int = 0  #: loads played again because the compensator had changed their commands
    compensator_seconds_max: float = 0.0  #: the compensator's longest wall time for one load (s)
    compensator_seconds: float = 0.0  #: its total (s)
    tracking_sq: float = 0.0  #: sum over loads' history samples of (x - p)^2 (m^2)
    desired_sq: float = 0.0  #: and of (p - d_0)^2 (m^2): tracking NRMS = sqrt(tracking_sq / desired_sq)

    def add_tracking(self, tr: LoadTracking) -> None:
        """Count a measured load's tracking and the compensator's time for it."""
        self.tracking_sq += tr.tracking_rms**2 * tr.samples
        self.desired_sq += tr.desired_rms**2 * tr.samples
        self.compensator_seconds += tr.seconds
        self.compensator_seconds_max = max(self.compensator_seconds_max, tr.seconds)
