"""Refined numerical substructures (MDOF, OpenSees) through the three-process graph and the rlt command."""

import json

import numpy as np
import pytest

from rlt_cli import rlt, run_env


def _histories(folder, method):
    return np.genfromtxt(folder / 'histories' / f'{method}.csv', delimiter=',', names=True)


@pytest.mark.parametrize('case', ['frame-mdof', 'frame-opensees-nonlinear'])
def test_refined_model_through_the_graph_equals_offline(tmp_path, case):
    """The numerical node runs the CR shear building / the OpenSees fibre frame in its own process; the graph's
    histories equal the offline runner's, and the report shows each step's compute time."""
    g = rlt('run', case, '--method', 'rlt', '--duration', '0.6', '--out', str(tmp_path / 'g'), '--quiet',
            env=run_env(RLT_REPORT_FIGURES='1'))  # its compute-time figure is checked
    assert g.returncode == 0, g.stderr
    o = rlt('offline', case, '--method', 'rlt', '--duration', '0.6', '--out', str(tmp_path / 'o'), '--quiet')
    assert o.returncode == 0, o.stderr
    a, b = _histories(tmp_path / 'g', 'rlt'), _histories(tmp_path / 'o', 'rlt')
    assert len(a) == 61
    for col in ('target', 'force'):
        scale = np.max(np.abs(b[col]))
        assert scale > 0 and np.max(np.abs(a[col] - b[col])) <= 1e-9 * scale, col
    rep = json.loads((tmp_path / 'g' / 'report' / 'metrics.json').read_text())
    timing = rep['runs']['rlt']['timing']
    assert 0 < timing['compute_time_mean_s'] <= timing['compute_time_max_s'] < 1.0
    assert (tmp_path / 'g' / 'report' / 'compute_time.png').stat().st_size > 1000
    cfg = json.loads((tmp_path / 'g' / 'params' / 'rlt.run_config.json').read_text())
    assert cfg['numerical_model']['integrator'] in ('cr', 'alpha_os')
    assert cfg['numerical_model']['model'] != 'opensees' or len(cfg['numerical_model']['model_file_sha256']) == 64
    # The reference of the report (from the bag alone) equals the command's.
    m = json.loads((tmp_path / 'g' / 'metrics.json').read_text())
    for sig in ('displacement', 'force'):
        assert rep['comparisons']['rlt_vs_reference'][sig]['nrmse_pct'] == pytest.approx(
            m['comparisons']['rlt_vs_reference'][sig]['nrmse_pct'], rel=1e-9)


def test_opensees_frame_of_the_paper_reproduces_the_sdof_case(tmp_path):
    """frame-opensees (the paper's frame as a 2-D OpenSees frame, alpha-OS) against paper-simulation (SDOF,
    central difference), offline, 5 s of record: the same test to within the two integrators' difference
    (their period errors at Omega = 0.044 differ by Omega^2 / 8 = 2.5e-4)."""
    for case in ('frame-opensees', 'paper-simulation'):
        r = rlt('offline', case, '--method', 'rlt', '--duration', '5', '--out', str(tmp_path / case), '--quiet')
        assert r.returncode == 0, r.stderr
    fr, sd = _histories(tmp_path / 'frame-opensees', 'rlt'), _histories(tmp_path / 'paper-simulation', 'rlt')
    peak = np.max(np.abs(sd['target']))
    assert peak > 1e-3
    assert np.max(np.abs(fr['target'] - sd['target'])) < 0.01 * peak
    assert np.sqrt(np.mean((fr['force'] - sd['force']) ** 2)) < 0.05 * np.sqrt(np.mean(sd['force'] ** 2))


def test_unstable_integrator_is_refused_before_anything_starts(tmp_path):
    r = rlt('run', 'frame-mdof', '--set', 'numerical_node.integrator=central_difference',
            '--set', 'numerical_node.story_stiffness=1.0e+11', '--out', str(tmp_path / 'out'))
    assert r.returncode == 2
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith('rlt: error: ') and ('frame-mdof.yaml: nodes.numerical_node: dt: 0.01 s is above the '
                                                'central-difference stability limit ') in line
    assert 'use integrator cr or alpha_os' in line
    assert not (tmp_path / 'out' / 'bags').exists()
    r = rlt('offline', 'frame-opensees', '--set', 'numerical_node.integrator=central_difference',
            '--out', str(tmp_path / 'out2'))
    assert r.returncode == 2 and 'free DOFs have no mass' in r.stderr.strip().splitlines()[-1]
