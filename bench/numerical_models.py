"""Benchmark: the refined numerical substructures (issue 6).

    source scripts/env.sh && python bench/numerical_models.py [--skip-run] [--duration S]

1. Per-step compute time of the MDOF backend against the number of DOFs (10 ... 30 000), for the CR,
   alpha-OS and central-difference integrators, on two sparsity patterns: a shear building (tridiagonal)
   and a 3-D lattice of springs (the pattern of a 3-D finite-element mesh, where the LU factors fill in).
2. Per-step compute time of the shipped OpenSees examples (the hybrid coupling with the damper model).
3. A full RTHT-RLT run through the three-process graph of the 27 000-DOF lattice (30 x 30 x 30, CR),
   whose steps take far longer than dt = 10 ms, with the targets available only once really computed
   (``delay_includes_compute``, no emulated delay, no fixed period), against the same run of the fast
   5-story shear building, and the conventional RTHT of the slow model: accuracy against each model's
   own pure-numerical reference, compute time per step, test duration and the test time lost waiting.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RLT = ROOT / '.venv' / 'bin' / 'rlt'
CASES = ROOT / 'ros2_ws' / 'src' / 'rlt_bringup' / 'cases'
MODELS = ROOT / 'ros2_ws' / 'src' / 'rlt_numerical' / 'models'
W1 = math.sqrt(3.2e7 / 1.62e6)  # the paper's frame, rad/s


def _step_times(integ, steps: int) -> tuple[float, float]:
    """Mean and max wall time of ``steps`` lock-step calls (s), the damper model closing the loop."""
    times = []
    integ.start()
    for _ in range(steps):
        t = time.perf_counter()
        integ.step(4000.0 * math.copysign(abs(integ.target_velocity) ** 0.5, integ.target_velocity))
        times.append(time.perf_counter() - t)
    return float(np.mean(times)), float(np.max(times))


def _lattice_dims(n: int) -> tuple[int, int, int]:
    side = max(1, round(n ** (1 / 3)))
    return side, side, max(1, round(n / side ** 2))


def _lattice(nx: int, ny: int, nz: int):
    """A lattice of the paper's total mass whose first mode is near the paper's frame's."""
    from rlt_numerical.models import lattice_model
    n = nx * ny * nz
    m = 1.62e6 / n
    k = m * (W1 / (2 * math.sin(math.pi / (2 * (2 * nz + 1))))) ** 2
    return lattice_model(nx, ny, nz, node_mass=m, spring=k, damping_ratio=0.02)


def scaling() -> None:
    from rlt_common.errors import ConfigError
    from rlt_numerical.integrators import linear_integrator
    from rlt_numerical.models import shear_building, uniform_shear_building_for_mode
    rng = np.random.default_rng(0)
    print('1. MDOF backend: per-step compute time (ms, mean / max over the steps) against DOFs')
    print(f'{"model":28s} {"DOFs":>6s} {"build s":>8s} | {"cr":>15s} | {"alpha_os":>15s} | {"central_difference":>24s}')
    for kind, sizes in (('shear building', (10, 100, 1000, 3000, 10000, 30000)),
                        ('3-D lattice', (8, 125, 1000, 3375, 8000, 27000))):
        for n in sizes:
            t = time.perf_counter()
            if kind == 'shear building':
                mdl = shear_building(*uniform_shear_building_for_mode(W1, 1.62e6, n), damping_ratio=0.02,
                                     rayleigh_modes=(1, 1))
                label = f'{kind} {n} stories'
            else:
                dims = _lattice_dims(n)
                mdl = _lattice(*dims)
                label = f'{kind} {dims[0]}x{dims[1]}x{dims[2]}'
            build = time.perf_counter() - t
            steps = 400 if mdl.n_dof <= 3000 else 60
            ag = 0.3 * rng.standard_normal(steps + 2)
            cells = []
            for name in ('cr', 'alpha_os', 'central_difference'):
                try:
                    mean, mx = _step_times(linear_integrator(name, mdl, 0.01, ag), steps)
                    cells.append(f'{mean * 1e3:7.3f} / {mx * 1e3:7.3f}')
                except ConfigError as exc:
                    lim = exc.problem.split('limit ')[1].split(' s')[0]
                    cells.append(f'refused (dt limit {float(lim) * 1e3:.3g} ms)')
            print(f'{label:28s} {mdl.n_dof:6d} {build:8.2f} | {cells[0]:>15s} | {cells[1]:>15s} | {cells[2]:>24s}')
            sys.stdout.flush()


def opensees() -> None:
    from rlt_numerical.ground_motion import load_ground_motion
    from rlt_numerical.opensees_model import OpenSeesIntegrator
    gm = load_ground_motion('package://rlt_numerical/ground_motions/RSN6_IMPVALL.I_I-ELC180.AT2', dt=0.01,
                            target_pga=3.0, duration=37.0)
    print('\n2. OpenSees examples: per-step time of the hybrid coupling (3700 steps, El Centro at 3 m/s^2)')
    print(f'{"model":26s} {"integrator":18s} {"DOFs":>5s} {"build s":>8s} {"mean ms":>8s} {"max ms":>8s}')
    for model, integ_name in (('sdof_frame.py', 'central_difference'), ('sdof_frame.py', 'alpha_os'),
                              ('paper_frame_2d.py', 'alpha_os'), ('steel_frame_3story.py', 'alpha_os')):
        t = time.perf_counter()
        integ = OpenSeesIntegrator(MODELS / model, integ_name, 0.01, gm.acceleration)
        build = time.perf_counter() - t
        mean, mx = _step_times(integ, integ.total_steps - 1)
        dofs = integ.ops.systemSize()  # equations after the constraints (known once the system is formed)
        print(f'{model:26s} {integ_name:18s} {dofs:5d} {build:8.2f} {mean * 1e3:8.3f} {mx * 1e3:8.3f}')


