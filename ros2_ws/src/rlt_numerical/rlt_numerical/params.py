"""Parameters of ``numerical_node`` (the numerical substructure); defaults are the paper's simulation case."""

from __future__ import annotations

from rlt_common.params import ParamSpec

DEFAULT_GROUND_MOTION = 'package://rlt_numerical/ground_motions/RSN6_IMPVALL.I_I-ELC180.AT2'

PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('mass', float, 1.62e6, 'Frame mass M.', 'kg', 0.0, exclusive_minimum=True),
    ParamSpec('damping', float, 2.879e5, 'Frame viscous damping C.', 'N*s/m', 0.0),
    ParamSpec('stiffness', float, 3.2e7, 'Frame stiffness K.', 'N/m', 0.0, exclusive_minimum=True),
    ParamSpec('dt', float, 0.01, 'Integration time step of the central difference method.', 's', 0.0,
              10.0, exclusive_minimum=True),
    ParamSpec('ground_motion_file', str, DEFAULT_GROUND_MOTION,
              'Ground-motion record: a PEER .AT2 file, a two-column time/acceleration file, or a package:// URI.'),
    ParamSpec('ground_motion_units', str, 'auto', 'Units of the record values; auto reads them from the AT2 header.',
              choices=('auto', 'g', 'm/s2', 'gal')),
    ParamSpec('target_pga', float, 0.30, 'Peak ground acceleration after scaling; 0 keeps the record amplitude.',
              'm/s^2', 0.0, 100.0),
    ParamSpec('duration', float, 37.0, 'Length of record to use; 0 uses all of it.', 's', 0.0, 1.0e5),
    ParamSpec('compute_delay', float, 0.023,
              'Emulated computational delay per step: wall time in realtime mode, test time in accelerated mode.',
              's', 0.0, 3600.0),
    ParamSpec('clock', str, 'accelerated', 'Test clock: accelerated (as fast as possible, test-time stamps) or '
              'realtime (wall clock).', choices=('accelerated', 'realtime')),
    ParamSpec('wait_for_start', bool, False, 'Wait for a call of the start service before computing the first '
              'target (the rlt command uses it to start once every recorder is connected).'),
    ParamSpec('heartbeat_period', float, 0.1, "Period of this node's heartbeat on rlt/heartbeat.", 's', 0.01, 10.0),
    ParamSpec('heartbeat_timeout', float, 2.0, 'Silence of the restart node (after its first heartbeat) that ends '
              'the test here.', 's', 0.05, 3600.0),
    ParamSpec('exit_on_finish', bool, True, 'Exit once the test has finished or aborted.'),
    ParamSpec('peer_timeout', float, 60.0, 'Give up if the restart node does not connect within this time.',
              's', 0.0, 86400.0, exclusive_minimum=True),
)
