"""Benchmark: a numerical model too slow for real time, tested in real time with windowed restarts (not a test).

    .venv/bin/python bench/slow_model.py [--duration 1.5] [--elements 24] [--fibres 500,1000] [--skip-run] [--save FILE]

The point of restart loading: the numerical model may take longer than a cycle. Here the nonlinear OpenSees
frame (``models/steel_frame_3story.py``: fibre sections of Steel02, AlphaOS) is made heavier by meshing every
member into ``--elements`` displacement-based elements with 10 Lobatto points and ``--fibres`` fibres per flange
and web, until one step of the hybrid coupling saturates a core for longer than a windowed cycle's load and
reset (0.5-s run-up + 0.5-s window + 0.5-s smooth reset = 1.5 s).

1. The per-step compute time of the light (shipped) and the heavy frame, in this process.
2. Side by side, one after the other, ``rlt run CASE --method rlt-window --clock realtime`` of the light and the
   heavy frame: the case is ``frame-opensees-nonlinear`` with the real-time stream of ``paper-experiment``
   (10-ms stream period, 0.75-s lead) and its ``rlt-window`` run (W 0.5 s, 0.5-s run-up, checks every 100th
   windowed cycle, smooth 0.5-s reset, 0.2-s settle, no fixed period); targets are published when really
   computed (no emulated delay). Printed: steps, the model's compute time per step, underruns, the playback
   clock's lateness p99 and max, the stream thread's p99, test time and the time the specimen waited at rest
   for its targets, the forces' repeatability, and the ratios heavy / light.

Targets: 0 underruns with the heavy model; its playback p99 within 2x of the light model's.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
RLT = REPO / '.venv' / 'bin' / 'rlt'
CASES = REPO / 'ros2_ws' / 'src' / 'rlt_bringup' / 'cases'
FRAME = REPO / 'ros2_ws' / 'src' / 'rlt_numerical' / 'models' / 'steel_frame_3story.py'


def heavy_frame(path: Path, elements: int, flange: int, web: int) -> Path:
    """The shipped frame with a finer mesh and more fibres, written to ``path``."""
    src = FRAME.read_text()
    for old, new in (('ELEMENTS_PER_MEMBER = 1', f'ELEMENTS_PER_MEMBER = {elements}'),
                     ('N_FIBRES_FLANGE, N_FIBRES_WEB = 4, 8', f'N_FIBRES_FLANGE, N_FIBRES_WEB = {flange}, {web}'),
                     ('INTEGRATION_POINTS = 5', 'INTEGRATION_POINTS = 10')):
        if old not in src:
            raise SystemExit(f'{FRAME}: no {old!r} to change')
        src = src.replace(old, new)
    path.write_text(src)
    return path


def step_times(model: Path, steps: int) -> tuple[float, float]:
    """Mean and max wall time (s) of the hybrid coupling's steps, the paper's damper closing the loop."""
    from rlt_numerical.ground_motion import load_ground_motion
    from rlt_numerical.opensees_model import OpenSeesIntegrator
    gm = load_ground_motion('package://rlt_numerical/ground_motions/RSN6_IMPVALL.I_I-ELC180.AT2', dt=0.01,
                            target_pga=3.0, duration=steps * 0.01 + 0.02)
    integ = OpenSeesIntegrator(model, 'alpha_os', 0.01, gm.acceleration)
    integ.start()
    times = []
    for _ in range(steps):
        v = integ.target_velocity
        t = time.perf_counter()
        integ.step(4000.0 * math.copysign(abs(v) ** 0.5, v))
        times.append(time.perf_counter() - t)
    return float(np.mean(times)), float(np.max(times))


def case_file(path: Path, name: str, model: Path) -> Path:
    """frame-opensees-nonlinear in real time with paper-experiment's stream and its rlt-window run."""
    case = yaml.safe_load((CASES / 'frame-opensees-nonlinear.yaml').read_text())
    exp = yaml.safe_load((CASES / 'paper-experiment.yaml').read_text())
    case['name'], case['clock'] = name, 'realtime'
    case.pop('methods', None)
    num = case['nodes']['numerical_node']['ros__parameters']
    num.update(model_file=str(model), compute_delay=0.0)
    rs = case['nodes']['restart_node']['ros__parameters']
    ers = exp['nodes']['restart_node']['ros__parameters']
    for key in ('stream_period', 'stream_lead', 'hold_lead'):
        rs[key] = ers[key]
    for key in ('block_size', 'stream_window'):
        rs.pop(key, None)
    act = case['nodes']['actuator_node']['ros__parameters']
    eact = exp['nodes']['actuator_node']['ros__parameters']
    for key in ('buffer_depth', 'starvation_limit', 'abort_velocity', 'abort_acceleration'):
        act[key] = eact[key]
    case['runs'] = {'rlt-window': exp['runs']['rlt-window']}
    path.write_text(yaml.safe_dump(case, sort_keys=False))
    return path


