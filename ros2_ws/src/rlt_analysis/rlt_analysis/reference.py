"""The pure-numerical reference of a case: the numerical model with the damper model inside it, no actuator
(see :func:`rlt_numerical.substructure.reference_response`)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rlt_actuator_sim.specimen import ViscousDamper
from rlt_common.params import defaults
from rlt_numerical.params import PARAMETERS as NUMERICAL_PARAMETERS
from rlt_numerical.params import NumericalParams
from rlt_numerical.structure import VelocityMethod
from rlt_numerical.substructure import reference_response


def reference_histories(numerical: Mapping[str, Any], ground_acceleration: np.ndarray, damper: ViscousDamper,
                        velocity: VelocityMethod = 'implicit', base_dir: Path | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """d_0..d_N (m) and R_0..R_N (N) of the reference, each shape ``(N + 1,)``.

    Args:
        numerical: numerical_node parameters; missing ones (a bag recorded before they existed) take their
            defaults.
    """
    p = NumericalParams.from_values({**defaults(NUMERICAL_PARAMETERS), **numerical})
    return reference_response(p, ground_acceleration, damper.force_scalar, velocity, base_dir)
