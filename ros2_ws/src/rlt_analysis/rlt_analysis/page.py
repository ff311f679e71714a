"""The report's page and tables: ``report.html`` from a template (:mod:`string`), every metric in a cell
that carries its dotted key and exact JSON value, and ``cycles_<run>.csv`` (one row per loading)."""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from string import Template
from typing import Any

import numpy as np

from rlt_analysis.jsonfile import clean
from rlt_analysis.record import LOAD, RESET, WAIT, RunRecord

# -- per-cycle table ----------------------------------------------------------------------------------
CYCLE_COLUMNS = ('cycle', 'attempt', 'first_sample', 'start_s', 'load_s', 'reset_s', 'wait_s',
                 'tracking_nrmse_pct', 'tracking_peak_pct', 'repeatability_error', 'attempts', 'force_n')


def write_cycles_csv(path: Path, rec: RunRecord) -> None:
    """One row per loading (cycle attempt) in stream order: timing, tracking, and the step's judgment.

    ``repeatability_error``, ``attempts`` and ``force_n`` are those of the step the cycle loads (the accepted
    attempt's), empty where the cycle is not a step (the initial wait, cycle 0).
    """
    import csv
    Ts = rec.sample_period
    st = rec.steps
    with path.open('w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(CYCLE_COLUMNS)
        for c in rec.cycles:
            i = c.cycle
            step = 0 < i < len(st.force)
            w.writerow([i, c.attempt, c.first_sample, f'{c.first_sample * Ts:.6f}', f'{c.samples[LOAD] * Ts:.6f}',
                        f'{c.samples[RESET] * Ts:.6f}', f'{c.samples[WAIT] * Ts:.6f}',
                        '' if math.isnan(c.tracking_nrmse_pct) else repr(c.tracking_nrmse_pct),
                        '' if math.isnan(c.tracking_peak_pct) else repr(c.tracking_peak_pct),
                        (repr(float(st.repeatability_error[i]))
                         if step and np.isfinite(st.repeatability_error[i]) else ''),
                        int(st.attempts[i]) if step and np.isfinite(st.attempts[i]) else '',
                        repr(float(st.force[i])) if step and np.isfinite(st.force[i]) else ''])


# -- HTML -------------------------------------------------------------------------------------------------
def _fmt(v: Any) -> str:
    if v is None:
        return '—'
    if isinstance(v, float):
        return f'{v:.6g}'
    return html.escape(str(v))


def _rows(prefix: str, obj: Any) -> list[tuple[str, Any]]:
    if isinstance(obj, dict):
        out = []
        for k, v in obj.items():
            out += _rows(f'{prefix}.{k}' if prefix else str(k), v)
        return out
    return [(prefix, obj)]


#: The page; ``$``-fields are filled by :func:`write_html` (each already HTML-escaped).
PAGE = Template("""<!DOCTYPE html><html><head><meta charset="utf-8"><title>RTHT-RLT report</title><style>\
body{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}\
table{border-collapse:collapse;margin:1em 0;font-size:90%}td,th{border:1px solid #bbb;\
padding:2px 8px;text-align:left}td.v{text-align:right;font-family:monospace}\
img{max-width:100%}.stop{background:#fff3cd;padding:6px}</style></head><body>
<h1>RTHT-RLT test report</h1>
<p>Generated $created from: $bags</p>
$runs_stop
<h2>Comparisons</h2><table><tr><th>comparison</th><th>signal</th>\
<th>amplitude deviation %</th><th>NRMSE %</th><th>correlation %</th><th>steps</th></tr>
$comparisons
</table>
$runs
<h2>Figures</h2>
$figures
<h2>Definitions</h2><table>
$definitions
</table></body></html>""")
#: One metric: its dotted key in metrics.json and its exact JSON value ride on the cell.
CELL = Template('<td class="v" data-key="$key" data-value="$value">$shown</td>')
COMPARISON_ROW = Template('<tr><td>$name</td><td>$signal</td>$cells$steps</tr>')
RUN_TABLE = Template('<h2>Run $label</h2><table><tr><th>metric</th><th>value</th></tr>\n$rows\n</table>')
RUN_ROW = Template('<tr><td>$key</td>$cell</tr>')
FIGURE = Template('<figure><img alt="$name" src="data:image/png;base64,$data"><figcaption>$caption</figcaption>'
                  '</figure>')
DEFINITION = Template('<tr><td>$key</td><td>$text</td></tr>')


def _cell(key: str, value: Any) -> str:
    return CELL.substitute(key=html.escape(key), value=html.escape(repr(value)), shown=_fmt(value))


def _stop_lines(m: dict[str, Any]) -> list[str]:
    out = []
    for label, run in m['runs'].items():
        out.append(f'<p class="stop"><b>{html.escape(label)}</b>: {html.escape(run["stop"])}</p>')
        nm = run.get('numerical_model') or {}
        if nm.get('model'):
            out.append(f'<p><b>{html.escape(label)}</b> numerical model: {html.escape(nm["model"])} '
                       + (f'<code>{html.escape(Path(nm["model_file"]).name)}</code> ' if nm.get('model_file') else '')
                       + f'(model units {html.escape(nm["model_units"])}; integrator {html.escape(nm["integrator"])})'
                       + ''.join(f'<br>{html.escape(n)}' for n in nm.get('notes', [])) + '</p>')
    return out


def write_html(path: Path, metrics: dict[str, Any], figs: list[tuple[str, str]], out: Path) -> None:
    """One self-contained page (:data:`PAGE`): figures embedded as data URIs, every metric in tables with its
    definition.

    Each metric cell carries ``data-key`` (its dotted path in ``metrics.json``) and ``data-value`` (the exact
    JSON value), so the page can be checked against the JSON file.
    """
    m = clean(metrics)
    comparisons = []
    for name, c in m['comparisons'].items():
        for sig in ('displacement', 'force'):
            cells = ''.join(_cell(f'comparisons.{name}.{sig}.{k}', c[sig][k])
                            for k in ('amplitude_deviation_pct', 'nrmse_pct', 'correlation_pct'))
            steps = CELL.substitute(key=html.escape(f'comparisons.{name}.steps_compared'),
                                    value=html.escape(repr(c['steps_compared'])), shown=str(c['steps_compared']))
            comparisons.append(COMPARISON_ROW.substitute(name=html.escape(name), signal=sig, cells=cells, steps=steps))
    runs = [RUN_TABLE.substitute(label=html.escape(label), rows='\n'.join(
                RUN_ROW.substitute(key=html.escape(key), cell=_cell(f'runs.{label}.{key}', v))
                for key, v in _rows('', run)))
            for label, run in m['runs'].items()]
    figures = [FIGURE.substitute(name=html.escape(name), data=base64.b64encode((out / name).read_bytes()).decode(),
                                 caption=html.escape(caption)) for name, caption in figs]
    definitions = [DEFINITION.substitute(key=html.escape(k), text=html.escape(v)) for k, v in m['definitions'].items()]
    path.write_text(PAGE.substitute(
        created=html.escape(m['report']['created_utc']),
        bags=', '.join(f'<code>{html.escape(b)}</code>' for b in m['report']['bags']),
        runs_stop='\n'.join(_stop_lines(m)), comparisons='\n'.join(comparisons), runs='\n'.join(runs),
        figures='\n'.join(figures), definitions='\n'.join(definitions)))
