"""The pure-numerical reference of a case: the frame with the damper model inside the numerical model,
no actuator (see :func:`rlt_numerical.structure.pure_numerical_reference`)."""

from __future__ import annotations

import numpy as np

from rlt_actuator_sim.specimen import ViscousDamper
from rlt_numerical.structure import SdofFrame, VelocityMethod, pure_numerical_reference


def reference_histories(frame: SdofFrame, dt: float, ground_acceleration: np.ndarray, damper: ViscousDamper,
                        velocity: VelocityMethod = 'implicit') -> tuple[np.ndarray, np.ndarray]:
    """d_0..d_N (m) and R_0..R_N (N) of the reference, each shape ``(N + 1,)``."""
    return pure_numerical_reference(frame, dt, ground_acceleration, damper.force_scalar, velocity)
