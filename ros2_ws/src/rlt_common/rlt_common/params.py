"""Typed parameter specifications, shared by the nodes (which declare them) and the ``rlt`` command
(which validates case files against them before anything starts).

A node's parameters are a tuple of :class:`ParamSpec`. The rclpy side (:mod:`rlt_common.ros`) turns each
spec into a declared parameter with a ``ParameterDescriptor`` carrying the description and range; the
pure side (:func:`validate`) checks a plain mapping with the same rules, so a bad case file is refused
with the same one-line message a node would give.

Once checked, a node's values become one typed, frozen object (a :class:`Params` dataclass, one per node,
its fields named and typed as the specs, a mode as an :class:`enum.Enum`): the code behind the edge reads
``p.clock is ClockMode.REALTIME``, never ``p['clock'] == 'realtime'``. :func:`spec_mismatches` proves a
dataclass and its specs agree (a unit test runs it for every node).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, TypeVar

from rlt_common.errors import ConfigError

ParamValue = bool | int | float | str
_P = TypeVar('_P', bound='Params')


def choices(modes: type[enum.Enum]) -> tuple[str, ...]:
    """The values of a mode enum, as a string parameter's ``choices``."""
    return tuple(str(m.value) for m in modes)


@dataclass(frozen=True)
class ParamSpec:
    """One typed parameter.

    Attributes:
        name: Parameter name as declared on the node.
        type: ``bool``, ``int``, ``float`` or ``str``.
        default: Default value (of ``type``).
        description: One sentence, with the SI unit.
        unit: SI unit symbol, ``""`` when dimensionless.
        minimum: Inclusive lower bound for numbers, or ``None``.
        maximum: Inclusive upper bound for numbers, or ``None``.
        choices: Allowed values for strings; empty means any.
        exclusive_minimum: When true the lower bound itself is not allowed (strictly positive values).
    """

    name: str
    type: type
    default: ParamValue
    description: str
    unit: str = ''
    minimum: float | int | None = None
    maximum: float | int | None = None
    choices: tuple[str, ...] = field(default_factory=tuple)
    exclusive_minimum: bool = False

    def check(self, value: Any, source: str) -> ParamValue:
        """Return ``value`` coerced to this spec's type, or raise :class:`ConfigError`.

        Args:
            value: The candidate value (from YAML or a ROS parameter).
            source: Where it came from, for the error message.
        """
        if self.type is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(source, self.name, f'expected a number, got {_shown(value)}')
            try:
                value = float(value)
            except OverflowError:
                raise ConfigError(source, self.name, f'must be finite, got {_shown(value)}') from None
            if not math.isfinite(value):
                raise ConfigError(source, self.name, f'must be finite, got {value!r}')
        elif self.type is int:
            if isinstance(value, bool) or not isinstance(value, int):
                if isinstance(value, float) and value.is_integer():
                    value = int(value)
                else:
                    raise ConfigError(source, self.name, f'expected an integer, got {_shown(value)}')
            if not -2**63 <= value < 2**63:
                raise ConfigError(source, self.name, f'{_shown(value)} does not fit a 64-bit integer')
        elif self.type is bool:
            if not isinstance(value, bool):
                raise ConfigError(source, self.name, f'expected true or false, got {_shown(value)}')
        elif self.type is str:
            if not isinstance(value, str):
                raise ConfigError(source, self.name, f'expected a string, got {_shown(value)}')
            if self.choices and value not in self.choices:
                raise ConfigError(source, self.name, f'{_shown(value)} is not one of {", ".join(self.choices)}')
            if '\0' in value:
                raise ConfigError(source, self.name, f'{_shown(value)} holds a NUL character')
        unit = f' {self.unit}' if self.unit else ''
        if self.minimum is not None and isinstance(value, (int, float)) and not isinstance(value, bool):
            if value < self.minimum or (self.exclusive_minimum and value <= self.minimum):
                op = '>' if self.exclusive_minimum else '>='
                raise ConfigError(source, self.name, f'must be {op} {self.minimum}{unit}, got {value!r}')
        if self.maximum is not None and isinstance(value, (int, float)) and not isinstance(value, bool):
            if value > self.maximum:
                raise ConfigError(source, self.name, f'must be <= {self.maximum}{unit}, got {value!r}')
        return typing.cast(ParamValue, value)


