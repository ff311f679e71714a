"""Case files: one YAML per test case, holding every parameter of every node.

Layout::

    name: paper-simulation
    description: ...
    clock: accelerated            # accelerated | realtime (applies to every node)
    methods: [rlt, rtht]          # what `--method all` runs
    reference_velocity: implicit  # implicit | backward (pure-numerical reference)
    nodes:                        # ROS 2 parameter-file layout, one section per node
      numerical_node: {ros__parameters: {...}}
      restart_node:   {ros__parameters: {...}}
      actuator_node:  {ros__parameters: {...}}
    method_overrides:             # per-method changes, e.g. the RTHT's computational delay
      rtht: {numerical_node: {compute_delay: 0.0}}
    runs:                         # optional: named runs, each a method with its own overrides (on top of
      rlt-1: {method: rlt, overrides: {restart_node: {cycle_period: 7.0}}}   # method_overrides); without
      rtht: {method: rtht}        # it there is one run per entry of `methods`, named after the method

Every value is checked against the nodes' own :class:`~rlt_common.params.ParamSpec` tuples, and the
cross-node invariants (same ``dt``, same sample period, the period fits the last cycle) are checked before
any process starts, so a bad case is refused with one line naming the file and key.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import yaml

from rlt_actuator_sim.params import PARAMETERS as ACTUATOR_PARAMETERS
from rlt_actuator_sim.params import ActuatorParams, check_abort_bounds
from rlt_common.errors import ConfigError
from rlt_common.params import ParamSpec, validate
from rlt_common.timebase import samples_per_step
from rlt_numerical.ground_motion import GroundMotion, load_ground_motion
from rlt_numerical.params import PARAMETERS as NUMERICAL_PARAMETERS
from rlt_numerical.params import NumericalParams
from rlt_numerical.structure import VelocityMethod
from rlt_restart_module.cycle_builder import check_period
from rlt_restart_module.params import PARAMETERS as RESTART_PARAMETERS
from rlt_restart_module.params import RestartParams, config_from_params

NODE_SPECS: dict[str, tuple[ParamSpec, ...]] = {
    'numerical_node': NUMERICAL_PARAMETERS,
    'restart_node': RESTART_PARAMETERS,
    'actuator_node': ACTUATOR_PARAMETERS,
}
METHODS = ('rlt', 'rtht')
CLOCKS = ('accelerated', 'realtime')
_TOP_KEYS = {'name', 'description', 'clock', 'methods', 'reference_velocity', 'nodes', 'method_overrides', 'runs'}


def shipped_cases_dir() -> Path:
    """Directory of the case files installed with rlt_bringup (share/rlt_bringup/cases)."""
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('rlt_bringup')) / 'cases'


def find_case(name_or_path: str) -> Path:
    """Resolve a case name (``paper-simulation``) or a path to a case YAML.

    Raises:
        ConfigError: If neither a file nor a shipped case of that name exists.
    """
    p = Path(name_or_path).expanduser()
    if p.is_file():
        return p.resolve()
    if p.suffix in ('.yaml', '.yml') or '/' in name_or_path:
        raise ConfigError(name_or_path, '', 'case file not found')
    try:
        shipped = shipped_cases_dir()
    except (LookupError, ValueError) as exc:
        raise ConfigError(name_or_path, '', f'not a file, and shipped cases are not installed ({exc})') from exc
    cand = shipped / f'{name_or_path}.yaml'
    if not cand.is_file():
        known = ', '.join(sorted(q.stem for q in shipped.glob('*.yaml')))
        raise ConfigError(name_or_path, '', f'no such case (shipped cases: {known})')
    return cand


@dataclass
class RunConfig:
    """Everything one run of one method needs: validated parameters of every node."""

    case_name: str
    case_path: str
    method: str
    clock: str
    reference_velocity: VelocityMethod
    params: dict[str, dict[str, Any]]
    label: str = ''
    #: What the model's pre-flight changed (build's analysis wiped, its time set to 0...), one line each.
    model_notes: list[str] = field(default_factory=list)
    #: Its warnings (the first period, the damper rule close to its limit), one line each.
    model_warnings: list[str] = field(default_factory=list)
    #: Ground motions read already, by what they were read with (see :meth:`ground_motion`); the runs of one
    #: case share one, so a command reads each record once.
    motions: dict[tuple[Any, ...], GroundMotion] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.label = self.label or self.method

    @property
    def numerical(self) -> dict[str, Any]:
        return self.params['numerical_node']

    @property
    def restart(self) -> dict[str, Any]:
        return self.params['restart_node']

    @property
    def actuator(self) -> dict[str, Any]:
        return self.params['actuator_node']

    # Typed views of the same values (built on each access: the dicts above stay the editable source).
    @property
    def numerical_params(self) -> NumericalParams:
        return NumericalParams.from_values(self.numerical)

    @property
    def restart_params(self) -> RestartParams:
        return RestartParams.from_values(self.restart)

    @property
    def actuator_params(self) -> ActuatorParams:
        return ActuatorParams.from_values(self.actuator)

    def substructure(self):
        """The numerical substructure's integrator, built from the parameters (model, integrator, files)."""
        from rlt_numerical.substructure import make_integrator
        return make_integrator(self.numerical_params, self.ground_motion().acceleration, Path(self.case_path).parent,
                               f'{self.case_path}: nodes.numerical_node')

    def ground_motion(self) -> GroundMotion:
        """The excitation of the run (m/s^2, one sample per step), read from its file once: later calls, and
        the other runs of the case with the same ground-motion parameters, get the same (read-only) record.

        Raises:
            GroundMotionError: If the file cannot be read or used.
        """
        n = self.numerical
        key = (n['ground_motion_file'], n['ground_motion_units'], n['dt'], n['target_pga'], n['duration'],
               str(Path(self.case_path).parent))
        gm = self.motions.get(key)
        if gm is None:
            gm = load_ground_motion(n['ground_motion_file'], units=n['ground_motion_units'], dt=n['dt'],
                                    target_pga=n['target_pga'], duration=n['duration'],
                                    base_dir=Path(self.case_path).parent)
            gm.acceleration.flags.writeable = False  # shared by every user of this run (and of its case)
            self.motions[key] = gm
        return gm

    def ros_parameters(self) -> dict[str, dict[str, dict[str, Any]]]:
        """The parameters in ROS 2 parameter-file layout (``{node: {ros__parameters: {...}}}``)."""
        return {node: {'ros__parameters': dict(p)} for node, p in self.params.items()}


