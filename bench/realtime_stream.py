"""Benchmark of the real-time stream against the machine's own floor (not a test).

    .venv/bin/python bench/realtime_stream.py [--seconds 60] [--depths 0.02,0.05,0.1,0.2] [--no-busy]

For the default look-ahead and then for each buffer depth D (stream_lead = D - stream_period, buffer_depth
= D), runs the paper's RTHT-RLT-1 (paper-experiment, 7-s restart period) in real time through the
three-process graph for at least ``--seconds`` of stream, with one core kept busy by a spinning process
(``--no-busy`` to leave it idle). In the same run it measures the floor: ``bench/floor_loop.c`` (compiled
with gcc; a Python loop if there is no compiler) at 1 kHz, and a Python loop at the stream period, both
only sleeping to deadlines. All lateness figures are read the same way (rlt_common.looptiming histograms).

Prints, per run: p99 lateness of the stream thread and of the playback clock next to the floor at the
same period and their ratios (goal <= 1.5), the stream thread's and the restart node's CPU (goal <= 15 %
of a core) and the playback thread's, underruns, the lowest buffer level, and the setpoint-to-measurement latency.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
RLT = REPO / '.venv' / 'bin' / 'rlt'
PY = REPO / '.venv' / 'bin' / 'python'
PERIOD = 7.0          # s, RTHT-RLT-1's restart period
STREAM_PERIOD = 0.01  # s, restart_node.stream_period (default)

PY_FLOOR = r'''
import sys, time, numpy as np
period, duration, out = float(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
n = int(duration / period); lat = np.empty(n + 1); t0 = time.monotonic() + period; c0 = time.process_time()
for k in range(n):
    d = t0 + k * period
    s = d - time.monotonic()
    if s > 0:
        time.sleep(s)
    lat[k] = time.monotonic() - d
lat[n] = time.process_time() - c0
lat.tofile(out)
'''


def floor_figures(path: Path, period: float) -> dict[str, float]:
    from rlt_common.looptiming import LoopStats
    raw = np.fromfile(path, dtype=np.float64)
    lat, cpu = raw[:-1], float(raw[-1])
    st = LoopStats(period)
    for x in lat:
        st.add(float(x))
    return {'p50': st.percentile(50), 'p99': st.percentile(99), 'p999': st.percentile(99.9), 'max': st.max,
            'misses': st.misses, 'ticks': st.ticks, 'cpu_pct': 100.0 * cpu / (len(lat) * period)}


def start_floor(period: float, duration: float, out: Path, c_exe: Path | None) -> subprocess.Popen:
    if c_exe is not None:
        return subprocess.Popen([str(c_exe), str(period), str(duration), str(out)])
    return subprocess.Popen([str(PY), '-c', PY_FLOOR, str(period), str(duration), str(out)])


def run_once(label: str, depth: float | None, seconds: float, busy: bool, c_exe: Path | None,
             work: Path) -> dict[str, object]:
    cycles = int(math.ceil(seconds / PERIOD))
    sets: list[str] = []
    if depth is not None:
        lead = max(0.001, depth - STREAM_PERIOD)
        sets = ['--set', f'restart_node.stream_lead={lead:.6g}', '--set', f'restart_node.hold_lead={lead:.6g}',
                '--set', f'actuator_node.buffer_depth={depth:.6g}', '--set',
                f'actuator_node.start_depth={min(0.5, lead):.6g}']
    out = work / label
    span = cycles * PERIOD + 10.0  # the floors cover the start-up, the stream and the end
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', str(150 + os.getpid() % 50)))
    spinner = subprocess.Popen([str(PY), '-c', 'while True: pass']) if busy else None
    floors = {'1ms': start_floor(0.001, span, work / f'{label}.floor1ms', c_exe),
              'stream': start_floor(STREAM_PERIOD, span, work / f'{label}.floorstream', None)}
    t0 = time.monotonic()
    try:
        r = subprocess.run([str(RLT), 'run', 'paper-experiment', '--method', 'rlt-1', '--duration',
                            f'{cycles * 0.01:.2f}', '--clock', 'realtime', '--quiet', '--out', str(out), *sets],
                           capture_output=True, text=True, env=env)
    finally:
        wall = time.monotonic() - t0
        if spinner is not None:
            spinner.kill()
        for f in floors.values():
            f.wait()
    if r.returncode != 0:
        print(r.stderr, file=sys.stderr)
    m = json.loads((out / 'report' / 'metrics.json').read_text())['runs']['rlt-1']
    rt = m['realtime'] or {}
    return {'label': label, 'depth': depth, 'ok': r.returncode == 0, 'wall_s': wall, 'stream': rt.get('stream', {}),
            'playback': rt.get('playback', {}), 'floor_1ms': floor_figures(work / f'{label}.floor1ms', 0.001),
            'floor_stream': floor_figures(work / f'{label}.floorstream', STREAM_PERIOD), 'ended': m['ended']}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=60.0, help='stream per run (s), at least 60 for figures')
    ap.add_argument('--depths', default='0.02,0.05,0.1,0.2', help='buffer depths to sweep (s), comma-separated')
    ap.add_argument('--no-busy', action='store_true', help='do not keep another core busy')
    ap.add_argument('--keep', type=Path, default=None, help='keep the runs (bags, reports) in this folder')
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix='rlt-bench-rt-'))
    c_exe: Path | None = None
    if shutil.which('gcc'):
        c_exe = work / 'floor_loop'
        subprocess.run(['gcc', '-O2', '-o', str(c_exe), str(REPO / 'bench' / 'floor_loop.c')], check=True)
    floor_kind = 'C (clock_nanosleep)' if c_exe else 'Python (time.sleep)'
    print(f'# {os.cpu_count()} CPUs; floor at 1 ms: {floor_kind}; floor at {STREAM_PERIOD * 1e3:.0f} ms: Python; '
          f'another core busy: {not args.no_busy}; >= {args.seconds:.0f} s of stream per run')
    runs = [run_once('default', None, args.seconds, not args.no_busy, c_exe, work)]
    for d in (float(x) for x in args.depths.split(',') if x.strip()):
        runs.append(run_once(f'depth{d * 1e3:.0f}ms', d, args.seconds, not args.no_busy, c_exe, work))
    ms = 1e3
    print(f'{"run":<12} {"buffer":>7} {"stream p99":>10} {"floor":>7} {"ratio":>6} {"playbk p99":>10} {"floor":>7} '
          f'{"ratio":>6} {"thread":>7} {"process":>8} {"playbk":>7} {"underruns":>9} {"buf min":>8} {"lat p50":>8} '
          f'{"ended":>9}')
    print(f'{"":<12} {"ms":>7} {"ms":>10} {"ms":>7} {"":>6} {"ms":>10} {"ms":>7} {"":>6} {"CPU %":>7} {"CPU %":>8} '
          f'{"CPU %":>7} {"":>9} {"ms":>8} {"ms":>8}')
    for r in runs:
        s, p, f1, fs = r['stream'], r['playback'], r['floor_1ms'], r['floor_stream']
        el = s.get('elapsed_s', math.nan)
        thread = 100.0 * s.get('thread_cpu_s', math.nan) / el if el else math.nan
        proc = 100.0 * s.get('process_cpu_s', math.nan) / el if el else math.nan
        pel = p.get('elapsed_s', math.nan)
        play = 100.0 * p.get('thread_cpu_s', math.nan) / pel if pel else math.nan
        print(f'{r["label"]:<12} {p.get("buffer_capacity_s", math.nan) * ms:7.0f} '
              f'{s.get("lateness_p99_s", math.nan) * ms:10.2f} {fs["p99"] * ms:7.2f} '
              f'{s.get("lateness_p99_s", math.nan) / fs["p99"]:6.2f} '
              f'{p.get("lateness_p99_s", math.nan) * ms:10.2f} {f1["p99"] * ms:7.2f} '
              f'{p.get("lateness_p99_s", math.nan) / f1["p99"]:6.2f} {thread:7.1f} {proc:8.1f} {play:7.1f} '
              f'{p.get("underruns", math.nan):9.0f} {p.get("buffer_level_min_s", math.nan) * ms:8.0f} '
              f'{s.get("latency_p50_s", math.nan) * ms:8.1f} {r["ended"]:>9}')
    print('# floors: p50 / p99 / p99.9 / max (ms), deadline misses, CPU %')
    for r in runs:
        for name in ('floor_1ms', 'floor_stream'):
            f = r[name]
            print(f'#   {r["label"]:<12} {name:<12} {f["p50"] * ms:7.3f} {f["p99"] * ms:8.2f} {f["p999"] * ms:8.2f} '
                  f'{f["max"] * ms:8.1f}  misses {f["misses"]:6d}/{f["ticks"]:<7d} CPU {f["cpu_pct"]:5.1f} %')
    print('# ours: p50 / p99 / p99.9 / max (ms), deadline misses')
    for r in runs:
        for name in ('stream', 'playback'):
            f = r[name]
            print(f'#   {r["label"]:<12} {name:<12} {f.get("lateness_p50_s", math.nan) * ms:7.3f} '
                  f'{f.get("lateness_p99_s", math.nan) * ms:8.2f} {f.get("lateness_p999_s", math.nan) * ms:8.2f} '
                  f'{f.get("lateness_max_s", math.nan) * ms:8.1f}  misses {f.get("deadline_misses", math.nan):6.0f}/'
                  f'{f.get("ticks", math.nan):<7.0f}')
    (work / 'results.json').write_text(json.dumps(runs, indent=1, default=float))
    print(f'# raw results: {work / "results.json"}')
    if args.keep:
        shutil.copytree(work, args.keep, dirs_exist_ok=True)
    return 0 if all(r['ok'] for r in runs) else 1


if __name__ == '__main__':
    raise SystemExit(main())
