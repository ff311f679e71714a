"""Benchmark: the lab-time planner on the paper's simulation case (not a test).

    .venv/bin/python bench/planner.py [--repeats 5]

1. ``rlt plan paper-simulation`` as an operator runs it (a new process each time, imports included): wall time,
   best and median of the repeats. The issue's target: under 2 s.
2. In this process, the references computed first: each run's plan with the planner's scan (the history's
   rates counted once) and with every streamed sample differentiated, one run after the other, and the
   planner's runs side by side in forked processes: the times, their ratios, and that all give the same peaks.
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
    import os

    import rlt_bringup.plan as plan
    from rlt_bringup.case import load_case
    from rlt_bringup.results import references
    case = load_case('paper-simulation')
    configs = {m: case.run_config(m, clock=None) for m in case.runs}
    references(configs)  # computed once, here: the forked planners inherit them, so what follows is planning

    class EverySample(plan._PeakScan):
        def block(self, sp, span):  # type: ignore[no-untyped-def]
            cmd = np.full(min(sp.count, 2), sp.command[0]) if sp.held else np.asarray(sp.command, dtype=float)
            self._direct(sp.phase.name.lower(), cmd)

    def sequential() -> tuple[dict, float]:
        t = time.perf_counter()
        plans = {m: plan.plan_run(rc) for m, rc in configs.items()}
        return plans, time.perf_counter() - t

    t = time.perf_counter()
    par = plan.plan_runs(configs)  # first: a fork copies the heap's page tables, which the plans below grow
    t_par = time.perf_counter() - t
    fast, t_fast = sequential()
    original = plan._PeakScan
    plan._PeakScan = EverySample  # type: ignore[misc]
    try:
        slow, t_slow = sequential()
    finally:
        plan._PeakScan = original  # type: ignore[misc]
    print(f'{"run":<12} {"planner s":>10} {"every sample s":>15} {"ratio":>6} {"peak v m/s":>11} '
          f'{"peak a m/s^2":>13} same')
    for m in configs:
        same = (fast[m].peaks == slow[m].peaks == par[m].peaks
                and fast[m].test_time_s == slow[m].test_time_s == par[m].test_time_s)
        print(f'{m:<12} {fast[m].wall_s:10.3f} {slow[m].wall_s:15.3f} {slow[m].wall_s / fast[m].wall_s:6.2f} '
              f'{fast[m].peak_velocity:11.5g} {fast[m].peak_acceleration:13.5g} {same}')
    workers = min(len(configs), os.cpu_count() or 1)
    print(f'all runs, one after the other: planner {t_fast:.2f} s, every sample {t_slow:.2f} s '
          f'({t_slow / t_fast:.2f}x); planner side by side in {workers} processes {t_par:.2f} s '
          f'({t_fast / t_par:.2f}x faster than one after the other)')


def machine_speed() -> float:
    """Seconds a fixed pure-Python loop takes (10 M additions): this VM's speed varies by up to 2x from hour
    to hour, and so does every wall time here."""
    t = time.perf_counter()
    x = 0
    for i in range(10_000_000):
        x += i
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--repeats', type=int, default=5)
    args = ap.parse_args()
    print(f'machine: a 10 M-iteration Python loop takes {machine_speed():.2f} s')
    walls = cli(args.repeats)
    print(f'rlt plan paper-simulation: best {min(walls):.2f} s, median {statistics.median(walls):.2f} s '
          f'over {len(walls)} runs (target < 2 s)')
    side_by_side()


if __name__ == '__main__':
    main()
