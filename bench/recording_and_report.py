"""Benchmark: what recording every topic costs an accelerated run, and how long the report takes.

    source scripts/env.sh && python bench/recording_and_report.py [DURATION_S] [REPEATS]

Runs the paper's case (RTHT-RLT, accelerated, full 37 s by default) through the three-process graph
without and with the recorder, alternating, REPEATS times each (default 2), and prints the wall times of
the test (from the start signal to the last node's end; the recorder's drain and close included when
recording) with their ratio; then makes the report from the RLT and RTHT bags and prints its wall time.
Budgets (issue 3): recording <= 20 % of the run's wall time, report of the full case <= 60 s.
"""

from __future__ import annotations

import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import yaml

from rlt_analysis.report import make_report
from rlt_bringup.case import load_case
from rlt_bringup.graph import run_graph


def _one(rc, out: Path, record: bool) -> tuple[float, dict]:
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    h = run_graph(rc, out, show_progress=False, record=record)
    # run_wall_time_s covers the test itself; with recording, add the time to close the bag after it.
    total = time.perf_counter() - t0
    info = dict(h.info, total_s=total)
    if h.info.get('aborted'):
        raise SystemExit(f'run aborted: {h.info["reason"]}')
    return h.info['run_wall_time_s'] + (total - h.info['wall_time_s'] if record else 0.0), info


def main() -> int:
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else None
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    case = load_case('paper-simulation')
    rc = case.run_config('rlt', duration=duration)
    plain, recorded = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(repeats):
            w, _ = _one(rc, Path(tmp) / 'plain', False)
            plain.append(w)
            w, info = _one(rc, Path(tmp) / 'rec', True)
            recorded.append(w)
            print(f'  repeat {k + 1}: without {plain[-1]:6.2f} s, with recording {recorded[-1]:6.2f} s', flush=True)
        bag = Path(info['bag'])
        meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        size = sum(f.stat().st_size for f in bag.iterdir())
        cpu = float(meta['custom_data'].get('rlt.recorder_cpu_s', 'nan'))
        run_graph(case.run_config('rtht', duration=duration), Path(tmp) / 'rec', show_progress=False)
        t = time.perf_counter()
        make_report([bag, Path(tmp) / 'rec' / 'bags' / 'rtht'], Path(tmp) / 'report')
        t_report = time.perf_counter() - t
    a, b = statistics.median(plain), statistics.median(recorded)
    print(f'case paper-simulation, method rlt, accelerated, {meta["message_count"]} messages, '
          f'{size / 1e9:.2f} GB bag ({meta["storage_identifier"]}), {info["recording"]["summary"]}')
    print(f'test wall time without recording (median of {repeats}): {a:8.2f} s')
    print(f'test wall time with recording    (median of {repeats}): {b:8.2f} s   (recorder CPU {cpu:.1f} s)')
    print(f'recording overhead:                         {100 * (b / a - 1):8.1f} %   (budget 20 %)')
    print(f'report from the RLT + RTHT bags:            {t_report:8.2f} s   (budget 60 s)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