def run(case: Path, out: Path, duration: float) -> tuple[dict, float]:
    t = time.perf_counter()
    r = subprocess.run([str(RLT), 'run', str(case), '--method', 'rlt-window', '--duration', str(duration),
                        '--out', str(out), '--quiet'], capture_output=True, text=True)
    wall = time.perf_counter() - t
    if r.returncode != 0:
        raise SystemExit(f'rlt run {case.name} failed (exit {r.returncode}):\n{r.stderr[-3000:]}')
    return json.loads((out / 'report' / 'metrics.json').read_text())['runs']['rlt-window'], wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=1.5, help='s of the record (default 1.5: 150 steps)')
    ap.add_argument('--elements', type=int, default=24, help='elements per member of the heavy frame')
    ap.add_argument('--fibres', default='500,1000', help='fibres per flange, per web of the heavy frame')
    ap.add_argument('--skip-run', action='store_true', help='only the per-step compute times')
    ap.add_argument('--save', default='slow_model_metrics.json', help='where the two runs\' metrics go (JSON)')
    args = ap.parse_args()
    flange, web = (int(x) for x in args.fibres.split(','))
    with tempfile.TemporaryDirectory(prefix='rlt-slow-model-') as tmp_:
        tmp = Path(tmp_)
        heavy = heavy_frame(tmp / 'steel_frame_heavy.py', args.elements, flange, web)
        print('1. Per-step compute time of the hybrid coupling (AlphaOS, 10 steps, El Centro at 3 m/s^2)')
        steps = {}
        for label, model in (('light', FRAME), ('heavy', heavy)):
            mean, mx = step_times(model, 10)
            steps[label] = mean
            print(f'  {label:6s} {model.name:24s} mean {mean * 1e3:9.2f} ms, max {mx * 1e3:9.2f} ms', flush=True)
        print(f'  heavy frame: {args.elements} elements per member, {flange}/{web} fibres per flange/web, '
              f'10 integration points; a windowed cycle loads and resets in 1.5 s')
        if args.skip_run:
            return
        print(f'\n2. rlt-window in real time, {args.duration:g} s of the record, light then heavy frame')
        rows = {}
        for label, model in (('light', FRAME), ('heavy', heavy)):
            case = case_file(tmp / f'{label}.yaml', f'slow-model-{label}', model)
            rows[label] = run(case, tmp / label, args.duration)
            print(f'  done: {label} in {rows[label][1]:.0f} s wall (run, reference, report)', flush=True)
        saved = Path(args.save)
        saved.write_text(json.dumps({k: v[0] for k, v in rows.items()}, indent=1, default=str))
        print(f'  metrics of both runs: {saved}')
        print(f'{"model":6s} {"steps":>5s} {"compute ms":>11s} {"underruns":>9s} {"playback p99 ms":>15s} '
              f'{"max ms":>7s} {"stream p99 ms":>13s} {"test s":>7s} {"waiting s":>9s} {"max rep. err":>12s} '
              f'{"ended":>9s}')
        for label, (m, _wall) in rows.items():
            rt, tm = m['realtime'], m['timing']
            pb, st = rt['playback'], rt['stream']
            print(f'{label:6s} {int(m["completed_steps"]):5d} {tm["compute_time_mean_s"] * 1e3:11.1f} '
                  f'{int(pb["underruns"]):9d} {pb["lateness_p99_s"] * 1e3:15.3f} {pb["lateness_max_s"] * 1e3:7.2f} '
                  f'{st["lateness_p99_s"] * 1e3:13.3f} {tm["test_duration_s"]:7.1f} '
                  f'{tm["time_lost_waiting_s"]:9.1f} {m["repeatability"]["max_error"]:12.4g} '
                  f'{str(m["ended"]):>9s}')
        light, heavy_m = rows['light'][0], rows['heavy'][0]
        ratio = heavy_m['realtime']['playback']['lateness_p99_s'] / light['realtime']['playback']['lateness_p99_s']
        per_step = heavy_m['timing']['compute_time_mean_s'] / light['timing']['compute_time_mean_s']
        print(f'heavy / light: compute per step {per_step:.0f}x, '
              f'playback p99 {ratio:.2f}x (target <= 2), underruns {int(heavy_m["realtime"]["playback"]["underruns"])} '
              f'(target 0), test time {heavy_m["timing"]["test_duration_s"] / light["timing"]["test_duration_s"]:.2f}x')


if __name__ == '__main__':
    main()
