"""What the live dashboard costs (issue 19), side by side in one run.

    source scripts/env.sh && python bench/dashboard.py [--repeat N] [--skip-graph] [--skip-page]

1. The graph, with and without the dashboard, alternately (ABAB...): a real-time run of the paper's experiment
   (10 steps, a restart every 2 s: 20 s of test) and an accelerated run of the paper's simulation (rlt-window,
   2 s of record). "With" is ``rlt run --dashboard 0`` and a headless Chromium showing the page for the whole
   run (on this host: the worst case; in a lab the browser is on another machine). Reported: the wall time of
   the graph, the 1-kHz playback loop's lateness p99 and deadline misses, and the restart node's stream lateness
   p99, from each run's report.
2. The core and the page for a 39-h test's worth of data (the paper's simulation case in real time: 3700
   accepted forces and a 37-s last cycle at 1 kHz): CPU per stream block, the snapshot's build time and size,
   and the browser's time to draw one update.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace as NS

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'tests' / 'e2e'))
RLT = REPO / '.venv' / 'bin' / 'rlt'
CASES = {
    'realtime': ['paper-experiment', '--method', 'rlt-1', '--duration', '0.1',
                 '--set', 'restart_node.cycle_period=2.0'],
    'accelerated': ['paper-simulation', '--method', 'rlt-window', '--duration', '2'],
}


#: What runs beside the graph: nothing; the dashboard alone; the dashboard and a page open in Chromium on this host,
#: at the normal priority or in the idle scheduling class (chrt --idle 0, as docs/dashboard.md advises).
MODES = ('without', 'dashboard', 'dashboard+page', 'dashboard+idle page')


def one_run(kind: str, mode: str, work: Path) -> dict[str, float]:
    """One run; its wall time and the loops' timing from its report."""
    from browser import chromium, url_from

    from rlt_cli import run_env
    dashboard = mode != 'without'
    out = work / f'{kind}-{mode}-{time.monotonic_ns()}'
    cmd = [str(RLT), 'run', *CASES[kind], '--out', str(out), '--quiet'] + (['--dashboard', '0'] if dashboard else [])
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=run_env())
    driver = None
    try:
        if 'page' in mode:
            method = CASES[kind][2]
            url = url_from(out / 'params' / f'{method}.dashboard_url', 120, lambda: proc.poll() is None)
            driver = chromium(work / f'profile-{time.monotonic_ns()}', idle='idle' in mode)
            driver.get(url)
        _, err = proc.communicate(timeout=900)
    finally:
        if driver is not None:
            driver.quit()
    total = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f'{" ".join(cmd)} failed ({proc.returncode}): {err[-2000:]}')
    wall = math.nan
    for line in err.splitlines():
        if ' steps in ' in line and line.endswith(' s wall'):
            wall = float(line.split(' steps in ')[1].split()[0])
    rep = json.loads((out / 'report' / 'metrics.json').read_text())['runs'][CASES[kind][2]]
    rt = rep.get('realtime') or {}
    play, stream = rt.get('playback') or {}, rt.get('stream') or {}
    return {'wall_s': wall, 'command_s': total, 'play_p99_ms': 1e3 * play.get('lateness_p99_s', math.nan),
            'play_misses': play.get('deadline_misses', math.nan),
            'stream_p99_ms': 1e3 * stream.get('lateness_p99_s', math.nan)}


def graph_cost(repeat: int, kinds: list[str]) -> None:
    with tempfile.TemporaryDirectory(prefix='rlt-bench-dash-') as tmp:
        work = Path(tmp)
        for kind in kinds:
            got: dict[str, list[dict[str, float]]] = {m: [] for m in MODES}
            for _ in range(repeat):
                for mode in MODES:
                    got[mode].append(one_run(kind, mode, work))
            print(f'\n{kind}: {" ".join(CASES[kind])} ({repeat} runs each, in turn); median [min-max], '
                  'and the ratio of medians to without', flush=True)
            print(f'{"":16s}' + ''.join(f'{m:>30s}' for m in MODES))
            for key in got[MODES[0]][0]:
                base = statistics.median([r[key] for r in got[MODES[0]]])
                cells = []
                for m in MODES:
                    v = [r[key] for r in got[m]]
                    med = statistics.median(v)
                    ratio = med / base if base and math.isfinite(base) and math.isfinite(med) else math.nan
                    cells.append(f'{_spread(v)} x{ratio:.2f}' if math.isfinite(ratio) else _spread(v))
                print(f'{key:16s}' + ''.join(f'{c:>30s}' for c in cells))


def _spread(v: list[float]) -> str:
    if not v or not all(math.isfinite(x) for x in v):
        return '-'
    return f'{statistics.median(v):.2f} [{min(v):.2f}-{max(v):.2f}]'


