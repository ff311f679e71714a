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
"""

from __future__ import annotations

import atexit
import math
import os
import re
import runpy
import tempfile
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from rlt_common.errors import ConfigError, ModelError
from rlt_numerical.integrators import Integrator
from rlt_numerical.preflight import Finding, Level, ModelFacts, check_model
from rlt_numerical.units import Units

OPENSEES_INTEGRATORS = ('central_difference', 'alpha_os')
_GM_SERIES, _GM_PATTERN = 9001, 9001
_LOAD_SERIES, _LOAD_PATTERN = 9002, 9002
_PARAM_IFACE, _PARAM_REF = 9001, 9002
#: Commands of ``build`` that concern the analysis, noted when it ran them (the backend owns the analysis).
_ANALYSIS_COMMANDS = frozenset({'analysis', 'analyze', 'integrator', 'loadConst', 'setTime', 'eigen', 'wipeAnalysis',
                                'algorithm', 'system', 'test', 'constraints', 'numberer'})
#: Nodal velocity (model length units per s) above which ``build`` left the model moving.
_AT_REST = 1e-9
#: Free DOFs up to which the pre-flight reports the central-difference limit of a model that does not use it
#: (a dense eigen solve of all modes).
CD_DENSE_DOFS = 300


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
    OUTPUT.capture(ops)
    return ops


class OpenSeesOutput:
    """OpenSees' own output (``opserr``: warnings, errors), captured into a file of this process
    (``logFile FILE -noEcho``) so that it never mixes with a one-line error, and handed over as lines.

    OpenSees ends some messages without a line break ("... VERY SLOW. Consider using the default eigen
    solver.WARNING ..."): a message that starts mid-line is split onto a line of its own.
    """

    _JOINED = re.compile(r'(?<=[^\s])(?=(?:WARNING|WANRING|ERROR|FATAL)\b)')

    def __init__(self) -> None:
        self.path: str | None = None
        self._pos = 0

    def capture(self, ops: ModuleType) -> None:
        if self.path is not None:
            return
        try:
            fd, path = tempfile.mkstemp(prefix=f'rlt-opensees-{os.getpid()}-', suffix='.log')
            os.close(fd)
            ops.logFile(path, '-noEcho')
        except Exception:  # no temporary folder, or an OpenSees without logFile: its output stays on stderr
            return
        self.path = path
        atexit.register(self._remove)

    def take(self) -> list[str]:
        """The lines OpenSees wrote since the last call (empty lines dropped)."""
        if self.path is None:
            return []
        try:
            with open(self.path, 'rb') as f:
                f.seek(self._pos)
                data = f.read()
        except OSError:
            return []
        self._pos += len(data)
        text = self._JOINED.sub('\n', data.decode('utf-8', errors='replace'))
        return [line.rstrip() for line in text.splitlines() if line.strip()]

    def _remove(self) -> None:
        if self.path is not None:
            try:
                os.unlink(self.path)
            except OSError:
                pass


#: The capture of this process (OpenSees holds one log file per process).
OUTPUT = OpenSeesOutput()


class _CommandFailed(Exception):
    def __init__(self, command: str, error: BaseException) -> None:
        super().__init__(command)
        self.command = command
        self.error = error


def _call_text(name: str, args: tuple[Any, ...]) -> str:
    text = ', '.join(repr(a) for a in args)
    return f'ops.{name}({text if len(text) <= 60 else text[:57] + "..."})'


class _TracedOps:
    """The ``ops`` module as ``build`` sees it: every command goes through to OpenSees; the analysis
    commands are noted (with what ``analyze`` returned), and a command that raises is named."""

    def __init__(self, ops: ModuleType) -> None:
        self._ops = ops
        self.calls: list[tuple[str, tuple[Any, ...], Any]] = []

    def __getattr__(self, name: str) -> Any:
        attr = getattr(self._ops, name)
        if not callable(attr):
            return attr

        def command(*args: Any, **kwargs: Any) -> Any:
            try:
                result = attr(*args, **kwargs)
            except Exception as exc:  # OpenSeesError, or a wrong argument type
                raise _CommandFailed(_call_text(name, args), exc) from exc
            if name in _ANALYSIS_COMMANDS:
                self.calls.append((name, args, result))
            return result
        return command


def _load_build(path: Path) -> Any:
    src = str(path)
    if not path.is_file():
        raise ConfigError(src, '', 'is a folder, not an OpenSees model file' if path.is_dir() else
                          'OpenSees model file not found')
    import sys
    # As Python runs a script: its folder on the path, so that it (and its build) imports its own helpers.
    folder = str(path.resolve().parent)
    if folder not in sys.path:
        sys.path.insert(0, folder)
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
        build = _load_build(Path(model_file))
        self.ops = ops = import_opensees()
        self._relay()  # what an earlier model of this process left
        ops.wipe()
        traced = _TracedOps(ops)
        try:
            try:
                spec = build(traced)
            except _CommandFailed as exc:
                raise ConfigError(self.source, 'build', f'{exc.command} failed in build(ops) ({_reason(exc.error)})'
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

    def _relay(self) -> None:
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
                raise ConfigError(self.source, 'build', f'{_call_text(name, args)} returned {result} in build(ops): '
                                  'its analysis (gravity?) failed, so the model is not in the state it describes')
        t = float(ops.getTime())
        patterns = tuple(int(p) for p in ops.getPatterns())
        moving = self._moving()
        if moving:
            node, dof, v = moving
            raise ConfigError(self.source, 'build', f'build(ops) left the model moving (node {node} DOF {dof} at '
                              f'{v:.3g} {self.units.names[1]}/s): a test starts at rest')
        ran = [_call_text(n, a) for n, a, _ in calls if n in ('analysis', 'analyze', 'loadConst', 'setTime')]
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
                       build_commands=tuple(_call_text(n, a) for n, a, _ in calls), loads_held=self.loads_held,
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
                              f'OpenSees system {self.system!r} failed ({_reason(exc)})') from exc
        ops.algorithm('Linear', '-initial', '-factorOnce')
        if self.name == 'central_difference':
            ops.integrator('CentralDifference')
        else:
            ops.integrator('AlphaOS', 1.0 + self.alpha)
        ops.analysis('Transient')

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
            raise ModelError(f'{self.source}: eigenvalue analysis for the stability check failed ({_reason(exc)})'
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

    # -- interface (SI outside, model units inside) -------------------------------------------------
    def _iface(self, fn: Any) -> float:
        x = fn(self.node, self.dof)
        if self.ref_node:
            x -= fn(self.ref_node, self.ref_dof)
        return float(x)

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
            raise ModelError(f'{self.source}: OpenSees analysis failed at step {self.i} ({_reason(exc)})') from exc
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


def _reason(exc: BaseException) -> str:
    """An OpenSees error's text, without its pointer to the log ("See stderr output")."""
    text = str(exc).strip()
    if not text or text.lower().startswith(('see stderr', 'see log')):
        return f"{type(exc).__name__}; OpenSees' output is in the log"
    return f'{type(exc).__name__}: {text}'
