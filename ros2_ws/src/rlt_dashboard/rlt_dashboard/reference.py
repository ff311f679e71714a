"""The pure-numerical reference the force history is drawn against, from the run's recorded configuration."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from rlt_dashboard.series import FloatArray


def reference_for(cfg: Mapping[str, Any]) -> tuple[FloatArray, FloatArray] | None:
    """``(d, R)`` of the reference, steps 0..N (m, N), or ``None`` where the case has none here (a specimen
    the reference does not model) or the configuration lacks an input of it."""
    from rlt_analysis.reference import reference_from_config, specimen_without_reference
    from rlt_common.errors import RltError
    params = cfg.get('parameters')
    act = params.get('actuator_node', {}) if isinstance(params, dict) else {}
    if not isinstance(act, dict) or specimen_without_reference(act):
        return None
    try:
        ref = reference_from_config(cfg)
    except RltError:
        return None
    return np.asarray(ref.target, dtype=float), np.asarray(ref.force, dtype=float)
