"""Benchmark: the lab-time planner on the paper's simulation case (not a test).

    .venv/bin/python bench/planner.py [--repeats 5]

1. ``rlt plan paper-simulation`` as an operator runs it (a new process each time, imports included): wall time,
   best and median of the repeats. The issue's target: under 2 s.
2. Side by side in this process, one run after the other: each run's plan with the planner's scan (the
   history's rates counted once, the runs planned in forked processes where there are cores) and with every
   streamed sample differentiated, in one process: the ratio, and that both give the same peaks.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def cli(repeats: int) -> list[float]:
    walls = []
    for _ in range(repeats):
        t = time.perf_counter()
        subprocess.run([str(REPO / '.venv' / 'bin' / 'rlt'), 'plan', 'paper-simulation'], check=True,
                       stdout=subprocess.DEVNULL)
        walls.append(time.perf_counter() - t)
    return walls


def side_by_side() -> None:
    import rlt_bringup.plan as plan
    from rlt_bringup.case import load_case
    case = load_case('paper-simulation')
    configs = {m: case.run_config(m, clock=None) for m in case.runs}
    plan.plan_runs(configs)  # references computed and cached, imports done: what follows is the planning

    class EverySample(plan._PeakScan):
        def block(self, sp, span):  # type: ignore[no-untyped-def]
            cmd = np.full(min(sp.count, 2), sp.command[0]) if sp.held else np.asarray(sp.command, dtype=float)
            self._direct(sp.phase.name.lower(), cmd)

    t = time.perf_counter()
    fast = plan.plan_runs(configs)
    t_fast = time.perf_counter() - t
    original = plan._PeakScan
    plan._PeakScan = EverySample  # type: ignore[misc]
    try:
        t = time.perf_counter()
        slow = {m: plan.plan_run(rc) for m, rc in configs.items()}
        t_slow = time.perf_counter() - t
    finally:
        plan._PeakScan = original  # type: ignore[misc]
    print(f'{"run":<12} {"planner s":>10} {"every sample s":>15} {"peak v m/s":>11} {"peak a m/s^2":>13} same')
    for m in configs:
        same = fast[m].peaks == slow[m].peaks and fast[m].test_time_s == slow[m].test_time_s
        print(f'{m:<12} {fast[m].wall_s:10.3f} {slow[m].wall_s:15.3f} {fast[m].peak_velocity:11.5g} '
              f'{fast[m].peak_acceleration:13.5g} {same}')
    print(f'all runs: planner {t_fast:.2f} s (side by side in {min(len(configs), __import__("os").cpu_count() or 1)} '
          f'processes), every sample in one process {t_slow:.2f} s: {t_slow / t_fast:.1f}x')


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--repeats', type=int, default=5)
    args = ap.parse_args()
    walls = cli(args.repeats)
    print(f'rlt plan paper-simulation: best {min(walls):.2f} s, median {statistics.median(walls):.2f} s '
          f'over {len(walls)} runs (target < 2 s)')
    side_by_side()


if __name__ == '__main__':
    main()
