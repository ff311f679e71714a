"""What one short graph run costs: wall time and CPU of ``rlt run`` (every process of the run), and the start-up
imports of each node, for this tree and optionally a baseline checkout, side by side in one run (not a test).

    .venv/bin/python bench/run_cost.py [--baseline DIR] [--repeats 3] [--duration 1]

Each repeat runs ``rlt run paper-simulation --method rlt --duration D`` (100 steps by default: the size of most of
the test suite's runs) with this tree's report figures on (``RLT_REPORT_FIGURES=1``, what a user gets) and off
(``0``, what the suite's runs do), and the baseline's (figures on, its only mode), alternately, so drift of the
machine falls on all alike. CPU is user + system time of the finished processes (``RUSAGE_CHILDREN``). The node
imports are each node module imported in a fresh interpreter (``python -c 'import MODULE'``), CPU likewise.

Prints medians and the ratios to the baseline.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NODES = ('rlt_numerical.numerical_node', 'rlt_restart_module.restart_node', 'rlt_actuator_sim.actuator_node',
         'rlt_recorder.recorder_node')


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _env(tree: Path, figures: str | None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ('ROS_DOMAIN_ID', 'RLT_REPORT_FIGURES', 'PYTHONPATH',
                                                            'AMENT_PREFIX_PATH', 'LD_LIBRARY_PATH')}
    if figures is not None:
        env['RLT_REPORT_FIGURES'] = figures
    return env


def _run(tree: Path, figures: str | None, duration: float, out: Path) -> tuple[float, float]:
    cpu0, t0 = _children_cpu(), time.monotonic()
    p = subprocess.run([str(tree / '.venv' / 'bin' / 'rlt'), 'run', 'paper-simulation', '--method', 'rlt',
                        '--duration', str(duration), '--out', str(out), '--quiet'], capture_output=True, text=True,
                       env=_env(tree, figures), timeout=600)
    if p.returncode != 0:
        raise SystemExit(f'{tree}: rlt run failed: {p.stderr[-2000:]}')
    return time.monotonic() - t0, _children_cpu() - cpu0


def _import_cpu(tree: Path, module: str) -> float:
    cmd = f'source {tree}/scripts/env.sh && exec {tree}/.venv/bin/python -c "import {module}"'
    cpu0 = _children_cpu()
    subprocess.run(['bash', '-c', cmd], check=True, env=_env(tree, None), capture_output=True)
    return _children_cpu() - cpu0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--baseline', type=Path, help='another checkout, set up (bash scripts/setup.sh)')
    ap.add_argument('--repeats', type=int, default=3)
    ap.add_argument('--duration', type=float, default=1.0, help='seconds of the record (100 steps per second)')
    a = ap.parse_args()
    kinds: list[tuple[str, Path, str | None]] = [('this, figures', ROOT, '1'), ('this, no figures', ROOT, '0')]
    if a.baseline:
        kinds.insert(0, ('baseline', a.baseline.resolve(), None))
    runs: dict[str, list[tuple[float, float]]] = {k: [] for k, _t, _f in kinds}
    imports: dict[tuple[str, str], list[float]] = {}
    with tempfile.TemporaryDirectory(prefix='rlt-run-cost-') as tmp:
        for i in range(a.repeats):
            for label, tree, figures in kinds:
                runs[label].append(_run(tree, figures, a.duration, Path(tmp) / f'{i}-{label[:4]}-{figures}'))
                if figures != '0':
                    for m in NODES:
                        imports.setdefault((label.split(',')[0], m), []).append(_import_cpu(tree, m))
    print(f'rlt run paper-simulation --method rlt --duration {a.duration:g} ({a.repeats} repeats, medians)')
    print(f'{"":18s} {"wall s":>7s} {"CPU s":>7s}')
    base = runs.get('baseline')
    for label, _tree, _f in kinds:
        wall = statistics.median(w for w, _c in runs[label])
        cpu = statistics.median(c for _w, c in runs[label])
        ratio = ''
        if base and label != 'baseline':
            ratio = (f'   x{wall / statistics.median(w for w, _c in base):.2f} wall, '
                     f'x{cpu / statistics.median(c for _w, c in base):.2f} CPU of the baseline')
        print(f'{label:18s} {wall:7.2f} {cpu:7.2f}{ratio}')
    print('\nnode start-up imports (CPU s, medians)')
    trees = sorted({t for t, _m in imports}, key=lambda t: t != 'baseline')
    print(f'{"module":36s} ' + ' '.join(f'{t:>9s}' for t in trees))
    for m in NODES:
        print(f'{m:36s} ' + ' '.join(f'{statistics.median(imports[(t, m)]):9.2f}' for t in trees))
    return 0


if __name__ == '__main__':
    sys.exit(main())
