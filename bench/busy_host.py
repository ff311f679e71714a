"""The test suite on a busy host: the whole suite (or a part of it) run several times in a row beside a CPU hog
pinned to one core, each run's wall time and outcome, side by side with the same run on the quiet host.

    python3 bench/busy_host.py [--runs 3] [--quiet-runs 1] [--hog-cores 1] [--logs DIR] [-- PYTEST ARGS...]

(any Python 3: it needs the standard library only, and the test command sets the tree up on its first run).

A hog is one process per core of ``--hog-cores`` spinning at full speed, pinned to the first cores
(``taskset``-like, with ``os.sched_setaffinity``) at normal priority: a browser tab, a virus scanner, the
controller's software on a lab PC. The suite is the README's test command (``bash scripts/test.sh``) with the
given pytest arguments; nothing is retried and no tolerance is changed. The table lists, per run: hog or quiet,
wall time, passed, failed, and the failures' names.

Prints the hogged runs' mean time over the quiet runs' (the ratio measured side by side in one run).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _spin(core: int) -> None:
    os.sched_setaffinity(0, {core})
    while True:
        pass


def _suite(args: list[str], log: Path) -> tuple[float, int, int, list[str], int]:
    """One run of the test command, its whole output in ``log``: wall time (s), passed, failed, their names, rc."""
    t0 = time.monotonic()
    with log.open('w') as f:
        p = subprocess.run(['bash', str(ROOT / 'scripts' / 'test.sh'), '-q', '-p', 'no:randomly', *args],
                           stdout=f, stderr=subprocess.STDOUT, text=True, cwd=ROOT)
    wall = time.monotonic() - t0
    out = log.read_text(errors='replace')
    # pytest's summary line: "2 failed, 622 passed, 6 warnings in 677.71s (0:11:17)" (in = ... = without -q)
    summary = ([ln for ln in out.splitlines() if re.search(r'\d+ (?:passed|failed)\b.* in [\d.]+s', ln)] or [''])[-1]
    passed = sum(int(n) for n in re.findall(r'(\d+) passed', summary))
    failed = sum(int(n) for n in re.findall(r'(\d+) (?:failed|errors?)\b', summary))
    names = re.findall(r'^(?:FAILED|ERROR) (\S+)', out, re.M)
    return wall, passed, failed, names, p.returncode


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=3, help='runs beside the hog')
    ap.add_argument('--quiet-runs', type=int, default=1, help='runs on the quiet host, first')
    ap.add_argument('--hog-cores', type=int, default=1, help='cores the hog spins on')
    ap.add_argument('--logs', type=Path, default=Path('bench-busy-host'), help="each run's whole output here")
    ap.add_argument('pytest', nargs=argparse.REMAINDER, help='after --: arguments of the test command')
    a = ap.parse_args()
    extra = a.pytest[1:] if a.pytest[:1] == ['--'] else a.pytest
    a.logs.mkdir(parents=True, exist_ok=True)
    print(f'host: {os.cpu_count()} cores; suite: bash scripts/test.sh {" ".join(extra)}; logs in {a.logs}/')
    print(f'{"run":>4} {"host":6} {"wall s":>8} {"passed":>7} {"failed":>7}  failures')
    rows: list[tuple[str, float, int]] = []
    for i in range(a.quiet_runs + a.runs):
        hog = i >= a.quiet_runs
        hogs = ([multiprocessing.Process(target=_spin, args=(c,), daemon=True) for c in range(a.hog_cores)]
                if hog else [])
        for h in hogs:
            h.start()
        try:
            wall, passed, failed, names, rc = _suite(extra, a.logs / f'run{i + 1}-{"hog" if hog else "quiet"}.log')
        finally:
            for h in hogs:
                h.kill()
                h.join()
        label = f'hog{a.hog_cores}' if hog else 'quiet'
        rows.append((label, wall, rc))
        print(f'{i + 1:4d} {label:6} {wall:8.1f} {passed:7d} {failed:7d}  {" ".join(names) or "-"}', flush=True)
    quiet = [w for lb, w, _ in rows if lb == 'quiet']
    busy = [w for lb, w, _ in rows if lb != 'quiet']
    if quiet and busy:
        print(f'hogged / quiet wall time: {sum(busy) / len(busy) / (sum(quiet) / len(quiet)):.2f}')
    return 0 if all(rc == 0 for _, _, rc in rows) else 1


if __name__ == '__main__':
    sys.exit(main())
