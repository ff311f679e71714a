"""Benchmark: this tree against a baseline checkout of the project, side by side in one run (not a test).

    .venv/bin/python bench/against_baseline.py --baseline DIR [--repeats 2] [--rt-cycles 5]

DIR is another checkout (e.g. ``git worktree add /tmp/base <commit>``) on which ``bash scripts/setup.sh`` has
run. The two trees' ``rlt`` alternate (baseline, this, baseline, this, ...), so drift of the machine falls on
both alike:

* the paper's full simulation case, RTHT-RLT through the three-process graph (``rlt run paper-simulation
  --method rlt``, accelerated): wall time of the whole command; and whether the per-step histories are
  bitwise identical (sha256 of ``histories/rlt.csv``) between the trees and between repeats;
* the paper's experimental case in real time (``paper-experiment --method rlt-1``, ``--rt-cycles`` restart
  cycles of 7 s): the 1 kHz loops' lateness (p99) and CPU, from each run's own report.

Prints medians and the ratios this / baseline.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _rlt(tree: Path) -> Path:
    exe = tree / '.venv' / 'bin' / 'rlt'
    if not exe.is_file():
        sys.exit(f'against_baseline: {exe} not found: run bash scripts/setup.sh in {tree} first')
    return exe


def accelerated(tree: Path, out: Path) -> tuple[float, str]:
    t = time.perf_counter()
    r = subprocess.run([str(_rlt(tree)), 'run', 'paper-simulation', '--method', 'rlt', '--quiet', '--out', str(out)],
                       capture_output=True, text=True)
    wall = time.perf_counter() - t
    if r.returncode != 0:
        sys.exit(f'against_baseline: {tree}: rlt run failed ({r.returncode}): {r.stderr.strip().splitlines()[-1:]}')
    return wall, hashlib.sha256((out / 'histories' / 'rlt.csv').read_bytes()).hexdigest()


def realtime(tree: Path, out: Path, cycles: int) -> dict[str, float]:
    r = subprocess.run([str(_rlt(tree)), 'run', 'paper-experiment', '--method', 'rlt-1', '--clock', 'realtime',
                        '--duration', f'{cycles * 0.01:.2f}', '--quiet', '--out', str(out)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f'against_baseline: {tree}: real-time run failed ({r.returncode}): '
                 f'{r.stderr.strip().splitlines()[-1:]}')
    rt = json.loads((out / 'report' / 'metrics.json').read_text())['runs']['rlt-1']['realtime'] or {}
    s, p = rt.get('stream', {}), rt.get('playback', {})
    el, pel = s.get('elapsed_s') or float('nan'), p.get('elapsed_s') or float('nan')
    return {'stream p99 lateness (ms)': 1e3 * s.get('lateness_p99_s', float('nan')),
            'stream thread CPU (%)': 100.0 * s.get('thread_cpu_s', float('nan')) / el,
            'restart node CPU (%)': 100.0 * s.get('process_cpu_s', float('nan')) / el,
            'playback p99 lateness (ms)': 1e3 * p.get('lateness_p99_s', float('nan')),
            'playback thread CPU (%)': 100.0 * p.get('thread_cpu_s', float('nan')) / pel,
            'underruns': float(p.get('underruns', float('nan')))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--baseline', type=Path, required=True, help='another checkout, set up')
    ap.add_argument('--repeats', type=int, default=2, help='runs of each kind per tree')
    ap.add_argument('--rt-cycles', type=int, default=5, help='real-time restart cycles per run (7 s each)')
    ap.add_argument('--rt-repeats', type=int, default=None, help='real-time runs per tree (default: --repeats)')
    args = ap.parse_args()
    trees = {'baseline': args.baseline.resolve(), 'this': REPO}
    print(f'# {os.cpu_count()} CPUs; baseline {trees["baseline"]} ({_head(trees["baseline"])}), '
          f'this {REPO} ({_head(REPO)}); {args.repeats} repeats, alternating')
    walls: dict[str, list[float]] = {k: [] for k in trees}
    hashes: dict[str, set[str]] = {k: set() for k in trees}
    rts: dict[str, list[dict[str, float]]] = {k: [] for k in trees}
    with tempfile.TemporaryDirectory(prefix='rlt-bench-base-') as tmp:
        for i in range(args.repeats):
            for name, tree in trees.items():
                w, h = accelerated(tree, Path(tmp) / f'{name}-acc-{i}')
                walls[name].append(w)
                hashes[name].add(h)
                print(f'#   {name:<8} accelerated run {i + 1}: {w:6.2f} s  sha256(rlt.csv) {h[:16]}', flush=True)
        for i in range(args.repeats if args.rt_repeats is None else args.rt_repeats):
            for name, tree in trees.items():
                rts[name].append(realtime(tree, Path(tmp) / f'{name}-rt-{i}', args.rt_cycles))
                print(f'#   {name:<8} real-time run {i + 1}: {rts[name][-1]}', flush=True)
    print(f'{"":<42} {"baseline":>10} {"this":>10} {"ratio":>8}  (medians)')
    b, t = statistics.median(walls['baseline']), statistics.median(walls['this'])
    print(f'{"paper-simulation rlt, graph, wall (s)":<42} {b:>10.2f} {t:>10.2f} {t / b:>8.3f}')
    for key in rts['this'][0]:
        vb = statistics.median(r[key] for r in rts['baseline'])
        vt = statistics.median(r[key] for r in rts['this'])
        print(f'{"real time: " + key:<42} {vb:>10.3g} {vt:>10.3g} {vt / vb if vb else float("nan"):>8.3f}')
    same = len(hashes['baseline'] | hashes['this']) == 1
    print(f'per-step histories bitwise identical (baseline, this, every repeat): {same} '
          f'({", ".join(sorted(h[:16] for h in hashes["baseline"] | hashes["this"]))})')
    return 0 if same else 1


def _head(tree: Path) -> str:
    r = subprocess.run(['git', '-C', str(tree), 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True)
    return r.stdout.strip() or '?'


if __name__ == '__main__':
    raise SystemExit(main())
