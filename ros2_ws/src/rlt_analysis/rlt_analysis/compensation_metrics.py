"""The compensation metrics of a run (``metrics.json``'s ``runs.*.compensation``), from the per-step compensation
fields of ``rlt/restoring_force`` (or the offline runner's same fields): pure Python, no rclpy."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

DEFINITIONS = {
    'compensation.compensator': "the restart node's compensation parameter as the first step's load was commanded "
                                '(none, inverse, ilc); final_compensator: the last step\'s (an ilc that diverged '
                                'falls back to inverse at fallback_step)',
    'compensation.tracking_nrms_pct': '100 sqrt(sum (x - p)^2 / sum (p - d_0)^2) over the history part of the loads '
                                      'that gave the accepted forces, x the measured displacement and p the desired '
                                      'path (the smooth path the compensator inverts; without compensation the '
                                      'command itself)',
    'compensation.replays': 'loads played again with the same commands because the compensator had changed them '
                            'over the judged history (the judgment compares forces under one motion)',
    'compensation.identified_model': 'the latest identification of the loading system (wn rad/s, zeta, delay s, '
                                     'each with its standard deviation from the least-squares covariance) and the '
                                     'step whose load gave it; confident: the compensator uses it',
    'compensation.compensator_time_*_s': "wall time of the compensator per accepted load (its commands, learning and "
                                         'identification), mean and largest',
}


def compensation_metrics(per_step: Mapping[int, Mapping[str, Any]], completed_steps: int) -> dict[str, Any] | None:
    """The run's compensation summary; ``None`` when the record has no compensation fields (an older bag, or the
    conventional RTHT's, whose ramps are not compensated).

    Args:
        per_step: Step -> the fields (``rlt_analysis.record.COMPENSATION_FIELDS``).
        completed_steps: Steps 1 .. n counted.
    """
    rows = [(i, per_step[i]) for i in sorted(per_step) if 1 <= i <= completed_steps]
    if not rows:
        return None
    modes = [str(r['compensation']) for _, r in rows]
    err_sq = sum(float(r['tracking_rms']) ** 2 * int(r['tracking_samples']) for _, r in rows
                 if math.isfinite(float(r['tracking_rms'])))
    des_sq = sum(float(r['desired_rms']) ** 2 * int(r['tracking_samples']) for _, r in rows
                 if math.isfinite(float(r['desired_rms'])))
    fallback = next((i for (i, r), m0 in zip(rows[1:], modes) if str(r['compensation']) != m0), 0)
    last = rows[-1][1]
    fit = None
    if int(last['fit_step']):
        fit = {'step': int(last['fit_step']), 'natural_frequency_rad_s': float(last['fit_natural_frequency']),
               'natural_frequency_std': float(last['fit_natural_frequency_std']),
               'damping_ratio': float(last['fit_damping_ratio']),
               'damping_ratio_std': float(last['fit_damping_ratio_std']),
               'delay_s': float(last['fit_delay']), 'delay_std_s': float(last['fit_delay_std']),
               'confident': bool(last['fit_confident'])}
    times = [float(r['compensator_time']) for _, r in rows]
    model = {'natural_frequency_rad_s': float(last['model_natural_frequency']),
             'damping_ratio': float(last['model_damping_ratio']), 'delay_s': float(last['model_delay'])}
    return {'compensator': modes[0], 'final_compensator': modes[-1], 'fallback_step': fallback,
            'tracking_nrms_pct': 100.0 * math.sqrt(err_sq / des_sq) if des_sq > 0 else math.nan,
            'replays': int(sum(int(r['replays']) for _, r in rows)),
            'model_in_use': model if modes[-1] != 'none' else None, 'identified_model': fit,
            'compensator_time_mean_s': sum(times) / len(times), 'compensator_time_max_s': max(times)}
