"""Parameters of ``actuator_node``; defaults are the paper's loading system and damper."""

from __future__ import annotations

from rlt_common.params import ParamSpec

PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('hardware', str, 'simulated', 'Hardware backend playing the setpoints.', choices=('simulated',)),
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
    ParamSpec('stroke_limit', float, 0.25, 'Largest |command| the actuator accepts.', 'm', 0.0, 10.0,
              exclusive_minimum=True),
    ParamSpec('displacement_noise', float, 0.0, 'Standard deviation of displacement measurement noise.', 'm',
              0.0, 1.0),
    ParamSpec('force_noise', float, 0.0, 'Standard deviation of force measurement noise.', 'N', 0.0, 1.0e9),
    ParamSpec('noise_seed', int, 0, 'Seed of the measurement-noise generator.', '', 0, 2**31 - 1),
    ParamSpec('clock', str, 'accelerated', 'Test clock of the run; selects the stream QoS (real time needs a '
              'deeper history).', choices=('accelerated', 'realtime')),
    ParamSpec('buffer_depth', float, 1.0, 'Real time: look-ahead buffer of setpoints played on the actuator '
              "side's own clock; sized for host stalls of up to 0.56 s plus the stream's lead (restart_node."
              'stream_lead must not exceed it).', 's', 0.0, 4.0, exclusive_minimum=True),
    ParamSpec('start_depth', float, 0.5, 'Real time: the playback clock starts once the buffer holds this much, '
              'or this long after the first block, whichever comes first (a margin from the first tick on).', 's',
              0.0, 4.0),
    ParamSpec('starvation_limit', float, 1.0, 'Real time: consecutive time the buffer may stay empty (the last '
              'command held) before the actuator aborts on its own and returns to the initial state.', 's', 0.0,
              60.0, exclusive_minimum=True),
    ParamSpec('abort_ramp_duration', float, 1.0, 'Length of the quadratic return to the initial state when the '
              'actuator aborts on its own (peak velocity 2 |d - d_0| / duration).', 's', 0.0, 60.0,
              exclusive_minimum=True),
    ParamSpec('loop_spin', float, 0.0, 'Real time: busy-wait before each tick of the playback clock, for '
              'precision at the cost of CPU (0: sleep only).', 's', 0.0, 0.001),
    ParamSpec('diagnostics_period', float, 1.0, 'Period of the playback timing published on /diagnostics.', 's',
              0.05, 60.0),
    ParamSpec('exit_on_finish', bool, True, 'Exit once the end of the test has been played.'),
)
