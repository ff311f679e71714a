"""OpenSeesPy finite-element models as the numerical substructure.

The user's model file is a Python file defining ``build(ops)``: it builds the OpenSees model (nodes, masses,
elements, nonlinear materials, damping, e.g. ``ops.rayleigh``) with the ``ops`` module it is given and
returns a mapping naming where the experimental damper acts::

    def build(ops):
        ops.model('basic', '-ndm', 2, '-ndf', 3)
        ...
        return {'interface_node': 3, 'interface_dof': 1,       # required
                'reference_node': 0,                           # optional: 0 = ground (default)
                'ground_dof': 1,                               # optional: direction of shaking (default 1)
                'system': 'UmfPack'}                           # optional: OpenSees linear system

This module adds the ground motion (a ``Path`` series of ag_0 .. ag_{N-1}, ``UniformExcitation`` in
``ground_dof``), the damper's force as a nodal load at the interface (a ``Constant`` pattern whose value is an
OpenSees parameter, updated each step without a domain change), and the transient analysis with one of
OpenSees' hybrid-simulation integrators and a linear solution algorithm (one solve per step):

* ``central_difference``: OpenSees ``CentralDifference``. The force measured at target u_n is the load at
  t_n; ``analyze(1)`` gives u_{n+1}, the next target. Conditionally stable: the highest frequency of the
  model (``eigen -fullGenLapack``) is checked against ``dt``, and DOFs without mass are refused.
* ``alpha_os``: OpenSees ``AlphaOS`` (alpha_OpenSees = 1 + alpha, alpha in [-1/3, 0]). The target is the
  explicit predictor ``u_n + dt v_n + dt^2 (1/2 - beta) a_n`` read from the committed nodal state; the
  force measured there enters at t_n + alpha_OpenSees dt as ``alpha_OS R~_{n+1} + (1 - alpha_OS) R~_n`` (the
  same weighting OpenSees gives the other loads); the initial stiffness forms the implicit part (nonlinear
  elements are evaluated at the predictor). Unconditionally stable for linear and softening models;
  massless (e.g. rotational) DOFs are allowed.

OpenSees holds one model per process: constructing an :class:`OpenSeesIntegrator` wipes any other.
"""

from __future__ import annotations

import math
import os
import runpy
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from rlt_common.errors import ConfigError, ModelError
from rlt_numerical.integrators import Integrator

OPENSEES_INTEGRATORS = ('central_difference', 'alpha_os')
_GM_SERIES, _GM_PATTERN = 9001, 9001
_LOAD_SERIES, _LOAD_PATTERN = 9002, 9002
_PARAM_IFACE, _PARAM_REF = 9001, 9002


def _quiet_exit() -> None:
    """OpenSees prints 'Process 0 Terminating' from a C++ destructor after Python has finished: point the
    process's stdout and stderr at /dev/null once Python's own output is flushed, so that a one-line error
    stays the last line."""
    import sys
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    os.dup2(null, 2)


def import_opensees() -> ModuleType:
    """``openseespy.opensees``, or a one-line :class:`ModelError` saying how to make it importable."""
    try:
        import openseespy.opensees as ops  # noqa: PLC0415 (optional dependency)
        import atexit
        atexit.register(_quiet_exit)
    except (ImportError, RuntimeError) as exc:
        lib = ''
        try:
            import importlib.util
            spec = importlib.util.find_spec('openseespylinux')
            if spec and spec.origin:
                lib = str(Path(spec.origin).parent / 'lib')
        except (ImportError, ValueError):
            pass
        hint = (f'put its bundled libraries on LD_LIBRARY_PATH ({lib}; scripts/env.sh does) or install libblas3 '
                'liblapack3' if lib else 'run scripts/setup.sh (installs openseespy)')
        raise ModelError(f'OpenSeesPy cannot be imported ({exc}): {hint}') from exc
    return ops


