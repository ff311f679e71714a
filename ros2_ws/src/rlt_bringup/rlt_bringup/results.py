"""The results folder of ``rlt run`` and ``rlt offline``: the pure-numerical reference (computed once per
case and handed on), the report, ``metrics.json`` and the summary table.

One pipeline: ``rlt run``'s comparisons and peaks are those the report computed from the bags
(:func:`rlt_analysis.report.make_report`, handed the reference); ``metrics.json`` is derived from the
report's ``report/metrics.json``: those comparisons and peaks, plus what only the supervisor knows of each
run (exit codes, domain, wall time, how it was stopped). ``rlt offline`` has no bag: its comparisons come from
its histories by the same rule (:func:`rlt_analysis.run_metrics.comparisons`).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from rlt_analysis.history import StepHistory
from rlt_analysis.jsonfile import write_json
from rlt_analysis.reference import reference_history, reference_key, specimen_without_reference
from rlt_analysis.run_metrics import COMPARISON_TERMS, DEFINITIONS, comparisons
from rlt_bringup.case import RunConfig
from rlt_common.errors import RltError

#: Where ``rlt run`` puts the report, relative to the results folder (``metrics.json`` names it).
REPORT_DIR = 'report'


class ResultsWriteError(RltError):
    """A results file could not be written (a full disk): one line naming it."""


def writing(path: Path, fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)``, an OSError (a full disk) becoming one line naming ``path``.

    Raises:
        ResultsWriteError: If ``fn`` raised an OSError.
    """
    try:
        return fn(*args)
    except OSError as exc:
        raise ResultsWriteError(f'{path}: cannot write the results ({exc.strerror or exc}); the bags are as '
                                'recorded') from None


#: The references computed in this process, by key: the planner's and the report's are one computation.
_REFERENCES: dict[str, StepHistory] = {}


def references(configs: Mapping[str, RunConfig]) -> dict[str, StepHistory]:
    """The pure-numerical reference of each run, by run label: computed once per distinct reference (runs that
    differ only in what the reference does not depend on, e.g. the method or the computational delay, share
    one; see :func:`rlt_analysis.reference.reference_key`)."""
    by_key = _REFERENCES
    out: dict[str, StepHistory] = {}
    for label, rc in configs.items():
        if specimen_without_reference(rc.actuator):
            continue  # compared with the other runs only
        ag = rc.ground_motion().acceleration
        c, alpha = rc.actuator['damper_coefficient'], rc.actuator['damper_exponent']
        key = reference_key(rc.numerical, c, alpha, rc.reference_velocity, ag)
        if key not in by_key:
            by_key[key] = reference_history(rc.numerical, ag, c, alpha, rc.reference_velocity,
                                            Path(rc.case_path).parent)
        out[label] = by_key[key]
    return out


def summary_table(comps: Mapping[str, Mapping[str, Any]]) -> str:
    """A fixed-width table of the comparisons (percent), for the terminal."""
    lines = [f'{"comparison":<20} {"signal":<13} {"ampl. dev. %":>13} {"NRMSE %":>10} {"corr. %":>10}']
    for name, sig in comps.items():
        for signal in ('displacement', 'force'):
            m = sig[signal]
            lines.append(f'{name:<20} {signal:<13} {m["amplitude_deviation_pct"]:>13.3f} {m["nrmse_pct"]:>10.3f} '
                         f'{m["correlation_pct"]:>10.3f}')
    return '\n'.join(lines)


def _report(histories: Mapping[str, StepHistory], refs: Mapping[str, StepHistory], out: Path
            ) -> tuple[dict[str, Any] | None, str]:
    """The report of the runs' bags, handed the references; ``(metrics, '')``, or ``(None, why)`` if it failed."""
    from rlt_analysis.report import make_report
    # a resumed run's segments, in order (rlt resume), else its bag
    bags = [Path(b) for h in histories.values() for b in (h.info.get('bags') or [h.info.get('bag')]) if b]
    if not bags:
        return None, 'no bag was recorded'
    t_rep = time.perf_counter()
    try:
        rep = make_report(bags, out / REPORT_DIR, references=refs.values())
    except (RltError, OSError) as exc:
        why = f'{exc.filename}: {exc.strerror}' if isinstance(exc, OSError) and exc.filename else str(exc)
        print(f'rlt: report: error: {why}', file=sys.stderr)
        return None, f'report: {why}'
    print(f'rlt: report {out / REPORT_DIR / "report.html"} from {len(bags)} bags '
          f'({time.perf_counter() - t_rep:.1f} s)', file=sys.stderr, flush=True)
    for label, run in rep['runs'].items():
        if run['ended'] != 'finished':
            print(f'rlt: {label}: {run["stop"]}', file=sys.stderr)
    return rep, ''


