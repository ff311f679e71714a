"""The pure-numerical reference of a case: the numerical model with the damper model inside it, no actuator
(see :func:`rlt_numerical.substructure.reference_response`).

It is computed once per case and kept as a :class:`~rlt_analysis.history.StepHistory` whose
``info['key']`` (:func:`reference_key`) names what it depends on, so a report handed it (``rlt run``) uses
it for every run with the same key and recomputes it only for a bag whose recorded configuration differs
(``rlt report`` of bags alone).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rlt_actuator_sim.specimen import ViscousDamper
from rlt_analysis.history import StepHistory
from rlt_common.errors import BagError
from rlt_common.params import defaults
from rlt_numerical.params import PARAMETERS as NUMERICAL_PARAMETERS
from rlt_numerical.params import NumericalParams
from rlt_numerical.structure import VelocityMethod
from rlt_numerical.substructure import reference_response

#: numerical_node parameters the reference does not depend on: the test's clock and plumbing, and the
#: ground motion's file parameters (the processed excitation itself enters the key instead).
NOT_IN_REFERENCE = frozenset({
    'clock', 'compute_delay', 'delay_includes_compute', 'wait_for_start', 'exit_on_finish', 'heartbeat_period',
    'heartbeat_timeout', 'step_timeout', 'peer_timeout', 'session', 'recorded', 'ground_motion_file',
    'ground_motion_units', 'target_pga', 'duration', 'key_file'})


def _numerical(numerical: Mapping[str, Any]) -> dict[str, Any]:
    """The parameters with their defaults filled (a bag recorded before a parameter existed lacks it)."""
    return {**defaults(NUMERICAL_PARAMETERS), **numerical}


def reference_key(numerical: Mapping[str, Any], damper_coefficient: float, damper_exponent: float,
                  velocity: str, ground_acceleration: np.ndarray) -> str:
    """SHA-256 (hex) of everything the reference depends on: the model's parameters, the damper
    ``R = c sgn(v)|v|^alpha`` (c in N (s/m)^alpha), the reference's velocity rule and the processed excitation
    (m/s^2, one sample per step). Equal keys give bitwise equal references."""
    model = {k: v for k, v in sorted(_numerical(numerical).items()) if k not in NOT_IN_REFERENCE}
    head = json.dumps([model, float(damper_coefficient), float(damper_exponent), str(velocity)], sort_keys=True,
                      default=str)
    h = hashlib.sha256(head.encode())
    h.update(np.ascontiguousarray(ground_acceleration, dtype=float).tobytes())
    return h.hexdigest()


def reference_histories(numerical: Mapping[str, Any], ground_acceleration: np.ndarray, damper: ViscousDamper,
                        velocity: VelocityMethod = 'implicit', base_dir: Path | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """d_0..d_N (m) and R_0..R_N (N) of the reference, each shape ``(N + 1,)``.

    Args:
        numerical: numerical_node parameters; missing ones (a bag recorded before they existed) take their
            defaults.
    """
    p = NumericalParams.from_values(_numerical(numerical))
    return reference_response(p, ground_acceleration, damper.force_scalar, velocity, base_dir)


def reference_history(numerical: Mapping[str, Any], ground_acceleration: np.ndarray, damper_coefficient: float,
                      damper_exponent: float, velocity: VelocityMethod = 'implicit',
                      base_dir: Path | None = None) -> StepHistory:
    """The reference as a history labelled ``reference``: targets d_i (m) and forces R_i (N), with
    ``info`` ``{'velocity': ..., 'key': reference_key(...)}``."""
    d, r = reference_histories(numerical, ground_acceleration, ViscousDamper(damper_coefficient, damper_exponent),
                               velocity, base_dir)
    ref = StepHistory.empty('reference', len(d) - 1, float(_numerical(numerical)['dt']))
    ref.target[:] = d
    ref.force[:] = r
    ref.info = {'velocity': velocity, 'key': reference_key(numerical, damper_coefficient, damper_exponent, velocity,
                                                           ground_acceleration)}
    return ref


def _recorded(cfg: Mapping[str, Any]) -> tuple[dict[str, Any], float, float, VelocityMethod, np.ndarray]:
    """What a recorded run configuration holds of the reference's inputs.

    Raises:
        BagError: If the configuration lacks one of them.
    """
    try:
        n, a = cfg['parameters']['numerical_node'], cfg['parameters']['actuator_node']
        ag = np.asarray(cfg['ground_motion']['acceleration_m_s2'], dtype=float)
        return dict(n), float(a['damper_coefficient']), float(a['damper_exponent']), \
            cfg.get('reference_velocity', 'implicit'), ag
    except (KeyError, TypeError) as exc:
        raise BagError('rlt.run_config', f'incomplete run configuration (missing {exc})') from exc


def specimen_without_reference(actuator: Mapping[str, Any]) -> str:
    """The specimen of an actuator configuration when it has no pure-numerical reference here (the reference
    models the case's viscous damper only), else ``''``."""
    kind = str(actuator.get('specimen', 'viscous'))
    return '' if kind == 'viscous' else kind


def config_reference_key(cfg: Mapping[str, Any]) -> str:
    """:func:`reference_key` of a recorded run configuration (``rlt.run_config``).

    Raises:
        BagError: If the configuration lacks an input of the reference.
    """
    n, c, alpha, velocity, ag = _recorded(cfg)
    return reference_key(n, c, alpha, velocity, ag)


def reference_from_config(cfg: Mapping[str, Any]) -> StepHistory:
    """The reference recomputed from a recorded run configuration (no case file, no ground-motion file).

    Raises:
        BagError: If the configuration lacks an input of the reference.
    """
    n, c, alpha, velocity, ag = _recorded(cfg)
    try:
        return reference_history(n, ag, c, alpha, velocity)
    except (KeyError, TypeError) as exc:
        raise BagError('rlt.run_config', f'incomplete run configuration (missing {exc})') from exc