@dataclass
class Case:
    """A loaded, validated case file."""

    path: Path
    name: str
    description: str
    clock: str
    methods: tuple[str, ...]
    reference_velocity: VelocityMethod
    nodes: dict[str, dict[str, Any]]
    overrides: dict[str, dict[str, dict[str, Any]]]
    runs: dict[str, tuple[str, dict[str, dict[str, Any]]]] = field(default_factory=dict)
    #: The ground motions its runs have read (shared by their :class:`RunConfig`s: one read per record).
    motions: dict[tuple[Any, ...], GroundMotion] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.runs:
            self.runs = {m: (m, {}) for m in self.methods}

    def run_config(self, run: str, *, duration: float | None = None, clock: str | None = None,
                   settings: dict[str, dict[str, Any]] | None = None) -> RunConfig:
        """Validated parameters for one run (a name of :attr:`runs`, or a method), with command-line
        overrides applied (``settings``: ``{node: {parameter: value}}``, applied last).

        Raises:
            ConfigError: naming the case file and key, on any invalid or inconsistent value.
            GroundMotionError: If the ground-motion file cannot be used.
        """
        src = str(self.path)
        if run in self.runs:
            method, run_overrides = self.runs[run]
        elif run in METHODS:
            method, run_overrides = run, {}
        else:
            raise ConfigError(src, 'runs', f'unknown run {run!r} (known: {", ".join([*self.runs, *METHODS])})')
        clock = clock or self.clock
        if clock not in CLOCKS:
            raise ConfigError(src, 'clock', f'unknown clock {clock!r} (known: {", ".join(CLOCKS)})')
        raw = copy.deepcopy(self.nodes)
        for layer in (self.overrides.get(method, {}), run_overrides, settings or {}):
            for node, values in layer.items():
                if node not in NODE_SPECS:
                    raise ConfigError(src, node, f'unknown node (known: {", ".join(NODE_SPECS)})')
                raw.setdefault(node, {}).update(values)
        raw['numerical_node']['clock'] = clock
        raw['restart_node']['clock'] = clock
        raw['actuator_node']['clock'] = clock
        raw['restart_node']['method'] = method
        if duration is not None:
            if not duration > 0:
                raise ConfigError('--duration', '', f'must be > 0 s, got {duration!r}')
            raw['numerical_node']['duration'] = float(duration)
        params = {node: validate(specs, raw.get(node), f'{src}: nodes.{node}') for node, specs in NODE_SPECS.items()}
        for limit in ('velocity_limit', 'acceleration_limit', 'jump_limit'):  # run-ups and compensated loads within
            params['restart_node'][limit] = params['actuator_node'][limit]
        params['actuator_node']['initial_position'] = params['restart_node']['initial_displacement']  # WELCOME's
        mf = str(params['numerical_node']['model_file'])
        if mf and not mf.startswith('package://') and not Path(mf).expanduser().is_absolute():
            # The nodes run elsewhere: a path relative to the case file is made absolute here.
            params['numerical_node']['model_file'] = str((self.path.parent / Path(mf).expanduser()).resolve())
        rc = RunConfig(self.name, src, method, clock, self.reference_velocity, params, run, motions=self.motions)
        num, rst, act = rc.numerical, rc.restart, rc.actuator
        if abs(num['dt'] - rst['dt']) > 1e-12:
            raise ConfigError(src, 'nodes.restart_node.dt',
                              f'{rst["dt"]!r} s differs from numerical_node.dt {num["dt"]!r} s')
        if abs(rst['sample_period'] - act['sample_period']) > 1e-15:
            raise ConfigError(src, 'nodes.actuator_node.sample_period',
                              f'{act["sample_period"]!r} s differs from restart_node.sample_period '
                              f'{rst["sample_period"]!r} s')
        samples_per_step(num['dt'], rst['sample_period'], f'{src}: nodes.numerical_node')
        gm = rc.ground_motion()
        integ = rc.substructure()  # builds the model: a bad file or an unstable integrator is refused here
        self._preflight(rc, integ, gm.acceleration)
        if method == 'rlt':
            check_period(rst['cycle_period'], len(gm.acceleration), num['dt'], rst['reset_duration'],
                         f'{src}: nodes.restart_node')
        try:  # the restart node's settings as it builds them (the window, the compensator of this method)
            cfg = config_from_params(rc.restart_params)
            cfg.window.validate(num['dt'], rst['sample_period'])
        except ConfigError as exc:
            raise ConfigError(f'{src}: nodes.restart_node', exc.key, exc.problem) from None
        if clock == 'realtime' and rst['stream_lead'] + rst['stream_period'] > act['buffer_depth'] + 1e-12:
            raise ConfigError(src, 'nodes.restart_node.stream_lead',
                              f'{rst["stream_lead"]!r} s plus one stream_period ({rst["stream_period"]!r} s) exceeds '
                              f'the actuator\'s buffer_depth {act["buffer_depth"]!r} s')
        check_abort_bounds(rc.actuator_params, src, 'nodes.actuator_node.')
        for bound, limit in (('abort_velocity', 'velocity_limit'), ('abort_acceleration', 'acceleration_limit')):
            if rst[bound] > act[limit]:
                raise ConfigError(src, f'nodes.restart_node.{bound}', f'{rst[bound]!r} exceeds the actuator\'s '
                                  f'{limit} {act[limit]!r}: the streamed return to rest must stay within its limits')
        if rst['stroke_limit'] > act['stroke_limit']:
            raise ConfigError(src, 'nodes.restart_node.stroke_limit',
                              f'{rst["stroke_limit"]!r} m exceeds the actuator\'s stroke_limit '
                              f'{act["stroke_limit"]!r} m')
        return rc


    def _preflight(self, rc: RunConfig, integ: Any, ag: Any) -> None:
        """The model's pre-flight with the case's damper: ``dt c_eff / m`` at the peak velocity the first mode
        makes the record expect (:mod:`rlt_numerical.preflight`); an error is refused naming the model file."""
        facts = getattr(integ, 'facts', None)
        if facts is None:
            return
        from rlt_numerical.preflight import Level, check_damper, expected_peak_velocity
        num, act = rc.numerical, rc.actuator
        v, how = expected_peak_velocity(facts, ag, num['dt'])
        found = check_damper(facts, num['dt'], act['damper_coefficient'], act['damper_exponent'], v, how)
        if found is not None and found.level is Level.ERROR:
            raise ConfigError(f'{facts.source} (nodes.numerical_node.model_file of {self.path})', found.key,
                              found.message)
        rc.model_notes = list(facts.notes)
        rc.model_warnings = [w.message for w in integ.findings] + ([found.message] if found is not None else [])


