"""Parameters of ``restart_node``; defaults are the paper's simulation case (38-s restart period)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from rlt_common.modes import ClockMode, Method
from rlt_common.params import RUN_PARAMETERS, Params, ParamSpec, choices
from rlt_common.stream import STREAM_DEPTH
from rlt_restart_module.judgment import ExhaustedPolicy


class ResetProfile(StrEnum):
    """Shape of the static reset in time."""

    QUADRATIC = 'quadratic'  #: the paper's (1 - tau)^2: it keeps the velocity step at the end of the load
    SMOOTH = 'smooth'  #: a quintic from the load's end position and velocity to d_0 at rest: no step



PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('method', str, 'rlt', 'Loading method: rlt (restart loading) or rtht (conventional, no restarts).',
              choices=choices(Method)),
    ParamSpec('clock', str, 'accelerated', 'Test clock: accelerated (unpaced, flow-controlled) or realtime '
              '(1 kHz wall clock).', choices=choices(ClockMode)),
    ParamSpec('sample_period', float, 0.001, 'Setpoint sample period (1 kHz).', 's', 0.0, 1.0,
              exclusive_minimum=True),
    ParamSpec('dt', float, 0.01, 'Integration step of the numerical substructure; a whole multiple of '
              'sample_period.', 's', 0.0, 10.0, exclusive_minimum=True),
    ParamSpec('initial_displacement', float, 0.0, 'Initial state d_0 the specimen starts, resets and ends at.', 'm',
              -10.0, 10.0),
    ParamSpec('reset_duration', float, 1.0, 'Duration of the static reset to the initial state.', 's', 0.0,
              3600.0, exclusive_minimum=True),
    ParamSpec('reset_profile', str, 'quadratic', 'Shape of the reset in time: quadratic (the paper\'s, a velocity '
              'step at the end of the load) or smooth (from the load\'s end position and velocity to rest).',
              choices=choices(ResetProfile)),
    ParamSpec('cycle_period', float, 38.0, 'Fixed restart period (load + reset + wait); 0 for none.', 's', 0.0,
              1.0e6),
    ParamSpec('settle_time', float, 0.0, 'Least wait at the initial state after each reset.', 's', 0.0, 3600.0),
    ParamSpec('repeat_tolerance', float, 0.02, 'Largest normalised RMS force difference from the previous cycle '
              'over the common history for a cycle to be accepted.', '', 0.0, 1.0e3),
    ParamSpec('force_floor', float, 1.0, 'Floor of the RMS force used to normalise the repeatability error.', 'N',
              0.0, 1.0e9, exclusive_minimum=True),
    ParamSpec('max_attempts', int, 3, 'Loadings allowed per cycle before the exhausted policy applies.', '', 1,
              1000),
    ParamSpec('exhausted_policy', str, 'abort', 'When attempts are exhausted: abort the test or accept the last '
              'attempt with a flag.', choices=choices(ExhaustedPolicy)),
    ParamSpec('restart_window', float, 0.0, 'Restart window W: a cycle runs up from rest to the state at i dt - W '
              'and plays only the last W of the history up to d_i; 0 restarts from t = 0 (the paper). A whole '
              'multiple of dt.', 's', 0.0, 1.0e6),
    ParamSpec('runup_duration', float, 0.5, 'With a window: duration of the quintic run-up from rest at d_0 to the '
              'window\'s start (position, velocity and acceleration matched there).', 's', 0.0, 3600.0),
    ParamSpec('window_check_every', int, 100, 'With a window: the first windowed cycle and every K-th after it '
              'also load a longer window (2 W, or from t = 0) and compare the force at d_i; on disagreement the '
              'window is doubled for the rest of the test.', '', 1, 1_000_000_000),
    ParamSpec('velocity_limit', float, 0.5, "The actuator's command velocity limit (rlt run sets it from the "
              "actuator's): no run-up may exceed it.", 'm/s', 0.0, 1.0e3, exclusive_minimum=True),
    ParamSpec('acceleration_limit', float, 500.0, "The actuator's command acceleration limit (set as "
              'velocity_limit is).', 'm/s^2', 0.0, 1.0e6, exclusive_minimum=True),
    ParamSpec('stroke_limit', float, 0.25, 'Largest |target| accepted; a target beyond it aborts the test.', 'm',
              0.0, 10.0, exclusive_minimum=True),
    ParamSpec('abort_velocity', float, 0.05, 'Speed bound of the return to the initial state when the test aborts '
              '(it first brakes the motion under way, then travels back).', 'm/s', 0.0, 10.0, exclusive_minimum=True),
    ParamSpec('abort_acceleration', float, 10.0, 'Acceleration bound of that return (about 1 g: the motion under '
              'way stops within v^2 / 2a).', 'm/s^2', 0.0, 1.0e4,
              exclusive_minimum=True),
    ParamSpec('heartbeat_period', float, 0.1, 'Period of this node\'s heartbeat on rlt/heartbeat.', 's', 0.01, 10.0),
    ParamSpec('heartbeat_timeout', float, 2.0, 'Silence of the numerical or actuator node (after its first '
              'heartbeat) that aborts the test.', 's', 0.05, 3600.0),
    ParamSpec('block_size', int, 4096, 'Samples per setpoint block in accelerated mode (real time sends 1).', '',
              1, 1_000_000),
    ParamSpec('stream_window', int, 16, 'Setpoint blocks in flight before waiting for their measurements.', '', 1,
              STREAM_DEPTH // 2),
    ParamSpec('record_window', int, 0, 'Accelerated mode: setpoint or measurement blocks the stream may run ahead '
              'of what the recorder reports written (rlt/record_progress); 0: do not wait for a recorder.', '', 0,
              STREAM_DEPTH // 2),
    ParamSpec('stream_period', float, 0.01, 'Real time: period of the stream thread; each tick sends what the '
              'actuator has played since (one integration step of samples per block by default).', 's', 0.0, 0.1,
              exclusive_minimum=True),
    ParamSpec('stream_lead', float, 0.75, 'Real time: how far the stream runs ahead of the measurements it has '
              "received (samples in flight), for commands known in advance; at most the actuator's buffer_depth. "
              'A deeper lead rides out longer stalls of this host; a graceful abort takes effect after it.', 's', 0.0,
              4.0, exclusive_minimum=True),
    ParamSpec('hold_lead', float, 0.75, 'Real time: samples in flight kept when the stream can only hold (waiting for '
              'a target or a judgment). Restart loading waits at the initial state anyway, so a long lead costs '
              'nothing; the conventional RTHT pauses for it at every step, so keep it short there.', 's', 0.0, 4.0,
              exclusive_minimum=True),
    ParamSpec('loop_spin', float, 0.0002, 'Real time: busy-wait before each stream tick, for precision at the cost '
              'of CPU (0: sleep only).', 's', 0.0, 0.001),
    ParamSpec('diagnostics_period', float, 1.0, 'Period of the stream timing published on /diagnostics.', 's', 0.05,
              60.0),
    ParamSpec('peer_timeout', float, 60.0, 'Abort if the actuator does not connect, or stops answering, for this '
              'long.', 's', 0.0, 86400.0, exclusive_minimum=True),
    ParamSpec('exit_on_finish', bool, True, 'Exit once the test has finished or aborted.'),
) + RUN_PARAMETERS


@dataclass(frozen=True)
class RestartParams(Params):
    """The parameters of ``restart_node``, typed and frozen (one field per spec of :data:`PARAMETERS`, in order;
    descriptions, units and ranges are there). Build with :meth:`~rlt_common.params.Params.validated` or
    :meth:`~rlt_common.params.Params.from_values`."""

    SPECS = PARAMETERS

    method: Method
    clock: ClockMode
    sample_period: float  # s
    dt: float  # s
    initial_displacement: float  # m
    reset_duration: float  # s
    reset_profile: ResetProfile
    cycle_period: float  # s
    settle_time: float  # s
    repeat_tolerance: float
    force_floor: float  # N
    max_attempts: int
    exhausted_policy: ExhaustedPolicy
    restart_window: float  # s
    runup_duration: float  # s
    window_check_every: int
    velocity_limit: float  # m/s
    acceleration_limit: float  # m/s^2
    stroke_limit: float  # m
    abort_velocity: float  # m/s
    abort_acceleration: float  # m/s^2
    heartbeat_period: float  # s
    heartbeat_timeout: float  # s
    block_size: int
    stream_window: int
    record_window: int
    stream_period: float  # s
    stream_lead: float  # s
    hold_lead: float  # s
    loop_spin: float  # s
    diagnostics_period: float  # s
    peer_timeout: float  # s
    exit_on_finish: bool
    session: int
    recorded: bool