def _run_case(case: Path, out: Path, method: str, duration: float | None) -> tuple[dict, float]:
    args = ['run', str(case), '--method', method, '--out', str(out), '--quiet']
    if duration:
        args += ['--duration', str(duration)]
    t = time.perf_counter()
    r = subprocess.run([str(RLT), *args], capture_output=True, text=True)
    wall = time.perf_counter() - t
    if r.returncode != 0:
        raise SystemExit(f'rlt run {case.name} --method {method} failed:\n{r.stderr[-3000:]}')
    return json.loads((out / 'report' / 'metrics.json').read_text()), wall


def slow_model_run(duration: float | None) -> None:
    from rlt_numerical.models import save_model_npz
    print('\n3. Full test through the graph: the 27 000-DOF lattice (CR) against the 5-story shear building')
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t = time.perf_counter()
        mdl = _lattice(30, 30, 30)
        save_model_npz(tmp / 'lattice.npz', mdl.mass, mdl.stiffness, mdl.damping, mdl.iota, mdl.b)
        w1 = mdl.eigen('lowest', 1)[0][0]
        print(f'lattice 30x30x30: {mdl.n_dof} DOFs, K nnz {mdl.stiffness.nnz}, first mode {w1:.4f} rad/s '
              f'(paper frame {W1:.4f}), built and saved in {time.perf_counter() - t:.1f} s')
        base = (CASES / 'frame-mdof.yaml').read_text()
        # Targets available when really computed; no emulated delay and no fixed period (a 1-s settle at the
        # initial state after each reset instead, for the actuator to come to rest before the next load), so
        # any waiting for the model shows as test time beyond the fast model's.
        common = base.replace('compute_delay: 0.023', 'compute_delay: 0.0\n      delay_includes_compute: true') \
                     .replace('cycle_period: 38.0', 'cycle_period: 0.0').replace('settle_time: 0.0', 'settle_time: 1.0')
        fast = tmp / 'fast.yaml'
        fast.write_text(common.replace('name: frame-mdof', 'name: bench-fast'))
        slow = tmp / 'slow.yaml'
        slow.write_text(common.replace('name: frame-mdof', 'name: bench-lattice')
                        .replace('model: shear_building', f'model: matrices\n      model_file: {tmp / "lattice.npz"}'))
        rows = []
        # The slow model's two methods in one command: its reference (as slow as a run) is computed once.
        for label, case, method in (('5-story shear building', fast, 'rlt'), ('27 000-DOF lattice', slow, 'all')):
            rep, wall = _run_case(case, tmp / case.stem, method, duration)
            print(f'  done: {label} --method {method} in {wall:.0f} s wall (runs, reference, report)', flush=True)
            for m in (['rlt'] if method == 'rlt' else ['rlt', 'rtht']):
                rows.append((label, m, rep['runs'][m], rep['comparisons'][f'{m}_vs_reference'], wall))
        print(f'{"model":24s} {"method":6s} {"steps":>6s} {"compute mean/max ms":>20s} {"test s":>9s} '
              f'{"waiting s":>9s} {"disp NRMSE %":>12s} {"force NRMSE %":>13s} {"corr. d %":>9s} {"wall s":>7s}')
        for label, method, run, comp, wall in rows:
            tm = run['timing']
            print(f'{label:24s} {method:6s} {run["completed_steps"]:6d} '
                  f'{tm["compute_time_mean_s"] * 1e3:9.2f} / {tm["compute_time_max_s"] * 1e3:7.2f} '
                  f'{tm["test_duration_s"]:9.1f} {tm["time_lost_waiting_s"]:9.2f} '
                  f'{comp["displacement"]["nrmse_pct"]:12.3f} {comp["force"]["nrmse_pct"]:13.3f} '
                  f'{comp["displacement"]["correlation_pct"]:9.3f} {wall:7.0f}')
        fast_t = rows[0][2]['timing']['test_duration_s']
        slow_t = rows[1][2]['timing']['test_duration_s']
        print(f'test time of the slow model beyond the fast one (RTHT-RLT): {slow_t - fast_t:.2f} s of {fast_t:.1f} s '
              f'({100 * (slow_t - fast_t) / fast_t:.3f} %)')
        print('(wall s: the whole command, shared by the runs of one command: node start-up, the runs, the '
              'reference and the report, each of the slow model\'s taking about 3700 x its step time)')


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--skip-run', action='store_true', help='only the per-step tables (1 and 2)')
    ap.add_argument('--only-run', action='store_true', help='only the full run (3)')
    ap.add_argument('--duration', type=float, default=None, help='record length of the full run (default 37 s)')
    args = ap.parse_args()
    if not args.only_run:
        scaling()
        opensees()
    if not args.skip_run:
        slow_model_run(args.duration)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
