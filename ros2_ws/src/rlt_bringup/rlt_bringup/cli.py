"""The ``rlt`` command.

    rlt run CASE [--method rlt|rtht|all] [--duration S] [--clock accelerated|realtime] [--out DIR]
    rlt offline CASE [same options]

``run`` starts the three node processes over DDS for each method; ``offline`` runs the same cores in this
process without ROS. Both compute the pure-numerical reference and write to DIR:

    histories/<method>.csv   per-step d_i, R_i, measured d and v, attempts, repeatability error
    metrics.json             comparisons (percent) for displacement and damper force, run facts
    params/, logs/           (run only) each node's parameters and log
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rlt_common.errors import RltError

if TYPE_CHECKING:
    from rlt_bringup.case import RunConfig
    from rlt_bringup.results import MethodHistory

METRIC_DEFINITIONS = {
    'amplitude_deviation_pct': '100 |max|x| - max|y|| / max|y|',
    'nrmse_pct': '100 rms(x - y) / rms(y), normalised by the reference RMS',
    'correlation_pct': '100 x Pearson correlation coefficient',
    'signals': 'x, y = per-step displacement targets d_1..d_N and damper forces R_1..R_N',
}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='rlt', description='Real-time hybrid testing with restart loading.')
    sub = ap.add_subparsers(dest='command', required=True)
    for name, helptext in (('run', 'run a case through the three-process ROS 2 graph'),
                           ('offline', 'run a case with the same cores in one process, without ROS')):
        p = sub.add_parser(name, help=helptext)
        p.add_argument('case', help='shipped case name (paper-simulation) or path to a case YAML')
        p.add_argument('--method', choices=('rlt', 'rtht', 'all'), default='all',
                       help="method to run; 'all' runs the case's methods (default)")
        p.add_argument('--duration', type=float, default=None, help='use only this much of the record (s)')
        p.add_argument('--clock', choices=('accelerated', 'realtime'), default=None,
                       help="test clock (default: the case's)")
        p.add_argument('--out', type=Path, default=None, help='results folder (default results/CASE)')
        p.add_argument('--quiet', action='store_true', help='no progress lines')
    return ap


def _reference(rc: 'RunConfig') -> 'MethodHistory':
    from rlt_actuator_sim.specimen import ViscousDamper
    from rlt_analysis.reference import reference_histories
    from rlt_bringup.results import MethodHistory
    gm = rc.ground_motion()
    act = rc.actuator
    d, r = reference_histories(rc.frame(), rc.numerical['dt'], gm.acceleration,
                               ViscousDamper(act['damper_coefficient'], act['damper_exponent']), rc.reference_velocity)
    ref = MethodHistory.empty('reference', len(d) - 1, rc.numerical['dt'])
    ref.target[:] = d
    ref.force[:] = r
    ref.info = {'velocity': rc.reference_velocity}
    return ref


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    t0 = time.perf_counter()
    try:
        from rlt_bringup.case import load_case
        from rlt_bringup.results import comparisons, summary_table, write_json
        case = load_case(args.case)
        methods = list(case.methods) if args.method == 'all' else [args.method]
        configs = {m: case.run_config(m, duration=args.duration, clock=args.clock) for m in methods}
        out: Path = args.out or Path('results') / case.name
        out.mkdir(parents=True, exist_ok=True)
        histories = {}
        failed = ''
        for m, rc in configs.items():
            print(f'rlt: {args.command} {case.name} method={m} clock={rc.clock} '
                  f'({len(rc.ground_motion().acceleration)} steps) -> {out}', file=sys.stderr, flush=True)
            if args.command == 'run':
                from rlt_bringup.graph import run_graph
                h = run_graph(rc, out, show_progress=not args.quiet)
            else:
                from rlt_bringup.offline import run_offline
                h = run_offline(rc)
            h.write_csv(out / 'histories' / f'{m}.csv')
            histories[m] = h
            print(f'rlt: {m}: {h.completed_steps}/{h.total_steps} steps in {h.info["wall_time_s"]:.1f} s wall'
                  + (f' -- ABORTED: {h.info["reason"]}' if h.info.get('aborted') else ''), file=sys.stderr, flush=True)
            if h.info.get('aborted') and not failed:
                failed = f'{m}: {h.info["reason"]}'
        rc0 = next(iter(configs.values()))
        ref = _reference(rc0)
        ref.write_csv(out / 'histories' / 'reference.csv')
        histories['reference'] = ref
        comps = comparisons(histories)
        metrics = {
            'case': case.name, 'case_file': str(case.path), 'command': args.command,
            'comparisons': comps, 'definitions': METRIC_DEFINITIONS,
            'runs': {m: h.info for m, h in histories.items()},
            'peaks': {m: {'displacement_m': float(np.nanmax(np.abs(h.target))),
                          'force_n': float(np.nanmax(np.abs(h.force)))} for m, h in histories.items()},
            'wall_time_s': time.perf_counter() - t0,
        }
        write_json(out / 'metrics.json', metrics)
        print(summary_table(comps))
        print(f'rlt: results in {out} ({metrics["wall_time_s"]:.1f} s)', file=sys.stderr)
        if failed:
            print(f'rlt: error: {failed}', file=sys.stderr)
            return 1
        return 0
    except RltError as exc:
        print(f'rlt: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('rlt: interrupted; partial results kept', file=sys.stderr)
        return 130


if __name__ == '__main__':
    raise SystemExit(main())
