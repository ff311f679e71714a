"""``report``: metrics, figures and a self-contained HTML report from bags alone.

    rlt report BAG [BAG ...] [--out DIR] [--step I]
    ros2 run rlt_analysis report BAG [BAG ...] [--out DIR] [--step I]

One pipeline: each bag is rebuilt into a :class:`~rlt_analysis.record.RunRecord` (its per-step
:class:`~rlt_analysis.history.StepHistory` and per-cycle statistics), then the metrics
(:mod:`rlt_analysis.run_metrics`), then the figures, CSV and HTML. The pure-numerical reference is the one
the caller hands over (``rlt run`` computes it once per case), or else it is computed from the configuration
recorded in the bag (frame, damper, the processed excitation), so neither the case file nor the
ground-motion file is needed. Output in DIR (default ``report/``):
``metrics.json``, PNG figures, ``cycles_<run>.csv`` (one row per loading: timing, tracking, judgment), and
``report.html`` embedding the figures with a table of the metrics.

``RLT_REPORT_FIGURES=0`` in the environment leaves the figures out (the metrics, CSV and HTML are the same): a
study of many runs read by its numbers, or the test suite, whose report tests turn them back on. Their
matplotlib rendering is about 2 s of CPU of a report.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from rlt_analysis.figures import make_figures
from rlt_analysis.history import StepHistory
from rlt_analysis.jsonfile import write_json
from rlt_analysis.page import write_cycles_csv, write_html
from rlt_analysis.record import read_run
from rlt_analysis.run_metrics import compute_metrics
from rlt_analysis.segments import merge_segments
from rlt_common.errors import ConfigError, RltError

#: The environment variable that turns the report's figures off (``0``) or on (``1``, the default).
FIGURES_ENV = 'RLT_REPORT_FIGURES'


def figures_wanted() -> bool:
    """Whether reports draw their figures (:data:`FIGURES_ENV`).

    Raises:
        ConfigError: The variable is set to something other than ``0`` or ``1``.
    """
    raw = os.environ.get(FIGURES_ENV, '')
    value = raw.strip() or '1'  # set empty: as unset
    if value not in ('0', '1'):
        raise ConfigError('environment', FIGURES_ENV, f'{raw!r}: 0 (no figures) or 1 (figures, the default)')
    return value == '1'


# -- entry point ------------------------------------------------------------------------------------------
def make_report(bags: list[Path], out: Path, step: int | None = None,
                references: Iterable[StepHistory] = ()) -> dict[str, Any]:
    """Read ``bags`` and write ``metrics.json``, the figures and ``report.html`` to ``out``.

    Args:
        bags: Bag directories (one per run, e.g. RLT and RTHT of one case).
        out: Output folder (created).
        step: Step whose restart period Figs. 5-6 show; default the step of the peak target displacement.
        references: Pure-numerical references computed already (see
            :func:`~rlt_analysis.run_metrics.compute_metrics`); the others are computed from the bags.

    Returns:
        The metrics.
    """
    t0 = time.perf_counter()
    figures = figures_wanted()  # a bad setting is refused before anything is read or written
    chosen: list[int] = []

    def around(steps: StepHistory) -> set[int]:
        if step is not None:
            chosen.append(step)
        else:
            d = np.abs(steps.target[:steps.completed_steps + 1])
            chosen.append(max(1, int(np.nanargmax(d))))
        return {chosen[0] - 1, chosen[0], chosen[0] + 1}

    records = [read_run(bags[0], keep=around)]
    step = chosen[0]
    records += [read_run(b, keep={step - 1, step, step + 1}) for b in bags[1:]]
    records = merge_segments(records)  # a resumed run's segments are one test
    metrics, refs = compute_metrics(records, references)
    metrics['report']['step_shown'] = step
    out.mkdir(parents=True, exist_ok=True)
    figs = make_figures(records, metrics['report']['runs'], refs, out, step) if figures else []
    for label, rec in zip(metrics['report']['runs'], records):
        write_cycles_csv(out / f'cycles_{label}.csv', rec)
    metrics['report']['figures'] = [f for f, _ in figs]
    metrics['report']['analysis_wall_time_s'] = time.perf_counter() - t0
    write_json(out / 'metrics.json', metrics)
    write_html(out / 'report.html', metrics, figs, out)
    return metrics


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='report', description='Metrics, figures and an HTML report from RTHT-RLT bags.')
    ap.add_argument('bags', nargs='+', type=Path, help='bag directories (e.g. results/CASE/bags/rlt ../rtht)')
    ap.add_argument('--out', type=Path, default=Path('report'), help='output folder (default ./report)')
    ap.add_argument('--step', type=int, default=None, help='step shown in Figs. 5-6 (default: peak displacement)')
    return ap


def main(argv: list[str] | None = None, prog: str = 'report') -> int:
    """Entry point of ``ros2 run rlt_analysis report`` (and of ``rlt report``)."""
    args = _parser().parse_args(argv)
    try:
        metrics = make_report(args.bags, args.out, args.step)
    except RltError as exc:
        print(f'{prog}: error: {exc}', file=sys.stderr)
        return 2
    damaged = False
    for label, run in metrics['runs'].items():
        print(f'{prog}: {label}: {run["stop"]}', file=sys.stderr)
        if run['integrity']['damaged_chunks'] or run['integrity']['truncated']:
            damaged = True
            print(f'{prog}: {label}: record: {run["integrity"]["summary"]}', file=sys.stderr)
    print(f'{prog}: {args.out / "report.html"} ({metrics["report"]["analysis_wall_time_s"]:.1f} s)', file=sys.stderr)
    return 1 if damaged else 0


if __name__ == '__main__':
    raise SystemExit(main())
