"""Parameters of ``restart_node``; defaults are the paper's simulation case (38-s restart period)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from rlt_common.errors import ConfigError
from rlt_common.modes import ClockMode, Method
from rlt_common.params import RESUME_FILE, RUN_PARAMETERS, Params, ParamSpec, choices
from rlt_common.stream import STREAM_DEPTH
from rlt_restart_module.compensation import (
    RLT_COMPENSATION,
    RTHT_COMPENSATION,
    ActuatorModel,
    Compensation,
    CompensationConfig,
)
from rlt_restart_module.judgment import ExhaustedPolicy, JudgmentConfig
from rlt_restart_module.stream_core import StreamConfig
from rlt_restart_module.window import WindowConfig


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
    ParamSpec('compensation', str, 'none', "Compensation of the loading system's lag: none (the paper); restart "
              'loading: inverse (feedforward inverse of the actuator model on a smooth path through the targets) or '
              'ilc (the inverse plus learning across restart cycles); the conventional RTHT: polynomial (cubic '
              'extrapolation one lag ahead) or ats (the adaptive time series compensator).',
              choices=choices(Compensation)),
    ParamSpec('compensator_natural_frequency', float, 100.0, "The compensator's model of the loading system: its "
              'natural frequency wn (the identified one replaces it once the fit is confident).', 'rad/s', 0.0,
              1.0e5, exclusive_minimum=True),
    ParamSpec('compensator_damping_ratio', float, 0.8, "The model's damping ratio zeta.", '', 0.0, 10.0,
              exclusive_minimum=True),
    ParamSpec('compensator_delay', float, 0.0, "The model's pure delay tau.", 's', 0.0, 0.05),
    ParamSpec('compensator_q_cutoff', float, 40.0, 'Corner frequency of the zero-phase Q-filter that bounds the '
              "inverse's and the learning's gain at high frequency; below the Nyquist frequency.", 'Hz', 0.0, 1.0e5,
              exclusive_minimum=True),
    ParamSpec('ilc_gain', float, 0.8, 'Learning gain gamma of the ilc update c <- Q(c + gamma L e) (L the model '
              'inverse); below 1 is robust to model error.', '', 0.0, 2.0, exclusive_minimum=True),
    ParamSpec('identify_every', int, 0, 'Identify wn, zeta and the delay from the first load long enough to fit and '
              'every K-th load after the last fit '
              '(least squares on the recorded command and measured displacement); 0: never.', '', 0, 1_000_000),
    ParamSpec('replay_tolerance', float, 0.002, 'A compensated load whose commands over the judged history differ from '
              "the previous accepted load's by more than this (RMS, relative to the motion's) is played again with "
              'the same commands, and the judgment compares the two (not an attempt; once per cycle).', '', 0.0,
              1.0),
    ParamSpec('identification_run', float, 0.0, 'Duration of a pre-test identification run before the first cycle: a '
              'chirp about d_0 from 0.5 Hz to identification_max_frequency, faded in and out, checked against the '
              "limits; its fit becomes the compensator's model when confident. 0: none.", 's', 0.0, 600.0),
    ParamSpec('identification_amplitude', float, 0.0005, "Amplitude of the identification run's chirp.", 'm', 0.0,
              0.1, exclusive_minimum=True),
    ParamSpec('identification_max_frequency', float, 20.0, "Highest frequency of the identification run's chirp; "
              'above 0.5 Hz and below the Nyquist frequency.', 'Hz', 0.5, 1.0e4, exclusive_minimum=True),
    ParamSpec('velocity_limit', float, 0.5, "The actuator's command velocity limit (rlt run sets it from the "
              "actuator's): no run-up may exceed it.", 'm/s', 0.0, 1.0e3, exclusive_minimum=True),
    ParamSpec('acceleration_limit', float, 500.0, "The actuator's command acceleration limit (set as "
              'velocity_limit is).', 'm/s^2', 0.0, 1.0e6, exclusive_minimum=True),
    ParamSpec('jump_limit', float, 0.002, "The actuator's largest change between consecutive setpoints (set as "
              'velocity_limit is): a compensated load beyond any of these limits is refused before it starts.', 'm',
              0.0, 10.0, exclusive_minimum=True),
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
) + RUN_PARAMETERS + (RESUME_FILE,)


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
    compensation: Compensation
    compensator_natural_frequency: float  # rad/s
    compensator_damping_ratio: float
    compensator_delay: float  # s
    compensator_q_cutoff: float  # Hz
    ilc_gain: float
    identify_every: int
    replay_tolerance: float
    identification_run: float  # s
    identification_amplitude: float  # m
    identification_max_frequency: float  # Hz
    velocity_limit: float  # m/s
    acceleration_limit: float  # m/s^2
    jump_limit: float  # m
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
    key_file: str
    resume_file: str


def config_from_params(p: RestartParams) -> StreamConfig:
    """StreamConfig from the restart node's parameters (the fixed period applies to restart loading only).

    Raises:
        ConfigError: A compensator the method does not have.
    """
    if p.identification_max_frequency >= 0.5 / p.sample_period:
        raise ConfigError('restart_node', 'identification_max_frequency', f'{p.identification_max_frequency!r} Hz is '
                          f'not below the Nyquist frequency {0.5 / p.sample_period:g} Hz')
    allowed = RLT_COMPENSATION if p.method is Method.RLT else RTHT_COMPENSATION
    if p.compensation not in allowed:
        raise ConfigError('restart_node', 'compensation', f'{p.compensation.value!r} is not a compensator of the '
                          f'{p.method.value} method (it has: {", ".join(c.value for c in allowed)})')
    cfg = StreamConfig(
        sample_period=p.sample_period, dt=p.dt, initial_displacement=p.initial_displacement,
        reset_duration=p.reset_duration, reset_profile=p.reset_profile.value,
        cycle_period=p.cycle_period if p.method is Method.RLT else 0.0, settle_time=p.settle_time,
        stroke_limit=p.stroke_limit, abort_velocity=p.abort_velocity, abort_acceleration=p.abort_acceleration,
        judgment=JudgmentConfig(p.repeat_tolerance, p.force_floor, p.max_attempts, p.exhausted_policy),
        window=WindowConfig(p.restart_window if p.method is Method.RLT else 0.0, p.runup_duration,
                            p.window_check_every, p.velocity_limit, p.acceleration_limit),
        compensation=CompensationConfig(
            p.compensation, ActuatorModel(p.compensator_natural_frequency, p.compensator_damping_ratio,
                                          p.compensator_delay), p.compensator_q_cutoff, p.ilc_gain),
        identify_every=p.identify_every, jump_limit=p.jump_limit, replay_tolerance=p.replay_tolerance,
        identification_run=p.identification_run if p.method is Method.RLT else 0.0,
        identification_amplitude=p.identification_amplitude,
        identification_max_frequency=p.identification_max_frequency)
    cfg.compensation.validate(p.sample_period)
    return cfg
