"""Benchmark: compensation of the actuator's lag on the paper's simulation case (not a test).

    .venv/bin/python bench/compensation.py [--corners] [--realtime] [--json PATH]

1. **The runs side by side** (offline, no ROS: the graph gives the same to 1e-9, tests/e2e/test_multiprocess.py),
   the whole 37-s record: the conventional RTHT (uncompensated, with polynomial extrapolation, with ATS), the
   paper's restart loading, rlt-window (no compensation), the
   inverse of the exact model on rlt-window's restarts, and rlt-best (rlt-window + ilc + identification, the model
   starting 20 % off). Each run's force and displacement NRMSE against the ideal-actuator reference (the report's),
   its tracking NRMS against its desired path, its test time, its replays and the compensator's time per load.
2. **Robustness** (``--corners``): the compensator's initial wn and zeta off by +/-20 % (the four corners), each
   with inverse alone, inverse + identification, ilc alone and ilc + identification, on rlt-window's restarts.
3. **Real time** (``--realtime``): ``rlt run paper-experiment --method rlt-best`` at 1 kHz (6 s of record, about
   17 min): underruns, loop lateness, the compensator's time per load, the force NRMSE.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def _nrmse(a: np.ndarray, b: np.ndarray) -> float:
    """The report's NRMSE (percent): ``100 rms(a - b) / rms(b)``."""
    return float(100.0 * np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b ** 2)))


def offline(run: str, settings: dict[str, Any] | None = None, label: str = '') -> dict[str, Any]:
    from rlt_bringup.case import load_case
    from rlt_bringup.offline import run_offline
    from rlt_bringup.results import references
    case = load_case('paper-simulation')
    rc = case.run_config(run, settings={'restart_node': settings} if settings else None)
    ref = references({run: rc})[run]
    t = time.perf_counter()
    h = run_offline(rc)
    wall = time.perf_counter() - t
    comp = h.info.get('compensation') or {}
    n = int(np.count_nonzero(np.isfinite(h.force[1:])))
    row = {'run': label or run, 'aborted': h.info['aborted'], 'reason': h.info['reason'],
           'force_nrmse_pct': _nrmse(np.asarray(h.force[1:n + 1]), np.asarray(ref.force[1:n + 1])),
           'displacement_nrmse_pct': _nrmse(np.asarray(h.target[1:n + 1]), np.asarray(ref.target[1:n + 1])),
           'tracking_nrms_pct': comp.get('tracking_nrms_pct', float('nan')),
           'test_time_h': h.info['test_duration_s'] / 3600, 'replays': comp.get('replays_total', 0),
           'repeats': h.info['repeats'], 'fallback': comp.get('fallback', ''),
           'compensator_ms_mean': 1e3 * comp.get('compensator_time_mean_s', float('nan')),
           'compensator_ms_max': 1e3 * comp.get('compensator_time_max_s', float('nan')),
           'identified': comp.get('identified_model'), 'wall_s': wall}
    return row


HEAD = (f'{"run":<34} {"force NRMSE %":>13} {"displ. NRMSE %":>14} {"tracking %":>11} {"test time h":>11} '
        f'{"replays":>7} {"comp. ms mean/max":>18}')


def line(r: dict[str, Any]) -> str:
    return (f'{r["run"]:<34} {r["force_nrmse_pct"]:>13.4g} {r["displacement_nrmse_pct"]:>14.3g} '
            f'{r["tracking_nrms_pct"]:>11.3g} {r["test_time_h"]:>11.3f} {r["replays"]:>7d} '
            f'{r["compensator_ms_mean"]:>8.2f}/{r["compensator_ms_max"]:<9.1f}'
            + ('  ABORTED: ' + r['reason'] if r['aborted'] else '') + (f'  ({r["fallback"]})' if r['fallback'] else ''))