def _shown(value: Any) -> str:
    """``repr`` of a bad value, cut to keep the error on one short line."""
    try:
        text = repr(value)
    except Exception:  # noqa: BLE001 - a value from YAML always has a repr; be safe anyway
        text = f'<{type(value).__name__}>'
    text = text.replace('\n', '\\n')
    return text if len(text) <= 80 else text[:77] + '...'


def defaults(specs: Sequence[ParamSpec]) -> dict[str, ParamValue]:
    """Return ``{name: default}`` for ``specs``."""
    return {s.name: s.default for s in specs}


def validate(specs: Sequence[ParamSpec], values: Mapping[str, Any] | None, source: str) -> dict[str, ParamValue]:
    """Check a mapping of parameter values against ``specs`` and fill in defaults.

    Args:
        specs: The node's parameter specifications.
        values: Values given by the user (may be ``None`` or partial).
        source: File or node name for error messages.

    Returns:
        A complete ``{name: value}`` dict.

    Raises:
        ConfigError: On an unknown name, a wrong type or a value out of range.
    """
    by_name = {s.name: s for s in specs}
    out = defaults(specs)
    for key, value in (values or {}).items():
        if not isinstance(key, str) or key not in by_name:
            raise ConfigError(source, _shown(key) if not isinstance(key, str) else key,
                              f'unknown parameter (known: {", ".join(sorted(by_name))})')
        out[key] = by_name[key].check(value, source)
    return out


class Params:
    """Base of a node's typed parameters: a frozen dataclass whose fields are the node's specs, in order.

    A subclass sets :attr:`SPECS` and declares one field per spec, typed ``bool``, ``int``, ``float``, ``str``
    or, for a string with choices, the :class:`enum.Enum` whose values are those choices.
    """

    SPECS: ClassVar[tuple[ParamSpec, ...]] = ()

    @classmethod
    def from_values(cls: type[_P], values: Mapping[str, ParamValue]) -> _P:
        """Build from a complete mapping of checked values (:func:`validate`, or a node's declared ones).

        Raises:
            ConfigError: When a name is missing or a mode is not one of its enum's values.
        """
        kinds = _field_kinds(cls)
        kw: dict[str, Any] = {}
        for name, kind in kinds.items():
            if name not in values:
                raise ConfigError(cls.__name__, name, 'missing')
            v: Any = values[name]
            if isinstance(kind, type) and issubclass(kind, enum.Enum) and not isinstance(v, kind):
                try:
                    v = kind(v)
                except ValueError:
                    raise ConfigError(cls.__name__, name, f'{_shown(v)} is not one of '
                                      f'{", ".join(choices(kind))}') from None
            kw[name] = v
        return cls(**kw)

    @classmethod
    def validated(cls: type[_P], values: Mapping[str, Any] | None, source: str) -> _P:
        """:func:`validate` ``values`` (partial; defaults filled in) against :attr:`SPECS`, then build."""
        return cls.from_values(validate(cls.SPECS, values, source))

    @classmethod
    def defaults(cls: type[_P]) -> _P:
        """Every parameter at its default."""
        return cls.from_values(defaults(cls.SPECS))

    def as_dict(self) -> dict[str, ParamValue]:
        """``{name: value}`` as ROS declares them (a mode as its string)."""
        out: dict[str, ParamValue] = {}
        for name in _field_kinds(type(self)):
            v = getattr(self, name)
            out[name] = v.value if isinstance(v, enum.Enum) else v
        return out

    def replace(self: _P, **changes: Any) -> _P:
        """A copy with ``changes`` (checked against the specs, as any value)."""
        values = self.as_dict()
        values.update(changes)
        return type(self).validated(values, type(self).__name__)


_KINDS: dict[type, dict[str, Any]] = {}


def _field_kinds(cls: type) -> dict[str, Any]:
    """``{field name: its resolved type}``, in field order (a dataclass's annotations are strings here)."""
    if cls not in _KINDS:
        hints = typing.get_type_hints(cls)
        _KINDS[cls] = {f.name: hints[f.name] for f in dataclasses.fields(cls)}
    return _KINDS[cls]