def _synthetic_39h() -> tuple[object, float]:
    from rlt_dashboard.state import DashboardState
    s = DashboardState(session=1)
    cfg = {'run': 'rlt', 'method': 'rlt', 'clock': 'realtime', 'ground_motion': {'steps': 3700},
           'parameters': {'restart_node': {'sample_period': 1e-3, 'dt': 0.01, 'repeat_tolerance': 0.02},
                          'actuator_node': {'stroke_limit': 0.25, 'force_limit': 5e4}}}
    s.run_config(json.dumps(cfg))
    s.status(NS(session=1, source='restart_node', state=2, total_steps=3700, message='', method='rlt'), 0.0)
    rng = np.random.default_rng(1)
    for i in range(1, 3701):
        s.target(NS(session=1, step=i, displacement=1e-3 * np.sin(i / 50)), i)
        s.force(NS(session=1, step=i, force=800 * np.sin(i / 50) + rng.normal(), displacement=0.0, command=0.0,
                   attempts=1, repeatability_error=abs(rng.normal(0, 0.005)), flagged=False, repeats=0,
                   tracking_rms=1e-4, desired_rms=1e-3), i)
    x = 1e-3 * np.sin(np.arange(37_000) / 500)
    t0 = time.process_time()
    n = 0
    for first in range(0, 37_000, 10):
        common = dict(session=1, cycle=3700, attempt=1, phase=0, sample_index=first, cycle_sample=first,
                      sample_count=10, held=False, aborted=False)
        s.setpoints(NS(command=x[first:first + 10], **common), 0.0)
        s.measurements(NS(displacement=x[first:first + 10], velocity=np.zeros(10), force=1e4 * x[first:first + 10],
                          **common), 0.0)
        n += 2
    return s, (time.process_time() - t0) / n


def page_cost() -> None:
    import asyncio
    import threading

    from browser import chromium, wait_for

    from rlt_dashboard.dashboard_node import web_dir
    from rlt_dashboard.web import dumps, make_app, serve
    state, per_block = _synthetic_39h()
    t0 = time.perf_counter()
    snap = state.snapshot(0.0)
    build = time.perf_counter() - t0
    size = len(dumps(snap))
    t0 = time.perf_counter()
    state.snapshot(0.0)
    same = time.perf_counter() - t0
    common = dict(session=1, cycle=3700, attempt=1, phase=0, sample_index=37_000, cycle_sample=37_000, sample_count=10,
                  held=False, aborted=False)
    state.measurements(NS(displacement=np.zeros(10), velocity=np.zeros(10), force=np.zeros(10), **common), 0.0)
    t0 = time.perf_counter()
    state.snapshot(0.0)
    cycle_only = time.perf_counter() - t0
    print('\n39-h test worth (3700 forces, 37-s last cycle at 1 kHz):')
    print(f'  core: {1e6 * per_block:.1f} us CPU per 10-sample block; at 100 blocks/s per stream '
          f'{100 * 2 * 100 * per_block:.2f} % of one core')
    print(f'  snapshot: built in {1e3 * build:.1f} ms, {size / 1e3:.0f} kB of JSON sent in full (then only what '
          f'changed), {snap["series"]["history"]["shown"]} of 3700 steps and {len(snap["series"]["cycle"]["t"])} of '
          '37000 cycle samples shown')
    print(f'  snapshot again: {1e3 * same:.1f} ms with nothing new, {1e3 * cycle_only:.1f} ms after one more block '
          '(the cycle rebuilt, the history kept)')

    class Src:
        def snapshot(self):
            return state.snapshot(0.0)
    port: list[int] = []
    stop = threading.Event()
    app = make_app(Src(), web_dir(), 'bench-token-0123', None, 0.25)
    th = threading.Thread(target=lambda: asyncio.run(serve(app, '127.0.0.1', 0, port.append, stop.is_set)),
                          daemon=True)
    th.start()
    wait_for('the server', lambda: port, 20)
    with tempfile.TemporaryDirectory(prefix='rlt-bench-page-') as tmp:
        d = chromium(Path(tmp) / 'profile')
        try:
            d.get(f'http://127.0.0.1:{port[0]}/')
            wait_for('20 updates', lambda: (d.execute_script('return window.rltDash.messages') or 0) >= 20, 60)
            first = d.execute_script('return window.rltDash.renderMsMax')
            d.execute_script('window.rltDash.renderMsMax = 0')
            wait_for('20 more', lambda: d.execute_script('return window.rltDash.messages') >= 40, 60)
            later = d.execute_script('return window.rltDash.renderMsMax')
        finally:
            d.quit()
            stop.set()
    print(f'  page: one update drawn in at most {first:.1f} ms with every plot (the first 20), {later:.1f} ms with '
          'unchanged plots (the next 20), at 4 updates/s')


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--repeat', type=int, default=2)
    ap.add_argument('--skip-graph', action='store_true')
    ap.add_argument('--skip-page', action='store_true')
    ap.add_argument('--kind', choices=list(CASES), action='append', help='only this case (repeatable)')
    a = ap.parse_args()
    if not a.skip_page:
        page_cost()
    if not a.skip_graph:
        graph_cost(a.repeat, a.kind or list(CASES))


if __name__ == '__main__':
    main()