def _load_build(path: Path) -> Any:
    src = str(path)
    if not path.is_file():
        raise ConfigError(src, '', 'OpenSees model file not found')
    try:
        namespace = runpy.run_path(src)
    except Exception as exc:  # the user's file: any error there is reported as one line
        raise ConfigError(src, '', f'cannot be run ({type(exc).__name__}: {exc})') from exc
    build = namespace.get('build')
    if not callable(build):
        raise ConfigError(src, 'build', 'the model file defines no build(ops) function')
    return build


class OpenSeesIntegrator(Integrator):
    """Hybrid coupling of an OpenSees model: the damper force at the interface DOF, one analysis step,
    the interface displacement (or predictor) as the next target.

    Args:
        model_file: The user's model file (see the module docstring).
        integrator: One of :data:`OPENSEES_INTEGRATORS`.
        dt: Time step (s).
        ground_acceleration: ag_0 .. ag_{N-1} (m/s^2), shape ``(N,)``.
        alpha: HHT alpha of ``alpha_os`` in [-1/3, 0].

    Raises:
        ConfigError: On a bad model file, interface, integrator, or a ``dt`` above the central-difference
            limit.
        ModelError: If OpenSees cannot be imported or fails.
    """

    def __init__(self, model_file: Path, integrator: str, dt: float, ground_acceleration: np.ndarray,
                 alpha: float = -0.05) -> None:
        super().__init__(dt, ground_acceleration, 0.0)
        if integrator not in OPENSEES_INTEGRATORS:
            raise ConfigError('parameter', 'integrator', f'{integrator!r} is not available with model opensees '
                              f'(available: {", ".join(OPENSEES_INTEGRATORS)})')
        if not -1.0 / 3.0 - 1e-12 <= alpha <= 0.0:
            raise ConfigError('parameter', 'alpha', f'must be in [-1/3, 0], got {alpha!r}')
        self.name = integrator
        self.alpha = alpha
        self.source = str(model_file)
        build = _load_build(Path(model_file))
        self.ops = ops = import_opensees()
        ops.wipe()
        try:
            spec = build(ops)
        except Exception as exc:  # the user's code
            raise ConfigError(self.source, 'build', f'build(ops) failed ({type(exc).__name__}: {exc})') from exc
        self._interface_from(spec)
        self._analysis(spec)
        self._u_prev = 0.0  # interface displacement at the step before (central difference)
        self._u_pred = 0.0
        self._v_pred = 0.0
        self._force_prev = 0.0

    # -- set-up -----------------------------------------------------------------------------------
    def _interface_from(self, spec: Any) -> None:
        if not isinstance(spec, dict):
            raise ConfigError(self.source, 'build', f'build(ops) must return a mapping, got {type(spec).__name__}')
        unknown = set(spec) - {'interface_node', 'interface_dof', 'reference_node', 'reference_dof', 'ground_dof',
                               'system'}
        if unknown:
            raise ConfigError(self.source, sorted(unknown)[0], 'unknown key returned by build(ops)')
        nodes = set(self.ops.getNodeTags())
        for key in ('interface_node', 'interface_dof'):
            if key not in spec:
                raise ConfigError(self.source, key, 'build(ops) must name the interface node and DOF')
        self.node = int(spec['interface_node'])
        self.dof = int(spec['interface_dof'])
        self.ref_node = int(spec.get('reference_node', 0))
        self.ref_dof = int(spec.get('reference_dof', self.dof))
        for key, node, dof in (('interface', self.node, self.dof), ('reference', self.ref_node, self.ref_dof)):
            if key == 'reference' and node == 0:
                continue
            if node not in nodes:
                raise ConfigError(self.source, f'{key}_node', f'node {node} does not exist')
            ndf = len(self.ops.nodeDisp(node))
            if not 1 <= dof <= ndf:
                raise ConfigError(self.source, f'{key}_dof', f'DOF {dof} is not one of node {node}\'s 1..{ndf}')
        self.ground_dof = int(spec.get('ground_dof', 1))
        self.system = str(spec.get('system', 'UmfPack'))

    def _analysis(self, spec: Any) -> None:
        ops, dt = self.ops, self.dt
        values = [float(x) for x in self.ag] + [0.0]  # ag_N = 0 closes the last step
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
            raise ConfigError(self.source, 'system', f'OpenSees system {self.system!r} failed ({exc})') from exc
        ops.algorithm('Linear', '-initial', '-factorOnce')
        if self.name == 'central_difference':
            self._check_central_difference()
            ops.integrator('CentralDifference')
        else:
            ops.integrator('AlphaOS', 1.0 + self.alpha)
        ops.analysis('Transient')

    def _check_central_difference(self) -> None:
        ops = self.ops
        fixed_nodes = set(ops.getFixedNodes())
        # DOFs tied to another by equalDOF (and the like) are not equations of their own.
        tied = {c: set(ops.getConstrainedDOFs(c)) for c in ops.getConstrainedNodes()}
        masses = []  # of the DOFs that are equations
        for t in ops.getNodeTags():
            skip = (set(ops.getFixedDOFs(t)) if t in fixed_nodes else set()) | tied.get(t, set())
            masses += [m for dof, m in enumerate(ops.nodeMass(t), start=1) if dof not in skip]
        n = len(masses)
        if any(m <= 0.0 for m in masses):
            raise ConfigError(self.source, 'mass', f'{sum(m <= 0 for m in masses)} free DOFs have no mass: central '
                              'difference cannot be used (its step matrix M/dt^2 + C/(2 dt) is singular); '
                              'use integrator alpha_os')
        try:
            lam = np.asarray(ops.eigen('-fullGenLapack', max(n - 1, 1)), dtype=float)
        except Exception as exc:
            raise ModelError(f'{self.source}: eigenvalue analysis for the stability check failed ({exc})') from exc
        w = math.sqrt(float(np.max(lam)))
        limit = 2.0 / w
        self.omega_max = w
        if self.dt >= limit:
            raise ConfigError('parameter', 'dt', f'{self.dt!r} s is above the central-difference stability limit '
                              f'{limit:.6g} s of {self.source} (highest mode {w:.6g} rad/s = {w / (2 * math.pi):.6g} Hz, '
                              f'Omega = {w * self.dt:.4g} > 2): use integrator alpha_os')

    # -- interface ----------------------------------------------------------------------------------
    def _iface(self, fn: Any) -> float:
        x = fn(self.node, self.dof)
        if self.ref_node:
            x -= fn(self.ref_node, self.ref_dof)
        return float(x)

    def _set_load(self, force: float) -> None:
        # The damper pushes the structure back: -R at the interface, +R at the reference node.
        self.ops.updateParameter(_PARAM_IFACE, -force)
        if self.ref_node:
            self.ops.updateParameter(_PARAM_REF, force)

    def _analyze(self) -> None:
        try:
            ok = self.ops.analyze(1, self.dt)
        except Exception as exc:
            raise ModelError(f'{self.source}: OpenSees analysis failed at step {self.i} ({exc})') from exc
        if ok != 0:
            raise ModelError(f'{self.source}: OpenSees analysis failed at step {self.i} (analyze returned {ok})')

    def _state(self) -> tuple[float, float, float]:
        ops = self.ops
        return self._iface(ops.nodeDisp), self._iface(ops.nodeVel), self._iface(ops.nodeAccel)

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
        u = self._iface(self.ops.nodeDisp)
        self._set_load(force)
        self._analyze()
        u_next = self._iface(self.ops.nodeDisp)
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
            return (self._iface(self.ops.nodeDisp) - self._u_prev) / self.dt
        return self._v_pred

    def modes(self, k: int = 3) -> np.ndarray:
        """The lowest ``k`` circular frequencies of the model (rad/s), shape ``(k,)``."""
        return np.sqrt(np.asarray(self.ops.eigen('-fullGenLapack', k), dtype=float))

    def describe(self) -> dict[str, object]:
        out: dict[str, object] = {**super().describe(), 'model': self.source, 'opensees_version': str(self.ops.version()),
                                  'interface': f'node {self.node} dof {self.dof}'
                                               + (f' - node {self.ref_node} dof {self.ref_dof}' if self.ref_node else '')}
        if self.name == 'alpha_os':
            out['alpha'] = self.alpha
        return out
