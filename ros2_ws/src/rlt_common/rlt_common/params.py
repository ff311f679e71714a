"""Typed parameter specifications, shared by the nodes (which declare them) and the ``rlt`` command
(which validates case files against them before anything starts).

A node's parameters are a tuple of :class:`ParamSpec`. The rclpy side (:mod:`rlt_common.ros`) turns each
spec into a declared parameter with a ``ParameterDescriptor`` carrying the description and range; the
pure side (:func:`validate`) checks a plain mapping with the same rules, so a bad case file is refused
with the same one-line message a node would give.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

from rlt_common.errors import ConfigError

ParamValue = bool | int | float | str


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
                raise ConfigError(source, self.name, f'expected a number, got {value!r}')
            value = float(value)
            if not math.isfinite(value):
                raise ConfigError(source, self.name, f'must be finite, got {value!r}')
        elif self.type is int:
            if isinstance(value, bool) or not isinstance(value, int):
                if isinstance(value, float) and value.is_integer():
                    value = int(value)
                else:
                    raise ConfigError(source, self.name, f'expected an integer, got {value!r}')
        elif self.type is bool:
            if not isinstance(value, bool):
                raise ConfigError(source, self.name, f'expected true or false, got {value!r}')
        elif self.type is str:
            if not isinstance(value, str):
                raise ConfigError(source, self.name, f'expected a string, got {value!r}')
            if self.choices and value not in self.choices:
                raise ConfigError(source, self.name, f'{value!r} is not one of {", ".join(self.choices)}')
        unit = f' {self.unit}' if self.unit else ''
        if self.minimum is not None and isinstance(value, (int, float)) and not isinstance(value, bool):
            if value < self.minimum or (self.exclusive_minimum and value <= self.minimum):
                op = '>' if self.exclusive_minimum else '>='
                raise ConfigError(source, self.name, f'must be {op} {self.minimum}{unit}, got {value!r}')
        if self.maximum is not None and isinstance(value, (int, float)) and not isinstance(value, bool):
            if value > self.maximum:
                raise ConfigError(source, self.name, f'must be <= {self.maximum}{unit}, got {value!r}')
        return value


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
        if key not in by_name:
            raise ConfigError(source, str(key), f'unknown parameter (known: {", ".join(sorted(by_name))})')
        out[key] = by_name[key].check(value, source)
    return out
