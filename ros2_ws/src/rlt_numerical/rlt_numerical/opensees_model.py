"""OpenSeesPy finite-element models as the numerical substructure.

The user's model file is a Python file defining ``build(ops)``: it builds the OpenSees model (nodes, masses,
elements, nonlinear materials, damping, e.g. ``ops.rayleigh``; a gravity analysis if the model has one) with
the ``ops`` module it is given and returns a mapping naming where the experimental damper acts::

    def build(ops):
        ops.model('basic', '-ndm', 2, '-ndf', 3)
        ...
        return {'interface_node': 3, 'interface_dof': 1,       # required
                'reference_node': 0,                           # optional: 0 = ground (default)
                'ground_dof': 1,                               # optional: direction of shaking (default 1)
                'system': 'UmfPack'}                           # optional: OpenSees linear system

The model is in the units the case names (``model_units``: N-m-s, kip-in-s or kN-mm-s; :mod:`rlt_numerical.units`);
the target leaves it, and the force and ground acceleration enter it, in SI through those factors.

**The backend owns the analysis.** After ``build``: the model's state is the test's initial state; whatever
analysis ``build`` set up (a static gravity analysis, a transient one) is wiped; the loads it applied are held
constant and the model time set to 0 (``loadConst -time 0``), each with a one-line note; the interface
deformation it left (gravity) is the test's d_0 (targets are measured from it). Then this module adds the
ground motion (a ``Path`` series of ag_0 .. ag_{N-1}, ``UniformExcitation`` in ``ground_dof``), the damper's
force as a nodal load at the interface (a ``Constant`` pattern whose value is an OpenSees parameter, updated
each step without a domain change), and the transient analysis with one of OpenSees' hybrid-simulation
integrators and a linear solution algorithm (one solve per step):

* ``central_difference``: OpenSees ``CentralDifference``. The force measured at target u_n is the load at
  t_n; ``analyze(1)`` gives u_{n+1}, the next target. Conditionally stable: the highest frequency of the
  model (an ``eigen -fullGenLapack`` of its own, on a wiped analysis, whatever ``build`` ran) is checked
  against ``dt``, and DOFs without mass are refused.
* ``alpha_os``: OpenSees ``AlphaOS`` (alpha_OpenSees = 1 + alpha, alpha in [-1/3, 0]). The target is the
  explicit predictor ``u_n + dt v_n + dt^2 (1/2 - beta) a_n`` read from the committed nodal state; the
  force measured there enters at t_n + alpha_OpenSees dt as ``alpha_OS R~_{n+1} + (1 - alpha_OS) R~_n`` (the
  same weighting OpenSees gives the other loads); the initial stiffness forms the implicit part (nonlinear
  elements are evaluated at the predictor). Unconditionally stable for linear and softening models;
  massless (e.g. rotational) DOFs are allowed, but not at the interface.

Pre-flight (:mod:`rlt_numerical.preflight`): an empty model, no mass at all, a massless interface are
refused; a first period outside 0.01-100 s is a warning. OpenSees' own output (its warnings, ``opserr``)
is captured (``logFile -noEcho``) and handed line by line to ``on_output`` (the node's log); a command of
``build`` that fails is named in a one-line error.

OpenSees holds one model per process: constructing an :class:`OpenSeesIntegrator` wipes any other.

This module runs the analysis (its set-up and the steps); :mod:`rlt_numerical.opensees_ops` imports OpenSees,
captures its output and runs the model file's ``build``; :mod:`rlt_numerical.opensees_setup` takes over the
model ``build`` left and gathers the pre-flight's facts.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from rlt_common.errors import ConfigError, ModelError
from rlt_numerical.integrators import Integrator
from rlt_numerical.opensees_ops import (
    OUTPUT,
    CommandFailed,
    OpenSeesOutput,
    TracedOps,
    error_text,
    import_opensees,
    load_build,
)
from rlt_numerical.opensees_setup import CD_DENSE_DOFS, ModelSetup
from rlt_numerical.preflight import Finding, Level, check_model
from rlt_numerical.units import Units

# Imported from here by the tests, the pre-flight (rlt model check) and the benchmarks.
__all__ = ['CD_DENSE_DOFS', 'OPENSEES_INTEGRATORS', 'OUTPUT', 'OpenSeesIntegrator', 'OpenSeesOutput',
           'import_opensees']

OPENSEES_INTEGRATORS = ('central_difference', 'alpha_os')
_GM_SERIES, _GM_PATTERN = 9001, 9001
_LOAD_SERIES, _LOAD_PATTERN = 9002, 9002
_PARAM_IFACE, _PARAM_REF = 9001, 9002


class OpenSeesIntegrator(ModelSetup, Integrator):
    """Hybrid coupling of an OpenSees model: the damper force at the interface DOF, one analysis step,
    the interface displacement (or predictor) as the next target.

    Args:
        model_file: The user's model file (see the module docstring).
        integrator: One of :data:`OPENSEES_INTEGRATORS`.
        dt: Time step (s).
        ground_acceleration: ag_0 .. ag_{N-1} (m/s^2), shape ``(N,)``.
        alpha: HHT alpha of ``alpha_os`` in [-1/3, 0].
        units: The model file's units.
        on_output: Called with each line of OpenSees' own output (default: kept in :attr:`output`).
        strict: False (the pre-flight, ``rlt model check``): an error of the model's checks is kept in
            :attr:`findings` instead of raised, and the analysis is not set up if there is one.

    Attributes:
        facts: What the pre-flight found (:class:`~rlt_numerical.preflight.ModelFacts`, SI).
        findings: Its warnings (errors are raised).
        output: OpenSees' output lines when no ``on_output`` is given.

    Raises:
        ConfigError: On a bad model file, interface, integrator, an error of the pre-flight, or a ``dt`` above
            the central-difference limit.
        ModelError: If OpenSees cannot be imported or fails.
    """

    def __init__(self, model_file: Path, integrator: str, dt: float, ground_acceleration: np.ndarray,
                 alpha: float = -0.05, units: Units = Units.N_M_S,
                 on_output: Callable[[str], None] | None = None, strict: bool = True) -> None:
        super().__init__(dt, ground_acceleration, 0.0)
        if integrator not in OPENSEES_INTEGRATORS:
            raise ConfigError('parameter', 'integrator', f'{integrator!r} is not available with model opensees '
                              f'(available: {", ".join(OPENSEES_INTEGRATORS)})')
        if not -1.0 / 3.0 - 1e-12 <= alpha <= 0.0:
            raise ConfigError('parameter', 'alpha', f'must be in [-1/3, 0], got {alpha!r}')
        self.name = integrator
        self.alpha = alpha
        self.units = units
        self.source = str(model_file)
        self.output: list[str] = []
        self._on_output = on_output if on_output is not None else self.output.append
        build = load_build(Path(model_file))
        self.ops = ops = import_opensees()
        self._relay()  # what an earlier model of this process left
        ops.wipe()
        traced = TracedOps(ops)
        try:
            try:
                spec = build(traced)
            except CommandFailed as exc:
                raise ConfigError(self.source, 'build', f'{exc.command} failed in build(ops) ({error_text(exc.error)})'
                                  ) from exc
            except Exception as exc:  # the user's code
                raise ConfigError(self.source, 'build', f'build(ops) failed ({type(exc).__name__}: {exc})') from exc
            self._interface_from(spec)
            notes = self._take_over(traced.calls)
            self.facts = self._inspect(notes, traced.calls)
            self.findings: list[Finding] = []
            for finding in check_model(self.facts):
                if finding.level is Level.ERROR and strict:
                    raise ConfigError(self.source, finding.key, finding.message)
                self.findings.append(finding)
            self._cd_limit(required=self.name == 'central_difference')
            if not any(f.level is Level.ERROR for f in self.findings):
                self._analysis()
        finally:
            self._relay()
        self._u_prev = 0.0  # interface displacement at the step before (central difference), m
        self._u_pred = 0.0
        self._v_pred = 0.0
        self._force_prev = 0.0

    def _analysis(self) -> None:
        ops, dt, u = self.ops, self.dt, self.units
        values = [float(x) / u.length for x in self.ag] + [0.0]  # ag_N = 0 closes the last step
        ops.timeSeries('Path', _GM_SERIES, '-dt', dt, '-values', *values)
        ops.pattern('UniformExcitation', _GM_PATTERN, self.ground_dof, '-accel', _GM_SERIES)
        ops.timeSeries('Constant', _LOAD_SERIES)
        ops.pattern('Plain', _LOAD_PATTERN, _LOAD_SERIES)
        ndf = len(ops.nodeDisp(self.node))
        ops.load(self.node, *[0.0] * ndf)
        ops.parameter(_PARAM_IFACE, 'loadPattern', _LOAD_PATTERN, 'loadAtNode', self.node, self.dof)
        if self.ref_node:
            ops.load(self.ref_node, *[0.0] * len(ops.nodeDisp(self.ref_node)))
            ops.parameter(_PARAM_REF, 'loadPattern', _LOAD_PATTERN, 'loadAtNode', self.ref_node, self.ref_dof)
        ops.constraints('Transformation')
        ops.numberer('RCM')
        try:
            ops.system(self.system)
        except Exception as exc:
            raise ConfigError(self.source, 'system',
                              f'OpenSees system {self.system!r} failed ({error_text(exc)})') from exc
        ops.algorithm('Linear', '-initial', '-factorOnce')
        if self.name == 'central_difference':
            ops.integrator('CentralDifference')
        else:
            ops.integrator('AlphaOS', 1.0 + self.alpha)
        ops.analysis('Transient')

    # -- interface (SI outside, model units inside) -------------------------------------------------
    def _disp(self) -> float:
        """Interface deformation from d_0 (m)."""
        return (self._iface(self.ops.nodeDisp) - self._u0) * self.units.length

    def _set_load(self, force: float) -> None:
        # The damper pushes the structure back: -R at the interface, +R at the reference node.
        f = force / self.units.force
        self.ops.updateParameter(_PARAM_IFACE, -f)
        if self.ref_node:
            self.ops.updateParameter(_PARAM_REF, f)

    def _analyze(self) -> None:
        try:
            ok = self.ops.analyze(1, self.dt)
        except Exception as exc:
            self._relay()
            raise ModelError(f'{self.source}: OpenSees analysis failed at step {self.i} ({error_text(exc)})') from exc
        if ok != 0:
            self._relay()
            raise ModelError(f'{self.source}: OpenSees analysis failed at step {self.i} (analyze returned {ok}; '
                             'OpenSees\' output is in the log)')

    def _state(self) -> tuple[float, float, float]:
        ops, L = self.ops, self.units.length
        return self._disp(), self._iface(ops.nodeVel) * L, self._iface(ops.nodeAccel) * L

    def _start(self) -> float:
        if self.name == 'central_difference':
            # OpenSees starts with u_{-1} = u_0 (at rest, a_0 taken as 0).
            self._u_prev = 0.0
            return self._cd_step(self.force0, float(self.ag[0]))
        self.last_state = (0, *self._state(), float(self.ag[0]), self.force0)
        return self._predict()

    def _step(self, force: float, ag: float) -> float:
        if self.name == 'central_difference':
            return self._cd_step(force, ag)
        a_os = 1.0 + self.alpha
        self._set_load(a_os * force + (1.0 - a_os) * self._force_prev)
        self._analyze()
        self.last_state = (self.i, *self._state(), ag, force)
        self._force_prev = force
        return self._predict()

    def _cd_step(self, force: float, ag: float) -> float:
        u = self._disp()
        self._set_load(force)
        self._analyze()
        u_next = self._disp()
        dt = self.dt
        self.last_state = (self.i, u, (u_next - self._u_prev) / (2 * dt), (u_next - 2 * u + self._u_prev) / dt**2,
                           ag, force)
        self._u_prev = u
        return u_next

    def _predict(self) -> float:
        dt, beta, gamma = self.dt, (1.0 - self.alpha) ** 2 / 4.0, 0.5 - self.alpha
        d, v, a = self._state()
        self._u_pred = d + dt * v + dt**2 * (0.5 - beta) * a
        self._v_pred = v + dt * (1.0 - gamma) * a
        return self._u_pred

    @property
    def target_velocity(self) -> float:
        if self.name == 'central_difference':
            return (self._disp() - self._u_prev) / self.dt
        return self._v_pred

    def modes(self, k: int = 3) -> np.ndarray:
        """The lowest ``k`` circular frequencies of the model (rad/s), shape ``(k,)``, at the start of the test
        (the periods of the pre-flight, :attr:`facts`)."""
        periods = self.facts.periods[:k]
        return 2.0 * math.pi / periods

    def describe(self) -> dict[str, object]:
        f = self.facts
        ref = f' - node {self.ref_node} dof {self.ref_dof}' if self.ref_node else ''
        out: dict[str, object] = {**super().describe(), 'model': self.source,
                                  'opensees_version': str(self.ops.version()),
                                  'interface': f'node {self.node} dof {self.dof}{ref}',
                                  'dofs': f.dofs, 'model_units': self.units.value,
                                  'initial_interface_m': f.initial_interface,
                                  'first_periods_s': [float(x) for x in f.periods],
                                  'interface_mass_kg': f.interface_mass, 'total_mass_kg': f.total_mass,
                                  'build_notes': list(f.notes),
                                  'warnings': [w.message for w in self.findings]}
        if self.name == 'alpha_os':
            out['alpha'] = self.alpha
        return out

