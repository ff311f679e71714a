"""Benchmark: restart windows on the paper's simulation case (not a test).

    .venv/bin/python bench/restart_window.py [--windows 0.05,0.1,0.2,0.5,1.0] [--graph] [--figure PATH]

1. **Convergence study** (no ROS): for each window W (0.5-s run-up, smooth 0.5-s reset, 0.2-s settle, no
   fixed period, checks every 100th windowed cycle) the lab-time plan (``rlt plan``'s) and an offline run of the
   whole record with the same cores; its forces and displacements against the full restart's (the paper's
   ``rlt`` run, offline too: the graph gives the same to 1e-9), as the report's NRMSE (percent of the full
   restart's RMS), and the window checks that failed. ``--figure`` draws W against force error and test time.
2. **Side by side through the graph** (``--graph``): ``rlt run paper-simulation --method rlt`` and ``--method
   rlt-window`` one after the other into one folder: the graph's wall time (release to the end of the stream)
   and the bags' sizes, with their ratios; the two runs' forces compared from their histories.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def _nrmse(a: np.ndarray, b: np.ndarray) -> float:
    """The report's NRMSE (percent): ``100 rms(a - b) / rms(b)``."""
    return float(100.0 * np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b ** 2)))


def study(windows: list[float]) -> list[dict[str, float]]:
    from rlt_bringup.case import load_case
    from rlt_bringup.offline import run_offline
    from rlt_bringup.plan import plan_run
    case = load_case('paper-simulation')
    t = time.perf_counter()
    full = run_offline(case.run_config('rlt'))
    print(f'full restart (rlt, offline): {time.perf_counter() - t:.1f} s wall, test time '
          f'{full.info["test_duration_s"] / 3600:.2f} h', flush=True)
    f0, d0 = np.asarray(full.force[1:]), np.asarray(full.target[1:])
    rows = []
    print(f'{"W s":>6} {"test time h":>12} {"loads h":>8} {"run-ups h":>10} {"checks":>7} {"failed":>7} '
          f'{"force NRMSE %":>14} {"displ. NRMSE %":>15} {"wall s":>7}')
    for w in windows:
        rc = case.run_config('rlt-window', settings={'restart_node': {'restart_window': w}})
        plan = plan_run(rc)
        t = time.perf_counter()
        h = run_offline(rc)
        wall = time.perf_counter() - t
        info = h.info['window']
        f, d = np.asarray(h.force[1:]), np.asarray(h.target[1:])
        row = {'window_s': w, 'test_time_h': h.info['test_duration_s'] / 3600, 'planned_h': plan.test_time_s / 3600,
               'loads_h': plan.load_s / 3600, 'runups_h': plan.runup_s / 3600, 'checks': info['checks'],
               'checks_failed': info['checks_failed'], 'force_nrmse_pct': _nrmse(f, f0),
               'displacement_nrmse_pct': _nrmse(d, d0), 'final_window_s': info['final_window_s'], 'wall_s': wall,
               'aborted': h.info['aborted']}
        rows.append(row)
        print(f'{w:>6g} {row["test_time_h"]:>12.3f} {row["loads_h"]:>8.3f} {row["runups_h"]:>10.3f} '
              f'{row["checks"]:>7d} {row["checks_failed"]:>7d} {row["force_nrmse_pct"]:>14.3g} '
              f'{row["displacement_nrmse_pct"]:>15.3g} {wall:>7.1f}' + ('  ABORTED' if row['aborted'] else ''),
              flush=True)
    return rows


def figure(rows: list[dict[str, float]], path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    w = [r['window_s'] for r in rows]
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.loglog(w, [max(r['force_nrmse_pct'], 1e-14) for r in rows], 'o-', label='force NRMSE vs full restart (%)')
    ax.set_xlabel('restart window W (s)')
    ax.set_ylabel('force NRMSE (%)')
    ax2 = ax.twinx()
    ax2.semilogx(w, [r['test_time_h'] for r in rows], 's--', color='tab:red', label='test time (h)')
    ax2.set_ylabel('test time (h)')
    ax.set_title('paper-simulation: restart window (0.5-s run-up, smooth 0.5-s reset)')
    fig.legend(loc='upper center', bbox_to_anchor=(0.5, 0.88), fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f'figure: {path}')


def graph() -> None:
    out = Path(tempfile.mkdtemp(prefix='rlt-window-bench-'))
    try:
        walls = {}
        for run in ('rlt', 'rlt-window'):
            r = subprocess.run([str(REPO / '.venv' / 'bin' / 'rlt'), 'run', 'paper-simulation', '--method', run,
                                '--out', str(out), '--quiet'], capture_output=True, text=True)
            if r.returncode:
                sys.exit(f'restart_window: rlt run --method {run} failed: {r.stderr.strip().splitlines()[-1:]}')
            walls[run] = json.loads((out / 'metrics.json').read_text())['runs'][run]['run_wall_time_s']
        size = {run: sum(f.stat().st_size for f in (out / 'bags' / run).rglob('*') if f.is_file())
                for run in walls}
        h = {run: np.genfromtxt(out / 'histories' / f'{run}.csv', delimiter=',', names=True) for run in walls}
        print(f'graph wall: rlt {walls["rlt"]:.1f} s, rlt-window {walls["rlt-window"]:.1f} s, ratio '
              f'{walls["rlt"] / walls["rlt-window"]:.2f}')
        print(f'bag: rlt {size["rlt"] / 1e6:.0f} MB, rlt-window {size["rlt-window"] / 1e6:.0f} MB, ratio '
              f'{size["rlt"] / size["rlt-window"]:.1f}')
        for col in ('force', 'target'):
            print(f'{col}: rlt-window vs rlt NRMSE {_nrmse(h["rlt-window"][col], h["rlt"][col]):.3g} %')
    finally:
        shutil.rmtree(out, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--windows', default='0.05,0.1,0.2,0.5,1.0')
    ap.add_argument('--graph', action='store_true')
    ap.add_argument('--figure', type=Path, default=None)
    args = ap.parse_args()
    rows = study([float(x) for x in args.windows.split(',') if x])
    if args.figure:
        figure(rows, args.figure)
    if args.graph:
        graph()


if __name__ == '__main__':
    main()
