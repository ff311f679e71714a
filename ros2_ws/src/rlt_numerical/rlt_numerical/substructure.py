"""The numerical substructure chosen by the node's parameters: one parameter (``model``) selects the model,
another (``integrator``) the time integrator; the rest of the graph is the same for all.

=============== ============================================================ ==========================
``model``       what                                                         integrators
=============== ============================================================ ==========================
sdof            the paper's frame (``mass``, ``damping``, ``stiffness``)     central_difference, cr,
                                                                             alpha_os
shear_building  ``stories`` floors of ``story_mass`` / ``story_stiffness``   central_difference, cr,
                (or ``model_file`` with per-story lists), Rayleigh damping    alpha_os
matrices        M, K (, C, iota) from ``model_file`` (.npz, NAME_K.mtx)      central_difference, cr,
                                                                             alpha_os
opensees        an OpenSeesPy model file defining ``build(ops)``             central_difference, alpha_os
=============== ============================================================ ==========================

``sdof`` with ``central_difference`` is :class:`~rlt_numerical.structure.CentralDifference`, the paper's
scalar recurrence, unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rlt_common.errors import ConfigError
from rlt_numerical.ground_motion import resolve_path
from rlt_numerical.params import IntegratorKind, ModelKind, NumericalParams
from rlt_numerical.structure import CentralDifference, SdofFrame, VelocityMethod, pure_numerical_reference

if TYPE_CHECKING:
    from rlt_numerical.integrators import Integrator
    from rlt_numerical.models import LinearModel

# The integrators and models import scipy.sparse (0.25 s of CPU) where they are used, not here: the paper's
# SDOF (its node and every rlt's reference) needs neither.


def sdof_model(frame: SdofFrame) -> LinearModel:
    """The frame as a one-DOF :class:`LinearModel` (damper between the mass and the ground)."""
    import scipy.sparse as sp

    from rlt_numerical.models import LinearModel
    one = lambda x: sp.csc_matrix(np.array([[x]]))  # noqa: E731
    return LinearModel(one(frame.mass), one(frame.damping), one(frame.stiffness), np.ones(1), np.ones(1), 'sdof')


def model_path(p: NumericalParams, base_dir: Path | None, source: str = 'parameter') -> Path:
    """The ``model_file`` parameter as a path (``package://`` URIs and ``base_dir``-relative paths resolved)."""
    if not p.model_file:
        raise ConfigError(source, 'model_file', f'model {p.model} needs a model_file')
    return resolve_path(p.model_file, base_dir)


def linear_model(p: NumericalParams, base_dir: Path | None = None, source: str = 'parameter') -> LinearModel:
    """The linear model the parameters describe (``model`` sdof, shear_building or matrices)."""
    from rlt_numerical.models import load_matrices, shear_building
    modes = (p.rayleigh_mode_1, p.rayleigh_mode_2)
    common: dict[str, Any] = dict(damping_ratio=p.damping_ratio, rayleigh_modes=modes, damper_dof=p.damper_dof,
                                  damper_reference_dof=p.damper_reference_dof)
    if p.model is ModelKind.SDOF:
        return sdof_model(SdofFrame(p.mass, p.damping, p.stiffness))
    if p.model is ModelKind.SHEAR_BUILDING:
        if p.model_file:
            return load_matrices(model_path(p, base_dir, source), **common)
        n = p.stories
        return shear_building(np.full(n, p.story_mass), np.full(n, p.story_stiffness),
                              source=f'{n}-story shear building', **common)
    if p.model is ModelKind.MATRICES:
        return load_matrices(model_path(p, base_dir, source), **common)
    raise ConfigError(source, 'model', f'{p.model!r} is not a linear model')


def make_integrator(p: NumericalParams, ground_acceleration: np.ndarray, base_dir: Path | None = None,
                    source: str = 'parameter',
                    on_output: Callable[[str], None] | None = None) -> Integrator | CentralDifference:
    """The numerical substructure of a node's parameters, ready to ``start()``.

    Args:
        p: Validated numerical_node parameters.
        ground_acceleration: ag_0 .. ag_{N-1} (m/s^2), shape ``(N,)``.
        base_dir: Directory relative ``model_file`` paths are relative to.
        source: Where the parameters came from, for messages.
        on_output: opensees: receives each line of OpenSees' own output (the node's log).

    Raises:
        ConfigError: On an inconsistent model, file or integrator (one line naming it).
        ModelError: If the model cannot be built.
    """
    try:
        return _make(p, ground_acceleration, base_dir, source, on_output)
    except ConfigError as exc:
        if exc.source != 'parameter':
            raise
        # The integrators name the parameter; say where it was set.
        raise ConfigError(source, exc.key, exc.problem) from exc


def _make(p: NumericalParams, ground_acceleration: np.ndarray, base_dir: Path | None,
          source: str, on_output: Callable[[str], None] | None = None) -> Integrator | CentralDifference:
    from rlt_numerical.integrators import INTEGRATORS, linear_integrator
    name, dt = p.integrator.value, p.dt
    if name not in INTEGRATORS:  # the enum and the integrators' table are two lists: say which is behind
        raise ConfigError(source, 'integrator', f'unknown integrator {name!r} (known: {", ".join(INTEGRATORS)})')
    if p.model is ModelKind.SDOF and p.integrator is IntegratorKind.CENTRAL_DIFFERENCE:
        return CentralDifference(SdofFrame(p.mass, p.damping, p.stiffness), dt, ground_acceleration)
    if p.model is ModelKind.OPENSEES:
        from rlt_numerical.opensees_model import OpenSeesIntegrator
        return OpenSeesIntegrator(model_path(p, base_dir, source), name, dt, ground_acceleration, alpha=p.alpha,
                                  units=p.model_units, on_output=on_output)
    return linear_integrator(name, linear_model(p, base_dir, source), dt, ground_acceleration, alpha=p.alpha)


def replay_to(integ: Integrator | CentralDifference, forces: np.ndarray, targets: np.ndarray,
              source: str = 'resume') -> float:
    """Re-integrate a fresh substructure with recorded forces: the state at step i, and d_{i+1}.

    The integrators are deterministic, so the same forces give the same targets bit for bit: each target
    computed on the way must equal the recorded one, or the model, the record or the ground motion is not the
    run's (OpenSees replays its steps through OpenSees).

    Args:
        integ: A fresh substructure (not started).
        forces: R_1 .. R_i (N), shape ``(i,)``.
        targets: The recorded d_1 .. d_i (m), shape ``(i,)``.
        source: Where they came from, for messages.

    Returns:
        d_{i+1} (m).

    Raises:
        ResumeError: A computed target that differs from the recorded one (naming the step and both values).
    """
    from rlt_common.errors import ResumeError
    i = len(forces)
    if len(targets) != i or not 1 <= i < integ.total_steps:
        raise ResumeError(source, f'{i} forces and {len(targets)} targets for a test of {integ.total_steps} steps')
    d = integ.start()
    for k in range(1, i + 1):
        if d != targets[k - 1]:
            raise ResumeError(source, f'step {k}: the model gives d_{k} = {d!r} m, the record {targets[k - 1]!r} m '
                              '(the model, its parameters or the ground motion differ from the run\'s)')
        d = integ.step(float(forces[k - 1]))
    return float(d)


def describe(integ: Integrator | CentralDifference) -> dict[str, Any]:
    """Facts of the substructure for the run record (DOFs, integrator, stability figures)."""
    if isinstance(integ, CentralDifference):
        return {'integrator': 'central_difference', 'dt_s': integ.dt, 'dofs': 1, 'model': 'sdof',
                'omega_max_rad_s': integ.frame.omega, 'Omega_max': integ.frame.omega * integ.dt}
    return integ.describe()


def reference_response(p: NumericalParams, ground_acceleration: np.ndarray, damper_force: Callable[[float], float],
                       velocity: VelocityMethod = 'implicit',
                       base_dir: Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The pure-numerical reference: the model with the damper model in it, no actuator.

    The paper's SDOF with central difference keeps its own reference
    (:func:`~rlt_numerical.structure.pure_numerical_reference`, ``velocity`` implicit or backward). Every
    other model runs its own integrator with the damper force at each target computed from the
    integrator's velocity there (:attr:`Integrator.target_velocity`: explicit for CR, the predictor's for
    alpha-OS, a backward difference for central difference), i.e. the test with an ideal actuator.

    Returns:
        ``(d, R)``, each shape ``(N + 1,)``: targets d_0 .. d_N (m) and forces R_0 .. R_N (N).
    """
    if p.model is ModelKind.SDOF and p.integrator is IntegratorKind.CENTRAL_DIFFERENCE:
        return pure_numerical_reference(SdofFrame(p.mass, p.damping, p.stiffness), p.dt,
                                        ground_acceleration, damper_force, velocity)
    integ = make_integrator(p, ground_acceleration, base_dir)
    if isinstance(integ, CentralDifference):  # only the sdof model makes one, and it returned above
        raise ConfigError('reference', 'model', f'{p.model.value} made the scalar central difference')
    n = integ.total_steps
    d = np.zeros(n + 1)
    r = np.zeros(n + 1)
    r[0] = damper_force(0.0)
    d[1] = integ.start()
    for i in range(1, n + 1):
        r[i] = damper_force(integ.target_velocity)
        if not math.isfinite(r[i]):
            raise ConfigError('reference', 'damper', f'force not finite at step {i}')
        if i < n:
            d[i + 1] = integ.step(r[i])
        else:
            integ.finish(r[i])
    return d, r