def write_results(command: str, case_name: str, case_file: str, configs: Mapping[str, RunConfig],
                  histories: Mapping[str, StepHistory], out: Path, interrupted: str, t0: float
                  ) -> tuple[dict[str, Any], str]:
    """Write the reference's history, the report (``run``), ``metrics.json``, and print the summary table.

    Args:
        command: ``run`` or ``offline``.
        case_name, case_file: The case, for the record.
        configs: Every run the command was to do, by label (those not in ``histories`` did not run).
        histories: The per-step history of each run that ran (its ``info``: the supervisor's facts).
        out: The results folder.
        interrupted: The signal that interrupted the command, or ``''``.
        t0: ``time.perf_counter()`` at the command's start.

    Returns:
        ``(metrics, failure)``: what ``metrics.json`` holds, and the report's error in one line (``''`` if none).

    Raises:
        ResultsWriteError: If a file cannot be written.
    """
    refs = references(configs)
    ref = next(iter(refs.values()), None)
    if ref is not None:
        writing(out / 'histories' / 'reference.csv', ref.write_csv, out / 'histories' / 'reference.csv')
    failure = ''
    rep: dict[str, Any] | None = None
    if command == 'run':
        rep, failure = _report(histories, refs, out)
        comps = rep['comparisons'] if rep else {}
        peaks = {m: rep['runs'][m]['peaks'] for m in histories if rep and m in rep['runs']}
    else:
        comps = comparisons([(m, configs[m].method, h) for m, h in histories.items()], refs,
                            {m for m in histories if configs[m].restart_params.restart_window > 0})
        peaks = {m: h.peaks() for m, h in histories.items()}
    if ref is not None:
        peaks['reference'] = ref.peaks()
    links: dict[str, dict[str, Any]] = {m: rep['runs'][m]['controller_link'] for m in histories
                                        if rep and rep['runs'].get(m, {}).get('controller_link')}
    metrics = {
        'case': case_name, 'case_file': case_file, 'command': command, 'interrupted': interrupted,
        # rlt run: the comparisons and peaks are the report's, from the bags; what else is here is the supervisor's
        'derived_from': f'{REPORT_DIR}/metrics.json' if command == 'run' and not failure else '',
        'report_error': failure,
        'comparisons': comps, 'definitions': {k: DEFINITIONS[k] for k in COMPARISON_TERMS},
        'runs': {**{m: h.info for m, h in histories.items()}, **({'reference': ref.info} if ref else {})},
        'not_run': [m for m in configs if m not in histories],
        'peaks': peaks,
        # the UDP bridge's link statistics (refusals by reason, the feedback-timing check), from the bags
        'controller_link': links,
        # each run's compensator, tracking against its desired path and identified model, from the bags
        'compensation': {m: rep['runs'][m].get('compensation') for m in histories if rep and m in rep['runs']},
        'wall_time_s': time.perf_counter() - t0,
    }
    writing(out / 'metrics.json', write_json, out / 'metrics.json', metrics)
    if comps:
        print(summary_table(comps))
    if rep:
        print(test_time_table({m: rep['runs'][m]['timing'] for m in histories if m in rep['runs']}, comps,
                              {m: rep['runs'][m].get('compensation') for m in histories if m in rep['runs']}))
    for m, link in links.items():
        print(link_line(m, link), file=sys.stderr)
    return metrics, failure


def link_line(run: str, link: Mapping[str, Any]) -> str:
    """The controller link of one run in one line (the refusals by reason and the feedback-timing check)."""
    reasons = ', '.join(f'{k[8:]} {int(v)}' for k, v in sorted(link.items())
                        if k.startswith('refused_') and k != 'refused_repeated' and v)
    repeated = int(link.get('refused_repeated', 0))
    return (f'rlt: {run}: controller link, protocol version {int(link.get("protocol_version", 0))}: '
            f'{int(link.get("datagrams_received", 0))} datagrams accepted, {int(link.get("refused", 0))} refused'
            + (f' ({reasons})' if reasons else '') + (f', {repeated} repeated (dropped)' if repeated else '')
            + f'; feedback timing: {int(link.get("timing_suspect", 0))} of '
            f'{int(link.get("timing_windows", 0))} windows suspect')


def test_time_table(timing: Mapping[str, Mapping[str, Any]],
                    comps: Mapping[str, Mapping[str, Any]] | None = None,
                    compensation: Mapping[str, Mapping[str, Any] | None] | None = None) -> str:
    """Each run's test time from its bag beside its force NRMSE against the reference and its compensator and
    tracking (``rlt run``'s summary)."""
    lines = [f'{"run":<20} {"test time":>12} {"h":>8} {"time factor":>12} {"force NRMSE %":>14} '
             f'{"compensator":>12} {"tracking %":>11}']
    for m, t in timing.items():
        s = float(t['test_duration_s'])
        hms = f'{int(s // 3600)}:{int(s % 3600 // 60):02d}:{s % 60:06.3f}'
        force = ((comps or {}).get(f'{m}_vs_reference') or {}).get('force', {}).get('nrmse_pct', math.nan)
        c = (compensation or {}).get(m) or {}
        lines.append(f'{m:<20} {hms:>12} {s / 3600:>8.3f} {t["time_factor"]:>12.1f} {force:>14.4g} '
                     f'{str(c.get("compensator", "-")):>12} {float(c.get("tracking_nrms_pct", math.nan)):>11.4g}')
    return '\n'.join(lines)
