"""Parameters of ``actuator_node``; defaults are the paper's loading system and damper."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from rlt_common.modes import ClockMode
from rlt_common.params import RUN_PARAMETERS, Params, ParamSpec, choices
from rlt_common.safety import SafetyLimits


class HardwareKind(StrEnum):
    """What plays the commands."""

    SIMULATED = 'simulated'  #: the simulated actuator and damper, in process
    UDP = 'udp'              #: a real-time controller, through the UDP bridge


class SpecimenKind(StrEnum):
    """The simulated specimen."""

    VISCOUS = 'viscous'    #: the paper's viscous damper R = c sgn(v)|v|^alpha
    MAXWELL = 'maxwell'    #: that dashpot in series with a spring: a viscoelastic damper with a memory
    BOUC_WEN = 'bouc_wen'  #: a hysteretic specimen whose state a restart does not reset


class BridgeMode(StrEnum):
    """How the UDP bridge hands a block to the controller."""

    STREAM = 'stream'  #: each block as it comes
    UPLOAD = 'upload'  #: a whole loading uploaded, then started


PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('hardware', str, 'simulated', 'Hardware backend playing the setpoints: the simulated actuator and '
              'damper, or a UDP bridge to an external real-time controller (or rlt emulator).',
              choices=choices(HardwareKind)),
    ParamSpec('controller_host', str, '127.0.0.1', 'udp: address of the controller.'),
    ParamSpec('controller_port', int, 47000, 'udp: UDP port of the controller.', '', 1, 65535),
    ParamSpec('bridge_mode', str, 'stream', 'udp: stream (each setpoint played on arrival; in real time one per '
              'tick of this node) or upload (each block sent as a numbered trajectory, acknowledged, then played on '
              "the controller's clock; in real time the controller's queue is the look-ahead buffer).",
              choices=choices(BridgeMode)),
    ParamSpec('bridge_timeout', float, 0.02, 'udp: wait for an answer before resending.', 's', 0.0, 10.0,
              exclusive_minimum=True),
    ParamSpec('bridge_retries', int, 50, 'udp: resends of one request before the controller counts as lost.', '',
              0, 100000),
    ParamSpec('controller_heartbeat_period', float, 0.1, 'udp: heartbeat to the controller when nothing else is '
              'sent.', 's', 0.001, 10.0),
    ParamSpec('controller_heartbeat_timeout', float, 1.0, "udp: the controller's silence that aborts the test (the "
              'controller '
              'returns to rest on its own after the same silence of the bridge).', 's', 0.0, 60.0,
              exclusive_minimum=True),
    ParamSpec('max_datagram', int, 1472, 'udp: largest datagram sent (1472: one Ethernet frame; loopback allows '
              '65507).', 'B', 64, 65507),
    ParamSpec('controller_key_file', str, '', 'udp: the lab key (rlt keygen, mode 0600): protocol version 2, every '
              'datagram authenticated. Empty: version 1, unauthenticated, to a controller on loopback only.'),
    ParamSpec('controller_allow_v1', bool, False, 'udp: allow version 1 (unauthenticated) to a controller that is '
              'not on loopback.'),
    ParamSpec('controller_refusal_limit', float, 0.5, 'udp: share of the datagrams received over a second (at least '
              '20 refused) that may be refused before the test aborts.', '', 0.0, 1.0, exclusive_minimum=True),
    ParamSpec('controller_timing_check', bool, True, "udp: check the controller's feedback timing from the data "
              'during the test (docs/controller_protocol.md section 3.3).'),
    ParamSpec('initial_position', float, 0.0, "udp: the case's initial displacement d_0 (rlt run sets it from "
              'restart_node.initial_displacement): the controller must rest there, within 0.1 mm, to arm.', 'm',
              -10.0, 10.0),
    ParamSpec('sample_period', float, 0.001, 'Setpoint sample period (1 kHz).', 's', 0.0, 1.0,
              exclusive_minimum=True),
    ParamSpec('natural_frequency', float, 100.0, 'Actuator natural circular frequency wn of G(s).', 'rad/s',
              0.0, 1.0e5, exclusive_minimum=True),
    ParamSpec('damping_ratio', float, 0.8, 'Actuator damping ratio zeta of G(s).', '', 0.0, 100.0,
              exclusive_minimum=True),
    ParamSpec('damper_coefficient', float, 4000.0, 'Damper coefficient c in R = c sgn(v)|v|^alpha.',
              'N*(s/m)^alpha', 0.0, 1.0e9),
    ParamSpec('damper_exponent', float, 0.5, 'Damper velocity exponent alpha.', '', 0.0, 10.0,
              exclusive_minimum=True),
    ParamSpec('specimen', str, 'viscous', 'Simulated specimen: viscous (the paper\'s damper), maxwell (that dashpot '
              'in series with a spring, relaxation time relaxation_time) or bouc_wen (hysteretic, bouc_wen_*).',
              choices=choices(SpecimenKind)),
    ParamSpec('relaxation_time', float, 0.3, 'Maxwell damper: c / k_d, which sets the spring k_d.', 's', 0.0, 1.0e3,
              exclusive_minimum=True),
    ParamSpec('bouc_wen_stiffness', float, 2.0e5, 'Bouc-Wen: initial stiffness k.', 'N/m', 0.0, 1.0e12,
              exclusive_minimum=True),
    ParamSpec('bouc_wen_post_yield_ratio', float, 0.1, 'Bouc-Wen: post-yield stiffness ratio a.', '', 0.0, 0.999),
    ParamSpec('bouc_wen_A', float, 1.0, 'Bouc-Wen: A.', '', 0.0, 1.0e6, exclusive_minimum=True),
    ParamSpec('bouc_wen_beta', float, 150.0, 'Bouc-Wen: beta.', '1/m', -1.0e9, 1.0e9),
    ParamSpec('bouc_wen_gamma', float, 50.0, 'Bouc-Wen: gamma (beta + gamma > 0).', '1/m', -1.0e9, 1.0e9),
    ParamSpec('bouc_wen_n', float, 1.0, 'Bouc-Wen: smoothness n.', '', 1.0, 20.0),
    ParamSpec('stroke_limit', float, 0.25, 'Largest |command| the actuator accepts.', 'm', 0.0, 10.0,
              exclusive_minimum=True),
    ParamSpec('displacement_noise', float, 0.0, 'Standard deviation of displacement measurement noise.', 'm',
              0.0, 1.0),
    ParamSpec('force_noise', float, 0.0, 'Standard deviation of force measurement noise.', 'N', 0.0, 1.0e9),
    ParamSpec('noise_seed', int, 0, 'Seed of the measurement-noise generator.', '', 0, 2**31 - 1),
    ParamSpec('clock', str, 'accelerated', 'Test clock of the run; selects the stream QoS (real time needs a '
              'deeper history).', choices=choices(ClockMode)),
    ParamSpec('buffer_depth', float, 1.0, 'Real time: look-ahead buffer of setpoints played on the actuator '
              "side's own clock; sized for host stalls of up to 0.56 s plus the stream's lead (restart_node."
              'stream_lead must not exceed it).', 's', 0.0, 4.0, exclusive_minimum=True),
    ParamSpec('start_depth', float, 0.5, 'Real time: the playback clock starts once the buffer holds this much, '
              'or this long after the first block, whichever comes first (a margin from the first tick on).', 's',
              0.0, 4.0),
    ParamSpec('starvation_limit', float, 1.0, 'Real time: consecutive time the buffer may stay empty (the last '
              'command held) before the actuator aborts on its own and returns to the initial state.', 's', 0.0,
              60.0, exclusive_minimum=True),
    ParamSpec('velocity_limit', float, 0.5, 'Largest |command velocity| (backward difference at the sample '
              'period); the paper cases reach 0.09 m/s.', 'm/s', 0.0, 100.0, exclusive_minimum=True),
    ParamSpec('acceleration_limit', float, 500.0, 'Largest |command acceleration| (second difference at the sample '
              'period); the corners of a restart cycle (load end to reset) reach about 110 m/s^2 at 1 kHz in the '
              'paper cases.', 'm/s^2', 0.0, 1.0e7, exclusive_minimum=True),
    ParamSpec('jump_limit', float, 0.002, 'Largest |change| between consecutive setpoints, whatever the time between '
              'them.', 'm', 0.0, 10.0, exclusive_minimum=True),
    ParamSpec('force_limit', float, 50000.0, 'Largest |measured force|.', 'N', 0.0, 1.0e9, exclusive_minimum=True),
    ParamSpec('abort_velocity', float, 0.05, 'Speed bound of the return to the initial state on an abort (it first '
              'brakes the motion under way, then travels back).', 'm/s', 0.0, 10.0, exclusive_minimum=True),
    ParamSpec('abort_acceleration', float, 10.0, 'Acceleration bound of that return (about 1 g: the motion under '
              'way stops within v^2 / 2a).', 'm/s^2', 0.0, 1.0e4,
              exclusive_minimum=True),
    ParamSpec('heartbeat_period', float, 0.1, "Period of this node's heartbeat on rlt/heartbeat.", 's', 0.01, 10.0),
    ParamSpec('heartbeat_timeout', float, 2.0, 'Silence of the restart node (after its first heartbeat) that aborts '
              'the test.', 's', 0.05, 3600.0),
    ParamSpec('loop_spin', float, 0.0, 'Real time: busy-wait before each tick of the playback clock, for '
              'precision at the cost of CPU (0: sleep only).', 's', 0.0, 0.001),
    ParamSpec('diagnostics_period', float, 1.0, 'Period of the playback timing published on /diagnostics.', 's',
              0.05, 60.0),
    ParamSpec('exit_on_finish', bool, True, 'Exit once the end of the test has been played.'),
) + RUN_PARAMETERS


def check_abort_bounds(p: ActuatorParams, source: str, key_prefix: str = '') -> None:
    """Refuse an abort return faster than the limits it protects (it would trip them on the way to rest).

    Args:
        p: The actuator node's validated parameters.
        source: Where they came from (a case file, the node), for the message.
        key_prefix: Prefix of the key in the message (``nodes.actuator_node.`` for a case file).

    Raises:
        ConfigError: naming the bound and the limit.
    """
    from rlt_common.errors import ConfigError
    for bound, limit, unit in (('abort_velocity', 'velocity_limit', 'm/s'),
                               ('abort_acceleration', 'acceleration_limit', 'm/s^2')):
        if getattr(p, bound) > getattr(p, limit):
            raise ConfigError(source, f'{key_prefix}{bound}', f'{getattr(p, bound)!r} {unit} exceeds {limit} '
                              f'{getattr(p, limit)!r} '
                              f'{unit}: the return to rest after an abort must stay within the limits')


@dataclass(frozen=True)
class ActuatorParams(Params):
    """The parameters of ``actuator_node``, typed and frozen (one field per spec of :data:`PARAMETERS`, in order;
    descriptions, units and ranges are there). Build with :meth:`~rlt_common.params.Params.validated` or
    :meth:`~rlt_common.params.Params.from_values`."""

    SPECS = PARAMETERS

    hardware: HardwareKind
    controller_host: str
    controller_port: int
    bridge_mode: BridgeMode
    bridge_timeout: float  # s
    bridge_retries: int
    controller_heartbeat_period: float  # s
    controller_heartbeat_timeout: float  # s
    max_datagram: int  # B
    controller_key_file: str
    controller_allow_v1: bool
    controller_refusal_limit: float
    controller_timing_check: bool
    initial_position: float  # m
    sample_period: float  # s
    natural_frequency: float  # rad/s
    damping_ratio: float
    damper_coefficient: float  # N*(s/m)^alpha
    damper_exponent: float
    specimen: SpecimenKind
    relaxation_time: float  # s
    bouc_wen_stiffness: float  # N/m
    bouc_wen_post_yield_ratio: float
    bouc_wen_A: float
    bouc_wen_beta: float  # 1/m
    bouc_wen_gamma: float  # 1/m
    bouc_wen_n: float
    stroke_limit: float  # m
    displacement_noise: float  # m
    force_noise: float  # N
    noise_seed: int
    clock: ClockMode
    buffer_depth: float  # s
    start_depth: float  # s
    starvation_limit: float  # s
    velocity_limit: float  # m/s
    acceleration_limit: float  # m/s^2
    jump_limit: float  # m
    force_limit: float  # N
    abort_velocity: float  # m/s
    abort_acceleration: float  # m/s^2
    heartbeat_period: float  # s
    heartbeat_timeout: float  # s
    loop_spin: float  # s
    diagnostics_period: float  # s
    exit_on_finish: bool
    session: int
    recorded: bool
    key_file: str

    @property
    def stop_time(self) -> float:
        """Upper bound of an abort return's duration from anywhere in the stroke (s): the braking from the
        velocity limit, the stroke there and back at ``abort_velocity``, and the speeding up and slowing down."""
        v, a = self.abort_velocity, self.abort_acceleration
        return (self.velocity_limit / a) + 2.0 * self.stroke_limit / v + 2.0 * v / a

    def safety_limits(self) -> SafetyLimits:
        """The interlocks' limits (refused with a one-line error where they are inconsistent)."""
        return SafetyLimits(self.stroke_limit, self.velocity_limit, self.acceleration_limit, self.jump_limit,
                            self.force_limit, self.sample_period)
