"""Exit-watchdog firings over many graph runs: the paper case's ``rtht`` and ``rlt-window`` runs through the graph,
alternately, half of them beside a CPU hog pinned to one core.

    source scripts/env.sh && python bench/exit_watchdog.py [--runs 50] [--duration 5] [--hog-runs 25]

Every node arms ``faulthandler``'s watchdog once its test has ended (``rlt_common.ros.EXIT_WATCHDOG``, 15 s):
if its exit (the count announcement, the node's destruction, the context's shutdown) hangs, the watchdog writes
every thread's stack to the node's log, starting ``Timeout (0:00:15)!``, and exits with code 1. This counts
those firings in each run's logs, with each run's exit code and wall time, and prints them per condition (quiet
host, hog) in a table. The hog is one process spinning at full speed pinned to core 0 at normal priority.
Nothing is retried.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RLT = ROOT / '.venv' / 'bin' / 'rlt'
#: faulthandler.dump_traceback_later's first line, for the 15-s EXIT_WATCHDOG.
FIRED = 'Timeout (0:00:15)!'


def _spin(core: int) -> None:
    os.sched_setaffinity(0, {core})
    while True:
        pass


def _run(method: str, duration: float, out: Path) -> tuple[int, float, list[str]]:
    env = {k: v for k, v in os.environ.items() if k != 'ROS_DOMAIN_ID'}
    t0 = time.monotonic()
    p = subprocess.run([str(RLT), 'run', 'paper-simulation', '--method', method, '--duration', str(duration),
                        '--out', str(out), '--quiet'], capture_output=True, text=True, env=env, timeout=900)
    wall = time.monotonic() - t0
    fired = [log.name for log in sorted((out / 'logs').glob('*.log')) if FIRED in log.read_text(errors='replace')]
    if FIRED in p.stderr:
        fired.append('rlt stderr')
    return p.returncode, wall, fired


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=50, help='graph runs in all (rtht and rlt-window alternately)')
    ap.add_argument('--hog-runs', type=int, default=25, help='of them, beside the hog (the last ones)')
    ap.add_argument('--duration', type=float, default=5.0, help='seconds of the record per run (the full case: 37)')
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(prefix='rlt-exit-watchdog-') as tmp:
        hog = None
        for k in range(args.runs):
            hogged = k >= args.runs - args.hog_runs
            if hogged and hog is None:
                hog = multiprocessing.Process(target=_spin, args=(0,), daemon=True)
                hog.start()
            method = ('rtht', 'rlt-window')[k % 2]
            code, wall, fired = _run(method, args.duration, Path(tmp) / f'run{k}')
            rows.append((k, 'hog' if hogged else 'quiet', method, code, wall, fired))
            print(f'{k:3d} {"hog" if hogged else "quiet":5s} {method:10s} exit {code:3d} {wall:6.1f} s '
                  f'watchdog: {", ".join(fired) or "-"}', flush=True)
        if hog is not None:
            hog.terminate()
            hog.join()
    print()
    print(f'{"host":6s} {"runs":>5s} {"exit 0":>7s} {"firings":>8s} {"mean s":>7s} {"max s":>6s}')
    for cond in ('quiet', 'hog'):
        sel = [r for r in rows if r[1] == cond]
        if sel:
            walls = [r[4] for r in sel]
            print(f'{cond:6s} {len(sel):5d} {sum(r[3] == 0 for r in sel):7d} {sum(len(r[5]) for r in sel):8d} '
                  f'{sum(walls) / len(walls):7.1f} {max(walls):6.1f}')
    quiet = [r[4] for r in rows if r[1] == 'quiet']
    hogged = [r[4] for r in rows if r[1] == 'hog']
    if quiet and hogged:
        print(f'hog/quiet mean wall time: {(sum(hogged) / len(hogged)) / (sum(quiet) / len(quiet)):.2f}')
    bad = [r for r in rows if r[3] != 0 or r[5]]
    return 1 if bad else 0


if __name__ == '__main__':
    sys.exit(main())