def _mapping(value: Any, src: str, key: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(src, key, f'must be a mapping, got {type(value).__name__}')
    return value


def load_case(name_or_path: str) -> Case:
    """Load and structurally validate a case file (values are checked per run by :meth:`Case.run_config`).

    Raises:
        ConfigError: On a missing file, invalid YAML, or an unknown or malformed key.
    """
    path = find_case(name_or_path)
    src = str(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(src, '', f'cannot read ({exc.strerror or exc})') from exc
    try:
        text = raw.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise ConfigError(src, '', f'not a text file (byte {exc.start} is not UTF-8): a case file is YAML') from None
    if '\0' in text:
        raise ConfigError(src, '', f'not a text file (a NUL byte at {text.index(chr(0))}): a case file is YAML')
    try:
        # libyaml's safe loader where PyYAML has it: 10x the pure-Python parser, the same values and errors
        data = yaml.load(text, Loader=getattr(yaml, 'CSafeLoader', yaml.SafeLoader))  # noqa: S506 - a safe loader
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f'line {mark.line + 1}' if mark is not None else 'YAML'
        problem = ' '.join(str(getattr(exc, 'problem', None) or exc).split())
        raise ConfigError(src, where, f'invalid YAML ({problem})') from None
    except (ValueError, TypeError, OverflowError) as exc:  # e.g. a timestamp with month 13
        raise ConfigError(src, 'YAML', f'invalid value ({" ".join(str(exc).split())})') from None
    except RecursionError:
        raise ConfigError(src, 'YAML', 'nested too deeply') from None
    if data is None:
        raise ConfigError(src, '', 'empty case file: a case names its nodes\' parameters under nodes: (see the '
                          'shipped cases, e.g. paper-simulation.yaml)')
    data = _mapping(data, src, '')
    unknown = [k for k in data if not isinstance(k, str) or k not in _TOP_KEYS]
    if unknown:
        raise ConfigError(src, str(unknown[0])[:60], f'unknown key (known: {", ".join(sorted(_TOP_KEYS))})')
    if 'nodes' not in data:
        raise ConfigError(src, 'nodes', 'missing: a case names its nodes\' parameters under nodes: (see the shipped '
                          'cases, e.g. paper-simulation.yaml)')
    nodes_raw = _mapping(data.get('nodes'), src, 'nodes')
    nodes: dict[str, dict[str, Any]] = {}
    for node, section in nodes_raw.items():
        if not isinstance(node, str) or node not in NODE_SPECS:
            raise ConfigError(src, f'nodes.{node}', f'unknown node (known: {", ".join(NODE_SPECS)})')
        section = _mapping(section, src, f'nodes.{node}')
        if any(k != 'ros__parameters' for k in section):
            raise ConfigError(src, f'nodes.{node}', 'expected only a ros__parameters mapping')
        nodes[node] = dict(_mapping(section.get('ros__parameters'), src, f'nodes.{node}.ros__parameters'))
    for node in NODE_SPECS:
        nodes.setdefault(node, {})
    overrides: dict[str, dict[str, dict[str, Any]]] = {}
    for method, per_node in _mapping(data.get('method_overrides'), src, 'method_overrides').items():
        if not isinstance(method, str) or method not in METHODS:
            raise ConfigError(src, f'method_overrides.{method}', f'unknown method (known: {", ".join(METHODS)})')
        overrides[method] = {}
        for node, values in _mapping(per_node, src, f'method_overrides.{method}').items():
            if not isinstance(node, str) or node not in NODE_SPECS:
                raise ConfigError(src, f'method_overrides.{method}.{node}', 'unknown node')
            overrides[method][node] = dict(_mapping(values, src, f'method_overrides.{method}.{node}'))
    methods = data.get('methods', list(METHODS))
    if (not isinstance(methods, list) or not methods
            or any(not isinstance(m, str) or m not in METHODS for m in methods)):
        raise ConfigError(src, 'methods', f'must be a list drawn from {", ".join(METHODS)}, got {methods!r}')
    runs: dict[str, tuple[str, dict[str, dict[str, Any]]]] = {}
    for name, spec in _mapping(data.get('runs'), src, 'runs').items():
        spec = _mapping(spec, src, f'runs.{name}')
        if not isinstance(name, str) or not name.replace('-', '').replace('_', '').isalnum():
            raise ConfigError(src, f'runs.{name}', 'a run name may hold letters, digits, - and _ only')
        extra = [k for k in spec if k not in ('method', 'overrides')]
        if extra:
            raise ConfigError(src, f'runs.{name}', f'unknown key {str(extra[0])[:60]!r} (known: method, overrides)')
        if not isinstance(spec.get('method'), str) or spec.get('method') not in METHODS:
            raise ConfigError(src, f'runs.{name}.method', f'must be one of {", ".join(METHODS)}, got '
                              f'{spec.get("method")!r}')
        per_node = {}
        for node, values in _mapping(spec.get('overrides'), src, f'runs.{name}.overrides').items():
            if not isinstance(node, str) or node not in NODE_SPECS:
                raise ConfigError(src, f'runs.{name}.overrides.{node}', 'unknown node')
            per_node[node] = dict(_mapping(values, src, f'runs.{name}.overrides.{node}'))
        runs[name] = (spec['method'], per_node)
    ref_v = data.get('reference_velocity', 'implicit')
    if not isinstance(ref_v, str) or ref_v not in ('implicit', 'backward'):
        raise ConfigError(src, 'reference_velocity', f'must be implicit or backward, got {ref_v!r}')
    ref_v = cast(VelocityMethod, ref_v)
    clock = data.get('clock', 'accelerated')
    if not isinstance(clock, str) or clock not in CLOCKS:
        raise ConfigError(src, 'clock', f'must be accelerated or realtime, got {clock!r}')
    return Case(path, str(data.get('name', path.stem)), str(data.get('description', '')), clock,
                tuple(methods), ref_v, nodes, overrides, runs)


def parse_settings(items: list[str]) -> dict[str, dict[str, Any]]:
    """``NODE.PARAM=VALUE`` strings (the ``--set`` option) as ``{node: {param: value}}``; values are read
    as YAML scalars (``0.5``, ``true``, ``rlt``).

    Raises:
        ConfigError: On an item that is not of that form.
    """
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key, eq, value = item.partition('=')
        node, dot, param = key.partition('.')
        if not (eq and dot and node and param):
            raise ConfigError('--set', item, 'expected NODE.PARAM=VALUE, e.g. restart_node.stream_lead=0.5')
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            problem = ' '.join(str(getattr(exc, 'problem', None) or exc.__class__.__name__).split())
            raise ConfigError('--set', item, f'value is not a YAML scalar ({problem})') from None
        except (ValueError, TypeError, OverflowError, RecursionError) as exc:  # e.g. a date with month 13
            raise ConfigError('--set', item, f'value is not a YAML scalar ({exc.__class__.__name__})') from None
        if isinstance(parsed, (dict, list)):
            raise ConfigError('--set', item, 'value is not a YAML scalar (a list or mapping)')
        out.setdefault(node, {})[param] = parsed
    return out
