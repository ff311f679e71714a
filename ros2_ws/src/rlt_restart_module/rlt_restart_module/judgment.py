"""The repeatability check ("judgment module") of restart loading.

After cycle i's load, the force measured over the history it shares with the previous accepted cycle
(samples 0 .. n (i-1)) is compared with that cycle's force::

    e_i = rms(F_i[0:m] - F_{i-1}[0:m]) / max(rms(F_{i-1}[0:m]), F_floor),   m = n (i-1) + 1

``F_floor`` keeps e_i meaningful while forces are still near zero at the start of the record. The cycle is
accepted when ``e_i <= tolerance``; otherwise it is repeated, up to ``max_attempts`` loadings, after which the
policy decides: ``abort`` stops the test, ``accept`` goes on with the last attempt, flagged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum, StrEnum

import numpy as np

from rlt_common.errors import ConfigError


class ExhaustedPolicy(StrEnum):
    """What happens when a cycle's loadings are exhausted without a repeatable force."""

    ABORT = 'abort'    #: stop the test
    ACCEPT = 'accept'  #: accept the last attempt, flagged


class Decision(Enum):
    """What to do after a cycle's judgment."""

    ACCEPT = 'accept'
    REPEAT = 'repeat'
    ACCEPT_FLAGGED = 'accept_flagged'
    ABORT = 'abort'


@dataclass(frozen=True)
class JudgmentConfig:
    """Settings of the repeatability check.

    Attributes:
        tolerance: Largest accepted normalised RMS difference e_i (-), >= 0.
        force_floor: F_floor (N), > 0.
        max_attempts: Loadings allowed per cycle, >= 1.
        exhausted_policy: :class:`ExhaustedPolicy` (or its string).
    """

    tolerance: float = 0.02
    force_floor: float = 1.0
    max_attempts: int = 3
    exhausted_policy: ExhaustedPolicy = ExhaustedPolicy.ABORT

    def __post_init__(self) -> None:
        if not (self.tolerance >= 0 and math.isfinite(self.tolerance)):
            raise ConfigError('restart_node', 'repeat_tolerance', f'must be >= 0, got {self.tolerance!r}')
        if not (self.force_floor > 0 and math.isfinite(self.force_floor)):
            raise ConfigError('restart_node', 'force_floor', f'must be > 0 N, got {self.force_floor!r}')
        if self.max_attempts < 1:
            raise ConfigError('restart_node', 'max_attempts', f'must be >= 1, got {self.max_attempts!r}')
        try:
            object.__setattr__(self, 'exhausted_policy', ExhaustedPolicy(self.exhausted_policy))
        except ValueError:
            raise ConfigError('restart_node', 'exhausted_policy',
                              f'must be abort or accept, got {self.exhausted_policy!r}') from None


def repeatability_error(current: np.ndarray, previous: np.ndarray | None, force_floor: float) -> float:
    """e_i for the current load force (shape ``(m_i,)``) against the previous accepted one (``(m_{i-1},)``).

    Returns NaN when there is no previous cycle (nothing to compare).
    """
    if previous is None or len(previous) == 0:
        return math.nan
    m = min(len(previous), len(current))
    prev = previous[:m]
    diff = current[:m] - prev
    rms_diff = math.sqrt(float(np.dot(diff, diff)) / m)
    rms_prev = math.sqrt(float(np.dot(prev, prev)) / m)
    return rms_diff / max(rms_prev, force_floor)


def decide(error: float, attempt: int, config: JudgmentConfig) -> Decision:
    """Decision for a judged attempt (1-based). NaN error (no previous cycle) is accepted."""
    if math.isnan(error) or error <= config.tolerance:
        return Decision.ACCEPT
    if attempt < config.max_attempts:
        return Decision.REPEAT
    return Decision.ACCEPT_FLAGGED if config.exhausted_policy is ExhaustedPolicy.ACCEPT else Decision.ABORT
