"""Parameters of ``numerical_node`` (the numerical substructure); defaults are the paper's simulation case."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from rlt_common.modes import ClockMode
from rlt_common.params import RESUME_FILE, RUN_PARAMETERS, Params, ParamSpec, choices
from rlt_numerical.units import Units

DEFAULT_GROUND_MOTION = 'package://rlt_numerical/ground_motions/RSN6_IMPVALL.I_I-ELC180.AT2'

class ModelKind(StrEnum):
    """The kind of numerical model."""

    SDOF = 'sdof'
    SHEAR_BUILDING = 'shear_building'
    MATRICES = 'matrices'
    OPENSEES = 'opensees'


class IntegratorKind(StrEnum):
    """The time integrator of the numerical substructure."""

    CENTRAL_DIFFERENCE = 'central_difference'
    CR = 'cr'
    ALPHA_OS = 'alpha_os'


class GroundMotionUnits(StrEnum):
    """Units of a ground-motion record (``auto``: from its header)."""

    AUTO = 'auto'
    G = 'g'
    M_S2 = 'm/s2'
    GAL = 'gal'


PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('model', str, 'sdof', 'Numerical model: sdof (mass, damping, stiffness), shear_building (stories of '
              'story_mass and story_stiffness, or model_file), matrices (M, K from model_file) or opensees '
              '(an OpenSeesPy model file).', choices=choices(ModelKind)),
    ParamSpec('integrator', str, 'central_difference', 'Time integrator: central_difference (explicit, '
              'conditionally stable: refused above its dt limit), cr (Chen-Ricles, unconditionally stable '
              'explicit) or alpha_os (alpha operator splitting; OpenSees AlphaOS with model opensees).',
              choices=choices(IntegratorKind)),
    ParamSpec('alpha', float, -0.05, 'HHT alpha of alpha_os (0: no numerical damping).', '', -1.0 / 3.0, 0.0),
    ParamSpec('mass', float, 1.62e6, 'model sdof: frame mass M.', 'kg', 0.0, exclusive_minimum=True),
    ParamSpec('damping', float, 2.879e5, 'model sdof: frame viscous damping C.', 'N*s/m', 0.0),
    ParamSpec('stiffness', float, 3.2e7, 'model sdof: frame stiffness K.', 'N/m', 0.0, exclusive_minimum=True),
    ParamSpec('model_file', str, '', 'Model file: .npz or NAME_K.mtx (shear_building, matrices), a Python file '
              'defining build(ops) (opensees); path relative to the case file, or a package:// URI.'),
    ParamSpec('model_units', str, 'N-m-s', 'opensees: units of the model file (force-length-time, consistent: '
              'mass in force s^2/length); the target and the force are converted to SI at the boundary.',
              choices=choices(Units)),
    ParamSpec('stories', int, 5, 'shear_building without model_file: number of stories.', '', 1, 1_000_000),
    ParamSpec('story_mass', float, 3.24e5, 'shear_building without model_file: mass of each floor.', 'kg', 0.0,
              exclusive_minimum=True),
    ParamSpec('story_stiffness', float, 1.0e8, 'shear_building without model_file: stiffness of each story.', 'N/m',
              0.0, exclusive_minimum=True),
    ParamSpec('damping_ratio', float, 0.02, 'Rayleigh damping ratio at rayleigh_mode_1 and rayleigh_mode_2 '
              '(shear_building, and matrices without C).', '', 0.0, 1.0),
    ParamSpec('rayleigh_mode_1', int, 1, 'First mode given damping_ratio (1-based).', '', 1, 1000),
    ParamSpec('rayleigh_mode_2', int, 2, 'Second mode given damping_ratio; equal to rayleigh_mode_1: mass-proportional '
              'damping.', '', 1, 1000),
    ParamSpec('damper_dof', int, 1, 'DOF (1-based; floor for shear_building) the experimental damper acts on '
              '(shear_building, matrices).', '', 1, 100_000_000),
    ParamSpec('damper_reference_dof', int, 0, "DOF at the damper's other end; 0: the ground.", '', 0, 100_000_000),
    ParamSpec('delay_includes_compute', bool, False, 'accelerated clock: a target is available after '
              'max(compute_delay, measured compute time) instead of compute_delay (realtime always is).'),
    ParamSpec('dt', float, 0.01, 'Integration time step of the numerical substructure.', 's', 0.0,
              10.0, exclusive_minimum=True),
    ParamSpec('ground_motion_file', str, DEFAULT_GROUND_MOTION,
              'Ground-motion record: a PEER .AT2 file, a two-column time/acceleration file, or a package:// URI.'),
    ParamSpec('ground_motion_units', str, 'auto', 'Units of the record values; auto reads them from the AT2 header.',
              choices=choices(GroundMotionUnits)),
    ParamSpec('target_pga', float, 0.30, 'Peak ground acceleration after scaling; 0 keeps the record amplitude.',
              'm/s^2', 0.0, 100.0),
    ParamSpec('duration', float, 37.0, 'Length of record to use; 0 uses all of it.', 's', 0.0, 1.0e5),
    ParamSpec('compute_delay', float, 0.023,
              'Emulated computational delay per step: wall time in realtime mode, test time in accelerated mode.',
              's', 0.0, 3600.0),
    ParamSpec('clock', str, 'accelerated', 'Test clock: accelerated (as fast as possible, test-time stamps) or '
              'realtime (wall clock).', choices=choices(ClockMode)),
    ParamSpec('wait_for_start', bool, False, 'Wait for a call of the start service before computing the first '
              'target (the rlt command uses it to start once every recorder is connected).'),
    ParamSpec('heartbeat_period', float, 0.1, "Period of this node's heartbeat on rlt/heartbeat.", 's', 0.01, 10.0),
    ParamSpec('heartbeat_timeout', float, 2.0, 'Silence of the restart node (after its first heartbeat) that ends '
              'the test here.', 's', 0.05, 3600.0),
    ParamSpec('step_timeout', float, 600.0, 'Silence this node announces on rlt/heartbeat before a step\'s '
              'computation, in which a model that holds Python\'s GIL (OpenSeesPy) keeps its heartbeat thread from '
              'running: the first step announces this much, later ones 3 x the slowest step so far (at least 1 s, at '
              'most this); the restart node adds it to its heartbeat_timeout. 0: announce nothing.', 's', 0.0,
              86400.0),
    ParamSpec('exit_on_finish', bool, True, 'Exit once the test has finished or aborted.'),
    ParamSpec('peer_timeout', float, 60.0, 'Give up if the restart node does not connect within this time.',
              's', 0.0, 86400.0, exclusive_minimum=True),
) + RUN_PARAMETERS + (RESUME_FILE,)


@dataclass(frozen=True)
class NumericalParams(Params):
    """The parameters of ``numerical_node``, typed and frozen (one field per spec of :data:`PARAMETERS`, in order;
    descriptions, units and ranges are there). Build with :meth:`~rlt_common.params.Params.validated` or
    :meth:`~rlt_common.params.Params.from_values`."""

    SPECS = PARAMETERS

    model: ModelKind
    integrator: IntegratorKind
    alpha: float
    mass: float  # kg
    damping: float  # N*s/m
    stiffness: float  # N/m
    model_file: str
    model_units: Units
    stories: int
    story_mass: float  # kg
    story_stiffness: float  # N/m
    damping_ratio: float
    rayleigh_mode_1: int
    rayleigh_mode_2: int
    damper_dof: int
    damper_reference_dof: int
    delay_includes_compute: bool
    dt: float  # s
    ground_motion_file: str
    ground_motion_units: GroundMotionUnits
    target_pga: float  # m/s^2
    duration: float  # s
    compute_delay: float  # s
    clock: ClockMode
    wait_for_start: bool
    heartbeat_period: float  # s
    heartbeat_timeout: float  # s
    step_timeout: float  # s
    exit_on_finish: bool
    peer_timeout: float  # s
    session: int
    recorded: bool
    key_file: str
    resume_file: str
