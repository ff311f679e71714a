"""Benchmark: the cost of rebuilding a stopped test's state from its bag (``rlt resume``; not a test).

    .venv/bin/python bench/resume.py [--step 3000] [--opensees-step 3000] [--keep DIR]

For each case, a run is stopped by the operator once it has accepted step i (``rlt stop --after-step i``), and
the rebuild is timed the way ``rlt resume`` does it, part by part, in one process:

* **read**: the bag read to its end (every message decoded; the loads of the last cycles kept) and the resume
  point built (``rlt_bringup.resume.prepare``: the checks of the case, the ground motion and the model too);
* **re-integrate**: the numerical substructure stepped with the recorded forces R_1 .. R_i, each target checked
  against the recorded one (``replay_to``, what the numerical node does before its first target);
* **restore**: the restart core put at the point (what the restart node does).

Cases: the paper's (SDOF, central difference) and the nonlinear OpenSees frame (``frame-opensees-nonlinear``:
OpenSees replays its steps). Targets (issue 13): 5 s at step 3000 of the paper case, 30 s for the nonlinear
OpenSees case. The re-integration's share tells whether a periodic full-state checkpoint would pay.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RLT = REPO / '.venv' / 'bin' / 'rlt'


def stopped_run(case: str, step: int, out: Path) -> float:
    """``rlt run CASE`` stopped after ``step`` (the operator's stop); its wall time (s)."""
    duration = (step + 30) * 0.01
    t = time.perf_counter()
    run = subprocess.Popen([str(RLT), 'run', case, '--method', 'rlt', '--duration', f'{duration:.2f}', '--quiet',
                            '--out', str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    while not (out / '.rlt.lock').is_file() or '"domain"' not in (out / '.rlt.lock').read_text():
        if run.poll() is not None:
            sys.exit(f'{case}: the run ended before it claimed a domain: {run.stderr.read() if run.stderr else ""}')
        time.sleep(0.05)
    stop = subprocess.run([str(RLT), 'stop', '--out', str(out), '--after-step', str(step), '--timeout', '60'],
                          capture_output=True, text=True)
    if stop.returncode != 0:
        sys.exit(f'{case}: rlt stop: {stop.stderr.strip()}')
    run.wait()
    return time.perf_counter() - t


def rebuild(out: Path) -> dict[str, float]:
    """The rebuild of ``rlt resume``, part by part (s), and the facts of the point."""
    from rlt_bringup.resume import prepare
    from rlt_numerical.substructure import replay_to
    from rlt_restart_module.core import make_core
    from rlt_restart_module.params import config_from_params
    from rlt_restart_module.resume import restore
    t0 = time.perf_counter()
    prep = prepare(out, None, [], [])
    t1 = time.perf_counter()
    p = prep.point
    d_next = replay_to(prep.rc.substructure(), p.forces, p.targets)
    t2 = time.perf_counter()
    core = make_core('rlt', config_from_params(prep.rc.restart_params), paced=False)
    restore(core, p)  # type: ignore[arg-type]
    t3 = time.perf_counter()
    bag = sum(f.stat().st_size for f in (out / 'bags').rglob('*') if f.is_file())
    return {'step': p.step, 'read_s': t1 - t0, 'reintegrate_s': t2 - t1, 'restore_s': t3 - t2, 'total_s': t3 - t0,
            'bag_mb': bag / 1e6, 'd_next': d_next}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--step', type=int, default=3000, help='the paper case stopped after this step')
    ap.add_argument('--opensees-step', type=int, default=3000, help='the nonlinear OpenSees case stopped after it')
    ap.add_argument('--keep', type=Path, default=None, help='keep the results folders here')
    args = ap.parse_args()
    base = args.keep or Path(tempfile.mkdtemp(prefix='rlt-bench-resume-'))
    base.mkdir(parents=True, exist_ok=True)
    rows = []
    for case, step, target in (('paper-simulation', args.step, 5.0),
                               ('frame-opensees-nonlinear', args.opensees_step, 30.0)):
        out = base / case
        wall = stopped_run(case, step, out)
        r = rebuild(out)
        print(f'{case}: stopped after step {r["step"]} ({wall:.1f} s wall to get there, bag {r["bag_mb"]:.0f} MB): '
              f'rebuild {r["total_s"]:.2f} s = read {r["read_s"]:.2f} s + re-integrate {r["reintegrate_s"]:.3f} s + '
              f'restore {r["restore_s"]:.3f} s; target {target:g} s: {"met" if r["total_s"] <= target else "MISSED"} '
              f'(ratio {r["total_s"] / target:.2f})', flush=True)
        rows.append((case, r))
    for case, r in rows:
        per_step = r['reintegrate_s'] / r['step'] * 1e3
        print(f'{case}: re-integration {per_step:.3f} ms per step: a full-state checkpoint would save at most '
              f'{r["reintegrate_s"]:.2f} s of the {r["total_s"]:.2f} s', flush=True)
    if args.keep is None:
        import shutil
        shutil.rmtree(base, ignore_errors=True)


if __name__ == '__main__':
    main()
