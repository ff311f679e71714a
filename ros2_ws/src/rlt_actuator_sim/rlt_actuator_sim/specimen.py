"""Experimental substructure models: the viscous damper ``R = c sgn(v) |v|^alpha`` (Eq. 2 of the paper)."""

from __future__ import annotations

import math

import numpy as np

from rlt_common.errors import ConfigError


class ViscousDamper:
    """Nonlinear viscous damper.

    Args:
        coefficient: c (N (s/m)^alpha), >= 0.
        exponent: alpha (-), > 0 (0.5 in the paper; 1 is a linear dashpot).
    """

    #: The force depends on the current velocity only: a hold needs only its last sample.
    memory = False

    def __init__(self, coefficient: float, exponent: float) -> None:
        if not (coefficient >= 0 and math.isfinite(coefficient)):
            raise ConfigError('specimen', 'damper_coefficient', f'must be >= 0, got {coefficient!r}')
        if not (exponent > 0 and math.isfinite(exponent)):
            raise ConfigError('specimen', 'damper_exponent', f'must be > 0, got {exponent!r}')
        self.coefficient = coefficient
        self.exponent = exponent

    def force(self, velocity: np.ndarray) -> np.ndarray:
        """Restoring force (N) for velocity (m/s); any shape, elementwise."""
        v = np.asarray(velocity, dtype=float)
        return self.coefficient * np.sign(v) * np.abs(v) ** self.exponent

    def force_scalar(self, velocity: float) -> float:
        """Restoring force (N) for one velocity (m/s)."""
        return math.copysign(self.coefficient * abs(velocity) ** self.exponent, velocity) if velocity else 0.0
