"""Benchmark: the paper's full simulation case (RTHT-RLT, 3700 cycles, accelerated) through the
three-process graph versus the offline run of the same cores in one process.

    source scripts/env.sh && python bench/graph_vs_offline.py [DURATION_S]

Prints both wall times and their ratio, and checks that the histories agree.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RLT = ROOT / '.venv' / 'bin' / 'rlt'


def timed(*args: str) -> float:
    t = time.perf_counter()
    subprocess.run([str(RLT), *args], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


def main() -> int:
    duration = sys.argv[1] if len(sys.argv) > 1 else None
    extra = ['--duration', duration] if duration else []
    with tempfile.TemporaryDirectory() as tmp:
        g = timed('run', 'paper-simulation', '--method', 'rlt', '--quiet', '--out', f'{tmp}/g', *extra)
        o = timed('offline', 'paper-simulation', '--method', 'rlt', '--out', f'{tmp}/o', *extra)
        a = np.genfromtxt(f'{tmp}/g/histories/rlt.csv', delimiter=',', names=True)
        b = np.genfromtxt(f'{tmp}/o/histories/rlt.csv', delimiter=',', names=True)
        dev = float(np.max(np.abs(a['force'] - b['force'])) / np.max(np.abs(b['force'])))
    print(f'case paper-simulation, method rlt, {len(a) - 1} cycles (whole command incl. setup and reference)')
    print(f'graph (3 processes over DDS): {g:8.2f} s')
    print(f'offline (one process):        {o:8.2f} s')
    print(f'ratio graph / offline:        {g / o:8.2f}')
    print(f'max |force difference| / peak force: {dev:.2e}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