def side_by_side() -> list[dict[str, Any]]:
    print(HEAD, flush=True)
    rows = []
    for run, settings, label in (
            ('rtht', None, 'rtht (conventional, none)'),
            ('rtht', {'compensation': 'polynomial'}, 'rtht + polynomial extrapolation'),
            ('rtht', {'compensation': 'ats'}, 'rtht + ATS'),
            ('rlt', None, 'rlt (the paper, none)'),
            ('rlt-window', None, 'rlt-window (none)'),
            ('rlt-window', {'compensation': 'inverse'}, 'rlt-window + inverse (exact model)'),
            ('rlt-best', None, 'rlt-best (ilc + identification)')):
        rows.append(offline(run, settings, label))
        print(line(rows[-1]), flush=True)
    none, best, ats = rows[4], rows[-1], rows[2]
    print('rlt-best against rlt-window without compensation: force NRMSE / '
          f'{none["force_nrmse_pct"] / best["force_nrmse_pct"]:.0f}, '
          f'tracking / {none["tracking_nrms_pct"] / best["tracking_nrms_pct"]:.0f}, test time x '
          f'{best["test_time_h"] / none["test_time_h"]:.4f}; against the conventional RTHT with ATS: force NRMSE / '
          f'{ats["force_nrmse_pct"] / best["force_nrmse_pct"]:.1f} (ATS against none: / '
          f'{rows[0]["force_nrmse_pct"] / ats["force_nrmse_pct"]:.2f})')
    fit = best['identified']
    if fit:
        print(f'rlt-best identified at step {fit["step"]}: wn {fit["natural_frequency_rad_s"]:.6g} +/- '
              f'{fit["natural_frequency_std"]:.2g} rad/s, zeta {fit["damping_ratio"]:.6g} +/- '
              f'{fit["damping_ratio_std"]:.2g}, delay {fit["delay_s"]:.3g} +/- {fit["delay_std_s"]:.2g} s '
              '(true: 100 rad/s, 0.8, 0 s)')
    return rows


def corners() -> list[dict[str, Any]]:
    print('\nrobustness: the initial model off by +/-20 % (rlt-window\'s restarts)', flush=True)
    print(HEAD, flush=True)
    rows = []
    for wn, z in ((120.0, 0.96), (80.0, 0.64), (120.0, 0.64), (80.0, 0.96)):
        for mode, every in (('inverse', 0), ('inverse', 10), ('ilc', 0), ('ilc', 10)):
            s = {'compensation': mode, 'compensator_natural_frequency': wn, 'compensator_damping_ratio': z,
                 'identify_every': every}
            label = f'wn {wn:g} zeta {z:g} {mode}' + (' + id' if every else '')
            rows.append(offline('rlt-window', s, label))
            print(line(rows[-1]), flush=True)
    return rows


def realtime(out: Path) -> dict[str, Any]:
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', '91'))
    t = time.monotonic()
    r = subprocess.run([str(REPO / '.venv/bin/rlt'), 'run', 'paper-experiment', '--method', 'rlt-best', '--out',
                        str(out)], capture_output=True, text=True, env=env, timeout=3600)
    wall = time.monotonic() - t
    print(r.stdout[-3000:])
    if r.returncode != 0:
        print(r.stderr[-3000:], file=sys.stderr)
        raise SystemExit(f'rlt run exited {r.returncode}')
    m = json.loads((out / 'report' / 'metrics.json').read_text())
    run = m['runs']['rlt-best']
    rt, comp = run['realtime'] or {}, run['compensation'] or {}
    force = m['comparisons']['rlt-best_vs_reference']['force']['nrmse_pct']
    row = {'wall_s': wall, 'underruns': rt.get('playback', {}).get('underruns'),
           'stream_lateness_p99_s': rt.get('stream', {}).get('lateness_p99_s'),
           'playback_lateness_p99_s': rt.get('playback', {}).get('lateness_p99_s'),
           'compensator_time_mean_s': comp.get('compensator_time_mean_s'),
           'compensator_time_max_s': comp.get('compensator_time_max_s'), 'force_nrmse_pct': force,
           'tracking_nrms_pct': comp.get('tracking_nrms_pct'),
           'test_time_s': run['timing']['test_duration_s'], 'replays': comp.get('replays')}
    print('real time, paper-experiment rlt-best: ' + ', '.join(f'{k} {v}' for k, v in row.items()))
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--corners', action='store_true', help='the +/-20 %% robustness table')
    ap.add_argument('--realtime', action='store_true', help='paper-experiment rlt-best in real time (~17 min)')
    ap.add_argument('--json', type=Path, help='write the rows here')
    a = ap.parse_args()
    out: dict[str, Any] = {'side_by_side': side_by_side()}
    if a.corners:
        out['corners'] = corners()
    if a.realtime:
        with tempfile.TemporaryDirectory(prefix='rlt-bench-comp-') as d:
            out['realtime'] = realtime(Path(d) / 'out')
    if a.json:
        a.json.write_text(json.dumps(out, indent=1, default=str))


if __name__ == '__main__':
    main()