def spec_mismatches(cls: type[Params]) -> list[str]:
    """Where a :class:`Params` dataclass and its :attr:`~Params.SPECS` disagree (empty: they agree).

    They agree when the fields are the specs in order, a field's type is the spec's type, or an enum (of
    ``str`` values) exactly when the spec is a string with choices, its values being those choices.
    """
    kinds = _field_kinds(cls)
    out = []
    names = [s.name for s in cls.SPECS]
    if list(kinds) != names:
        out.append(f'{cls.__name__}: fields {list(kinds)} are not the specs {names}')
    for s in cls.SPECS:
        kind = kinds.get(s.name)
        if kind is None:
            continue
        if s.choices:
            if not (isinstance(kind, type) and issubclass(kind, enum.Enum)) or choices(kind) != s.choices:
                out.append(f'{cls.__name__}.{s.name}: {kind} is not an enum of {s.choices}')
        elif kind is not s.type:
            out.append(f'{cls.__name__}.{s.name}: {kind} is not {s.type.__name__}')
    return out


#: Largest session id: ROS integer parameters are int64, the messages' field is uint64.
SESSION_MAX = 2**63 - 1

#: The session parameter every node of a run takes (``rlt run`` sets it; the recorder takes it too).
SESSION = ParamSpec('session', int, 0, "The run's session id (rlt run draws a random one): every rlt_msgs message "
                    'this node publishes carries it, and messages of another session (another run in the same ROS '
                    'domain, or stale samples of an earlier one) are dropped and counted. 0: a graph started by hand.',
                    '', 0, SESSION_MAX)
#: Whether the run is recorded (``rlt run`` sets it when it starts the recorder).
RECORDED = ParamSpec('recorded', bool, False, 'The run is recorded by recorder_node: the restart node watches its '
                     'heartbeat (a dead or hung recorder stops the test), and every node waits for it to subscribe to '
                     'its topics before it ends.')
#: The run key's file (``rlt run`` makes one per run; multi-host runs read one made by ``rlt keygen``).
KEY_FILE = ParamSpec('key_file', str, '', 'The run key (rlt keygen; mode 0600): this node tags every setpoint block, '
                     'measurement block, target and force it publishes (HMAC-SHA256) and refuses, counted, every one '
                     'it receives that is unauthenticated or replayed (docs/multi_host.md). Empty: none is tagged or '
                     'checked (a graph started by hand, warned at start).')
#: Parameters every node of the graph takes from the runner.
RUN_PARAMETERS: tuple[ParamSpec, ...] = (SESSION, RECORDED, KEY_FILE)
#: The point a resumed run goes on from (``rlt resume`` sets it on the numerical and restart nodes).
RESUME_FILE = ParamSpec('resume_file', str, '', 'The resume point of an interrupted run (an .npz that rlt resume '
                        'writes from the bag, rlt_common.resume): the numerical node re-integrates with its recorded '
                        'forces, the restart node restores its core at the end of the last accepted cycle. Empty: a '
                        'test from step 0.')


#: Parameters that name a file on the node's own host: their paths may differ between hosts, so the
#: configuration hash leaves them out (the run key is in it by its fingerprint instead).
HOST_LOCAL = frozenset({'key_file', 'resume_file'})


def run_configuration(specs: Sequence[ParamSpec], values: Mapping[str, Any]) -> dict[str, ParamValue]:
    """The values a node runs with, in ``specs``' order, each of its spec's type (a missing one: its default),
    without the :data:`HOST_LOCAL` ones: what :func:`config_hash` hashes."""
    out: dict[str, ParamValue] = {}
    for s in specs:
        if s.name in HOST_LOCAL:
            continue
        v = values.get(s.name, s.default)
        out[s.name] = s.check(v, 'configuration') if not isinstance(v, enum.Enum) else str(v.value)
    return out


def config_hash(configuration: Mapping[str, ParamValue], key_fingerprint: str = '') -> str:
    """16 hex digits of SHA-256 over a node's :func:`run_configuration` and its run key's fingerprint
    (floats by ``repr``: the same double gives the same text on every host)."""
    import hashlib
    import json
    text = json.dumps([[k, repr(v) if isinstance(v, float) else v] for k, v in configuration.items()]
                      + [['key', key_fingerprint]], separators=(',', ':'))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def first_difference(expected: Mapping[str, ParamValue], actual: Mapping[str, Any]) -> str | None:
    """The first parameter of ``expected`` whose value ``actual`` lacks or holds otherwise, as
    ``name: VALUE here, VALUE there``; ``None`` when they agree."""
    for k, v in expected.items():
        if k not in actual:
            return f'{k}: {v!r} here, not declared there'
        a = actual[k]
        if a != v or type(a) is not type(v):
            return f'{k}: {v!r} here, {a!r} there'
    return None
