"""Taking over the model the user's ``build(ops)`` left, and what the pre-flight learns from it.

The interface the model file names (checked against the model), the take-over of whatever analysis
``build`` ran (loads held, time set to 0, its state the test's d_0), the free DOFs as equations with their
masses, the facts of the pre-flight (:class:`~rlt_numerical.preflight.ModelFacts`: masses, modes,
participation; an assembled-mass probe for models whose mass is in their elements) and the central-difference
stability limit. :class:`ModelSetup` is a mixin of :class:`~rlt_numerical.opensees_model.OpenSeesIntegrator`:
it works on the integrator's ``ops``, source and units.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from types import ModuleType
from typing import Any

import numpy as np

from rlt_common.errors import ConfigError, ModelError
from rlt_numerical.opensees_ops import OUTPUT, call_text, error_text
from rlt_numerical.preflight import ModelFacts
from rlt_numerical.units import Units

#: Nodal velocity (model length units per s) above which ``build`` left the model moving.
_AT_REST = 1e-9
#: Free DOFs up to which the pre-flight reports the central-difference limit of a model that does not use it
#: (a dense eigen solve of all modes).
CD_DENSE_DOFS = 300


class ModelSetup:
    """The set-up half of the OpenSees backend: the interface, the take-over of ``build``'s state, the model's
    facts and its central-difference limit (methods of :class:`~rlt_numerical.opensees_model.OpenSeesIntegrator`).

    Attributes:
        node: The interface node.
        dof: The interface DOF.
        ref_node: The reference node (0: the ground).
        ref_dof: The reference node's DOF.
        ground_dof: The direction of shaking.
        system: The OpenSees linear system.
        loads_held: The load patterns of ``build`` held constant.
        build_time: The model time ``build`` left (s).
        omega_max: The highest circular frequency (rad/s), where the central-difference limit was computed.
    """

    # Set by the integrator before the set-up runs.
    ops: ModuleType
    source: str
    units: Units
    dt: float
    facts: ModelFacts
    _on_output: Callable[[str], None]
    # Set here.
    node: int
    dof: int
    ref_node: int
    ref_dof: int
    ground_dof: int
    system: str
    loads_held: tuple[int, ...]
    build_time: float
    omega_max: float
    _u0: float

    def _relay(self) -> None:
        """Hand OpenSees' output since the last call to ``on_output``, line by line."""
        for line in OUTPUT.take():
            self._on_output(line)

    # -- set-up -----------------------------------------------------------------------------------
    def _interface_from(self, spec: Any) -> None:
        if not isinstance(spec, dict):
            raise ConfigError(self.source, 'build', f'build(ops) must return a mapping, got {type(spec).__name__}')
        unknown = set(spec) - {'interface_node', 'interface_dof', 'reference_node', 'reference_dof', 'ground_dof',
                               'system'}
        if unknown:
            raise ConfigError(self.source, sorted(unknown)[0], 'unknown key returned by build(ops)')
        nodes = set(self.ops.getNodeTags())
        if not nodes:
            raise ConfigError(self.source, 'build', 'the model is empty: build(ops) left no nodes (does it end '
                              'with ops.wipe(), as a published script does?)')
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

    def _take_over(self, calls: list[tuple[str, tuple[Any, ...], Any]]) -> list[str]:
        """Wipe what analysis ``build`` set up, hold its loads and set the time to 0; the notes say what changed."""
        ops = self.ops
        notes: list[str] = []
        for name, args, result in calls:
            if name == 'analyze' and isinstance(result, (int, float)) and result != 0:
                raise ConfigError(self.source, 'build', f'{call_text(name, args)} returned {result} in build(ops): '
                                  'its analysis (gravity?) failed, so the model is not in the state it describes')
        t = float(ops.getTime())
        patterns = tuple(int(p) for p in ops.getPatterns())
        moving = self._moving()
        if moving:
            node, dof, v = moving
            raise ConfigError(self.source, 'build', f'build(ops) left the model moving (node {node} DOF {dof} at '
                              f'{v:.3g} {self.units.names[1]}/s): a test starts at rest')
        ran = [call_text(n, a) for n, a, _ in calls if n in ('analysis', 'analyze', 'loadConst', 'setTime')]
        ops.wipeAnalysis()
        ops.loadConst('-time', 0.0)
        if t != 0.0:
            notes.append(f'build(ops) left the model at time {t:.6g} s ({", ".join(ran) or "setTime"}): its loads '
                         f'(patterns {", ".join(map(str, patterns)) or "none"}) are held constant and the time set '
                         'to 0 for the test')
        elif any(n in ('analysis', 'analyze') for n, _, _ in calls):
            notes.append(f'build(ops) set up an analysis of its own ({", ".join(ran)}): wiped; the backend sets up '
                         'the test\'s')
        elif patterns:
            notes.append(f'load patterns {", ".join(map(str, patterns))} of build(ops) are held constant at their '
                         'value at time 0 for the test (apply gravity in build with an analysis, or not at all)')
        self.loads_held = patterns
        self.build_time = t
        self._u0 = self._iface(ops.nodeDisp)  # model units: the test's d_0 is the state build left
        if abs(self._u0 * self.units.length) > 1e-9:  # m: below a nanometre it is rounding, not a state
            notes.append(f'the interface deformation build(ops) left ({self._u0 * self.units.length:.6g} m, gravity) '
                         'is the test\'s initial state d_0: targets are measured from it')
        return notes

    def _moving(self) -> tuple[int, int, float] | None:
        for t in self.ops.getNodeTags():
            for dof, v in enumerate(self.ops.nodeVel(t), start=1):
                if abs(v) > _AT_REST:
                    return int(t), dof, float(v)
        return None

    def _equations(self) -> tuple[dict[tuple[int, int], tuple[int, int]], dict[tuple[int, int], float]]:
        """The free DOFs as equations: each DOF's equation (a DOF tied by equalDOF and the like is its retained
        DOF's), and the nodal mass of each equation (model units)."""
        ops = self.ops
        fixed = {int(t): set(ops.getFixedDOFs(t)) for t in ops.getFixedNodes()}
        tied: dict[tuple[int, int], tuple[int, int]] = {}
        for c in ops.getConstrainedNodes():
            for r in ops.getRetainedNodes(c):
                cdofs = list(ops.getConstrainedDOFs(c, r))
                rdofs = list(ops.getRetainedDOFs(r, c))
                for k, cd in enumerate(cdofs):
                    tied[(int(c), int(cd))] = (int(r), int(rdofs[k] if k < len(rdofs) else cd))
        eq: dict[tuple[int, int], tuple[int, int]] = {}
        mass: dict[tuple[int, int], float] = {}
        for t in ops.getNodeTags():
            for dof, m in enumerate(ops.nodeMass(t), start=1):
                key = (int(t), dof)
                if dof in fixed.get(int(t), ()):
                    continue
                target = key
                for _ in range(8):  # a chain of ties ends at an equation
                    if target not in tied:
                        break
                    target = tied[target]
                if target[1] in fixed.get(target[0], ()):
                    continue
                eq[key] = target
                mass[target] = mass.get(target, 0.0) + float(m)
        return eq, mass

    def _inspect(self, notes: list[str], calls: list[tuple[str, tuple[Any, ...], Any]]) -> ModelFacts:
        ops, u = self.ops, self.units
        eq, mass = self._equations()
        for key, label in (((self.node, self.dof), 'interface'), ((self.ref_node, self.ref_dof), 'reference')):
            if label == 'reference' and not self.ref_node:
                continue
            if key not in eq:
                raise ConfigError(self.source, f'{label}_dof', f'node {key[0]} DOF {key[1]} (the {label}) is fixed: '
                                  'the damper cannot move it')
        total = sum(float(ops.nodeMass(t)[self.ground_dof - 1]) for t in ops.getNodeTags()
                    if len(ops.nodeMass(t)) >= self.ground_dof and (int(t), self.ground_dof) in eq)
        massive = sum(1 for m in mass.values() if m > 0.0)
        small = len(set(eq.values())) <= CD_DENSE_DOFS
        element_mass = False
        if total <= 0.0:
            # No nodal mass: is there mass in the elements? The assembled mass matrix says (small models).
            assembled = self._assembled_mass() if small else None
            element_mass = assembled is None or assembled > 0.0
            if assembled is None:
                notes.append('no nodal mass, and the model is too large for the assembled mass matrix: element '
                             'masses are assumed and the mass checks skipped')
        lam = self._eigen(min(3, massive) if massive else 1, dense=small) if (massive or element_mass) else []
        periods = np.array([2.0 * math.pi / math.sqrt(x) for x in lam if x > 0.0 and math.isfinite(x)])
        part, modal = self._participation(len(periods), total)
        ref_mass = mass.get(eq[(self.ref_node, self.ref_dof)]) if self.ref_node else None
        f = ModelFacts(source=self.source, units=u.value, nodes=len(ops.getNodeTags()), dofs=len(set(eq.values())),
                       total_mass=total * u.mass, massive_dofs=massive, element_mass=element_mass,
                       interface=(self.node, self.dof),
                       interface_mass=mass.get(eq[(self.node, self.dof)], 0.0) * u.mass,
                       reference=(self.ref_node, self.ref_dof) if self.ref_node else None,
                       reference_mass=None if ref_mass is None else ref_mass * u.mass, periods=periods,
                       participation=part, interface_modal=modal, build_time=self.build_time,
                       build_commands=tuple(call_text(n, a) for n, a, _ in calls), loads_held=self.loads_held,
                       initial_interface=self._u0 * u.length, notes=notes)
        if element_mass:
            notes.append('the model has no nodal mass but has modes: its mass is in its elements, which the nodal '
                         'mass checks cannot see')
        return f

    def _assembled_mass(self) -> float:
        """The trace of the assembled mass matrix (model units), element masses included: OpenSees'
        ``GimmeMCK`` integrator forms M alone on a dense system, read back with ``printA``; the analysis is
        wiped after, and the probe's own OpenSees messages (a singular M cannot be factorised) dropped."""
        ops = self.ops
        self._relay()  # what build said is the user's: handed over before the probe's own words are dropped
        ops.wipeAnalysis()
        try:
            ops.system('FullGeneral')
            ops.numberer('Plain')
            ops.constraints('Transformation')
            ops.algorithm('Linear')
            ops.integrator('GimmeMCK', 1.0, 0.0, 0.0)
            ops.analysis('Transient')
            ops.analyze(1, 0.0)  # forms M (the solve of a singular one fails; the matrix is there)
            n = int(ops.systemSize())
            a = np.asarray(ops.printA('-ret'), dtype=float)
            return float(np.trace(a.reshape(n, n))) if n and a.size == n * n else 0.0
        except Exception:
            return 0.0
        finally:
            ops.wipeAnalysis()
            ops.setTime(0.0)
            OUTPUT.take()

    def _eigen(self, k: int, dense: bool) -> list[float]:
        """The lowest ``k`` eigenvalues (rad^2/s^2) of the model, on an analysis of its own (whatever ``build``
        ran): the dense solver first for a small model (Arpack cannot take as many modes as DOFs with mass),
        else OpenSees' default one first; [] if neither works (no mass)."""
        ops = self.ops
        tries: tuple[tuple[Any, ...], ...] = ((k,), ('-fullGenLapack', k))
        for args in (tries[::-1] if dense else tries):
            ops.wipeAnalysis()
            try:
                lam = [float(x) for x in ops.eigen(*args)]
            except Exception:  # OpenSeesError: no mass, or too few DOFs with mass for the solver
                continue
            finally:
                ops.wipeAnalysis()
            if lam and all(math.isfinite(x) and x > 0.0 for x in lam):
                return lam
        return []

    def _participation(self, k: int, total: float) -> tuple[np.ndarray, np.ndarray]:
        """Effective modal mass ratios in the direction of shaking, and the interface deformation of each mode
        times its participation factor (dimensionless: per unit modal displacement), from the nodal masses;
        NaN where not computable."""
        ops = self.ops
        part = np.full(k, math.nan)
        modal = np.full(k, math.nan)
        if total <= 0.0:
            return part, modal
        for j in range(1, k + 1):
            try:
                num = den = 0.0
                for t in ops.getNodeTags():
                    m = ops.nodeMass(t)
                    phi = ops.nodeEigenvector(t, j)
                    for dof, (mi, p) in enumerate(zip(m, phi), start=1):
                        den += mi * p * p
                        if dof == self.ground_dof:
                            num += mi * p
                iface = ops.nodeEigenvector(self.node, j, self.dof)
                if self.ref_node:
                    iface -= ops.nodeEigenvector(self.ref_node, j, self.ref_dof)
            except Exception:  # eigenvectors no longer held (a solver that keeps none)
                break
            if den > 0.0:
                part[j - 1] = num * num / den / total
                modal[j - 1] = num / den * iface
        return part, modal

    def _cd_limit(self, required: bool) -> None:
        """The central-difference stability limit ``2 / omega_max`` (:attr:`facts`.dt_limit), from an eigen solve
        of its own on a wiped analysis (whatever ``build`` ran: a second ``fullGenLapack`` eigen after build's
        finds no EigenSOE); refuses a ``dt`` above it, or massless DOFs, when ``required`` (the integrator is
        central difference). Otherwise computed only for models of up to :data:`CD_DENSE_DOFS` DOFs with mass
        on every DOF, for the pre-flight's report."""
        eq, mass = self._equations()
        massless = [k for k in set(eq.values()) if mass.get(k, 0.0) <= 0.0]
        n = len(set(eq.values()))
        if massless:
            if required:
                node, dof = sorted(massless)[0]
                raise ConfigError(self.source, 'mass', f'{len(massless)} free DOFs have no mass (node {node} DOF '
                                  f'{dof} among them): central difference cannot be used (its step matrix M/dt^2 + '
                                  'C/(2 dt) is singular); use integrator alpha_os')
            self.facts.notes.append(f'central difference: not applicable ({len(massless)} of {n} free DOFs have no '
                                    'mass)')
            return
        if not required and n > CD_DENSE_DOFS:
            return
        ops = self.ops
        ops.wipeAnalysis()
        try:
            lam = np.asarray(ops.eigen('-fullGenLapack', max(n - 1, 1)), dtype=float)
        except Exception as exc:
            if not required:
                return
            raise ModelError(f'{self.source}: eigenvalue analysis for the stability check failed ({error_text(exc)})'
                             ) from exc
        finally:
            ops.wipeAnalysis()
        w = math.sqrt(float(np.max(lam)))
        limit = 2.0 / w
        self.omega_max = w
        self.facts.dt_limit = limit
        if required and self.dt >= limit:
            raise ConfigError('parameter', 'dt', f'{self.dt!r} s is above the central-difference stability limit '
                              f'{limit:.6g} s of {self.source} (highest mode {w:.6g} rad/s = '
                              f'{w / (2 * math.pi):.6g} Hz, Omega = {w * self.dt:.4g} > 2): use integrator alpha_os')

    def _iface(self, fn: Any) -> float:
        """``fn(node, dof)`` at the interface, less the reference node's (model units)."""
        x = fn(self.node, self.dof)
        if self.ref_node:
            x -= fn(self.ref_node, self.ref_dof)
        return float(x)
