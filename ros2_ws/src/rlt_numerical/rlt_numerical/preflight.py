"""Pre-flight checks of a numerical model: what would run to the end and be silently wrong.

A model is described by :class:`ModelFacts` (SI units, whatever the model file's): its DOFs and masses, the
mass at the interface, its lowest modes, and what its ``build`` left behind (a gravity analysis, a model
time). :func:`check_model` turns the facts into :class:`Finding` s, each one line naming the node, DOF and
value; :func:`check_damper` adds the rule for the experimental damper, ``dt c_eff / m``, with the damper of
the case at the peak velocity the first mode makes the record expect (:func:`expected_peak_velocity`).

The rule: the damper's force is explicit in every integrator (measured, not computed), so a damper whose
force grows faster with velocity than the mass it moves can absorb within one step makes the coupled system
oscillate step by step. For a mass m and a linear damper c the explicit force update is stable for
``dt c / m < 2``; a nonlinear damper ``c |v|^a`` is taken at its secant ``c_eff = c |v|^(a-1)``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

#: First-mode periods outside this range (s) suggest that the model's units are not those named.
PERIOD_RANGE = (0.01, 100.0)
#: ``dt c_eff / m`` above which a warning is given, and at or above which the model is refused.
DAMPER_WARN, DAMPER_LIMIT = 0.5, 2.0
#: Damping ratio of the first-mode SDOF that estimates the peak velocity at the interface.
ESTIMATE_DAMPING = 0.05


class Level(enum.Enum):
    """How serious a finding is: a warning runs, an error is refused."""

    NOTE = 'note'
    WARNING = 'warning'
    ERROR = 'error'


@dataclass(frozen=True)
class Finding:
    """One result of a check: its level, the key it concerns (for a one-line error) and the message."""

    level: Level
    key: str
    message: str


@dataclass
class ModelFacts:
    """What the pre-flight knows of a model (SI units).

    Attributes:
        source: The model file.
        units: The model file's units (``Units.value``).
        nodes: Number of nodes.
        dofs: Number of free DOFs (equations: fixed and tied DOFs excluded).
        total_mass: Nodal mass in the direction of shaking (kg).
        massive_dofs: Free DOFs that carry nodal mass.
        element_mass: The model has mass that is not nodal (its elements'): the nodal checks cannot see it.
        interface: ``(node, dof)`` where the damper acts.
        interface_mass: Mass of the interface's equation (its own and that of DOFs tied to it), kg.
        reference: ``(node, dof)`` of the damper's other end, or ``None`` for the ground.
        reference_mass: Mass of the reference's equation (kg), or ``None``.
        periods: Lowest modal periods (s), shape ``(k,)``.
        participation: Effective modal mass ratio of each of those modes in the direction of shaking, shape
            ``(k,)`` (NaN where it cannot be computed).
        interface_modal: The interface deformation of each mode times its participation factor
            (dimensionless), shape ``(k,)``.
        build_time: The model time ``build`` left (s).
        build_commands: Analysis commands ``build`` ran (``analyze(10)``, ``loadConst('-time', 0.0)``...).
        loads_held: Load patterns build defined, held constant for the test (tags).
        initial_interface: Interface deformation ``build`` left (m): the test's d_0 in the model.
        notes: What the backend changed, one line each.
        dt_limit: Central-difference stability limit 2 / omega_max (s), or ``None`` where not computed.
    """

    source: str
    units: str
    nodes: int
    dofs: int
    total_mass: float
    massive_dofs: int
    element_mass: bool
    interface: tuple[int, int]
    interface_mass: float
    reference: tuple[int, int] | None = None
    reference_mass: float | None = None
    periods: np.ndarray = field(default_factory=lambda: np.zeros(0))
    participation: np.ndarray = field(default_factory=lambda: np.zeros(0))
    interface_modal: np.ndarray = field(default_factory=lambda: np.zeros(0))
    build_time: float = 0.0
    build_commands: tuple[str, ...] = ()
    loads_held: tuple[int, ...] = ()
    initial_interface: float = 0.0
    notes: list[str] = field(default_factory=list)
    dt_limit: float | None = None


def check_model(f: ModelFacts) -> list[Finding]:
    """The model's own checks: mass, the interface's mass, the first period."""
    out: list[Finding] = []
    if f.total_mass <= 0.0 and not f.element_mass:
        out.append(Finding(Level.ERROR, 'mass', f'no mass at all ({f.dofs} free DOFs, none with mass): the model '
                                                'has no inertia, so its response is not a dynamic one (masses '
                                                'defined in another file of the published example?)'))
    elif f.interface_mass <= 0.0 and not f.element_mass:
        node, dof = f.interface
        out.append(Finding(Level.ERROR, 'interface_node', f'node {node} DOF {dof} (the interface) has no mass: the '
                                                          "damper's force would act on a massless DOF (put the "
                                                          'floor mass there or tie the DOF to one with mass)'))
    if f.reference is not None and f.reference_mass is not None and f.reference_mass <= 0.0 and not f.element_mass:
        node, dof = f.reference
        out.append(Finding(Level.ERROR, 'reference_node', f'node {node} DOF {dof} (the damper\'s other end) has no '
                                                          'mass: the damper\'s force would act on a massless DOF'))
    if len(f.periods) and not PERIOD_RANGE[0] <= f.periods[0] <= PERIOD_RANGE[1]:
        out.append(Finding(Level.WARNING, 'model_units', f'first-mode period {f.periods[0]:.4g} s is outside '
                                                         f'{PERIOD_RANGE[0]:g}-{PERIOD_RANGE[1]:g} s: are the '
                                                         f'model\'s units {f.units}?'))
    return out


def expected_peak_velocity(f: ModelFacts, ground_acceleration: np.ndarray, dt: float) -> tuple[float, str]:
    """The peak interface velocity the record should make (m/s), and how it was estimated.

    The first mode as an SDOF (its period, 5 % damping) under the record, exact for piecewise-linear
    excitation (the average-acceleration rule is not used: its period error grows with dt/T), times the
    mode's participation at the interface. Without a usable first mode: the record's peak ground velocity.
    """
    ag = np.asarray(ground_acceleration, dtype=float)
    pgv = float(np.max(np.abs(np.concatenate(([0.0], np.cumsum(0.5 * (ag[1:] + ag[:-1]) * dt)))))) if len(ag) > 1 \
        else 0.0
    if not len(f.periods) or not len(f.interface_modal) or not math.isfinite(f.interface_modal[0]) \
            or f.interface_modal[0] == 0.0:
        return pgv, 'peak ground velocity of the record (no first mode at the interface)'
    w = 2.0 * math.pi / float(f.periods[0])
    z = ESTIMATE_DAMPING
    from scipy.signal import StateSpace, lsim
    sys = StateSpace(np.array([[0.0, 1.0], [-w * w, -2.0 * z * w]]), np.array([[0.0], [-1.0]]),
                     np.array([[0.0, 1.0]]), np.array([[0.0]]))
    t = np.arange(len(ag)) * dt
    _, v, _ = lsim(sys, ag, t, interp=True)
    vmax = float(np.max(np.abs(v))) * abs(float(f.interface_modal[0]))
    return vmax, f'first mode (T1 = {f.periods[0]:.4g} s, 5 % damping) under the record'


def damper_ratio(f: ModelFacts, dt: float, coefficient: float, exponent: float,
                 velocity: float) -> tuple[float, float, float, float] | None:
    """``(dt c_eff / m, c_eff, m, v)`` of a damper ``c |v|^exponent`` at ``velocity`` (m/s) on the interface
    mass (the lighter end's), or ``None`` when that mass is unknown (element masses) or zero."""
    m = f.interface_mass if f.reference_mass is None else min(f.interface_mass, f.reference_mass)
    if m <= 0.0 or f.element_mass or coefficient <= 0.0:
        return None
    v = max(abs(velocity), 1e-6)  # m/s: a record too weak to move it still has the damper's slope at 1 um/s
    c_eff = coefficient * v ** (exponent - 1.0)
    return dt * c_eff / m, c_eff, m, v


def check_damper(f: ModelFacts, dt: float, coefficient: float, exponent: float, velocity: float,
                 how: str = '') -> Finding | None:
    """The ``dt c_eff / m`` rule for a damper ``c |v|^exponent`` (N, m/s) at ``velocity`` (m/s).

    Returns:
        A warning from :data:`DAMPER_WARN`, an error from :data:`DAMPER_LIMIT`, else ``None`` (also when the
        interface mass is unknown: element masses).
    """
    rule = damper_ratio(f, dt, coefficient, exponent, velocity)
    if rule is None:
        return None
    ratio, c_eff, m, v = rule
    if ratio < DAMPER_WARN:
        return None
    node, dof = f.interface
    text = (f'dt c_eff / m = {ratio:.3g} at node {node} DOF {dof}: the damper (c = {coefficient:g}, exponent '
            f'{exponent:g}, secant c_eff = {c_eff:.4g} N s/m at {v:.3g} m/s, {how or "expected peak velocity"}) '
            f'acts on {m:.4g} kg with dt = {dt:g} s')
    if ratio >= DAMPER_LIMIT:
        return Finding(Level.ERROR, 'interface_node', text + f'; refused from {DAMPER_LIMIT:g} (the coupling '
                                                            'oscillates step by step): more mass at the interface, '
                                                            'a smaller dt, or the model\'s units wrong?')
    return Finding(Level.WARNING, 'interface_node', text + f'; stable below {DAMPER_LIMIT:g}, close to it')
