"""Parameter specs, node YAML files and case validation: bad input gets one line naming the problem."""

from pathlib import Path

import pytest
import yaml

from rlt_bringup.case import NODE_SPECS, load_case
from rlt_common.errors import ConfigError, GroundMotionError
from rlt_common.params import defaults
from rlt_common.timebase import samples_per_step
from rlt_recorder.params import PARAMETERS as RECORDER_PARAMETERS

SRC = Path(__file__).resolve().parents[2] / 'ros2_ws' / 'src'
YAMLS = {'numerical_node': SRC / 'rlt_numerical/config/numerical_node.yaml',
         'restart_node': SRC / 'rlt_restart_module/config/restart_node.yaml',
         'actuator_node': SRC / 'rlt_actuator_sim/config/actuator_node.yaml',
         'recorder_node': SRC / 'rlt_recorder/config/recorder_node.yaml'}
SPECS = dict(NODE_SPECS, recorder_node=RECORDER_PARAMETERS)


@pytest.mark.parametrize('node', sorted(YAMLS))
def test_node_yaml_matches_declared_defaults(node):
    data = yaml.safe_load(YAMLS[node].read_text())
    assert data[node]['ros__parameters'] == defaults(SPECS[node])
    assert all(s.description and s.type in (bool, int, float, str) for s in SPECS[node])


def write_case(tmp_path, mutate):
    data = yaml.safe_load((SRC / 'rlt_bringup/cases/paper-simulation.yaml').read_text())
    mutate(data)
    p = tmp_path / 'case.yaml'
    p.write_text(yaml.safe_dump(data))
    return p


def test_paper_case_is_valid():
    rc = load_case(str(SRC / 'rlt_bringup/cases/paper-simulation.yaml')).run_config('rlt')
    assert rc.restart['cycle_period'] == 38.0 and len(rc.ground_motion().acceleration) == 3700


@pytest.mark.parametrize('node,key,value,match', [
    ('numerical_node', 'mass', 0.0, r'nodes\.numerical_node: mass: must be > 0'),
    ('numerical_node', 'stiffness', -3.0, 'stiffness: must be > 0'),
    ('numerical_node', 'dt', 0.0, r'dt: must be > 0'),
    ('numerical_node', 'dt', 0.0105, 'not a whole multiple of the 0.001 s sample period'),
    ('restart_node', 'cycle_period', 20.0, 'cycle_period: 20.0 s is shorter than the last cycle'),
    ('numerical_node', 'ground_motion_file', 'nope.AT2', 'nope.AT2: file not found'),
    ('numerical_node', 'massy', 1.0, 'massy: unknown parameter'),
    ('restart_node', 'reset_profile', 'cubic', "reset_profile: 'cubic' is not one of quadratic"),
])
def test_bad_case_values_are_refused_with_one_line(tmp_path, node, key, value, match):
    def mutate(d):
        d['nodes'][node]['ros__parameters'][key] = value
        if key == 'dt':
            d['nodes']['restart_node']['ros__parameters']['dt'] = value
    p = write_case(tmp_path, mutate)
    with pytest.raises((ConfigError, GroundMotionError), match=match) as exc:
        load_case(str(p)).run_config('rlt')
    assert '\n' not in str(exc.value)


def test_invalid_yaml(tmp_path):
    p = tmp_path / 'bad.yaml'
    p.write_text('nodes: [unclosed\n')
    with pytest.raises(ConfigError, match='bad.yaml: line'):
        load_case(str(p))


def test_samples_per_step():
    assert samples_per_step(0.01, 0.001) == 10
    with pytest.raises(ConfigError, match='whole multiple'):
        samples_per_step(0.0015, 0.001)


def test_paper_experiment_case_has_the_papers_three_runs():
    case = load_case(str(SRC / 'rlt_bringup/cases/paper-experiment.yaml'))
    # the paper's three, restart loading from a window (issue 10), and the window with compensation (issue 12)
    assert list(case.runs) == ['rlt-1', 'rlt-2', 'rtht', 'rlt-window', 'rlt-best'] and case.clock == 'realtime'
    best = case.run_config('rlt-best')
    assert (best.restart['compensation'], best.restart['restart_window'], best.restart['identify_every']) == \
        ('ilc', 0.5, 10)
    r1, r2, rt = (case.run_config(r) for r in ('rlt-1', 'rlt-2', 'rtht'))
    assert (r1.label, r1.method, r1.restart['cycle_period']) == ('rlt-1', 'rlt', 7.0)
    assert (r2.label, r2.method, r2.restart['cycle_period']) == ('rlt-2', 'rlt', 8.0)
    assert (rt.method, rt.numerical['compute_delay'], rt.restart['hold_lead']) == ('rtht', 0.0, 0.01)
    steps = len(r1.ground_motion().acceleration)
    assert steps == 600 and max(abs(r1.ground_motion().acceleration)) == pytest.approx(0.30, rel=1e-12)
    # 600 cycles of the fixed period: the paper's 4200 s and 4800 s.
    assert steps * r1.restart['cycle_period'] == 4200.0 and steps * r2.restart['cycle_period'] == 4800.0
    # The lead plus the emulated computation fits in the reset: every cycle keeps its period in real time.
    assert r1.restart['stream_lead'] + r1.numerical['compute_delay'] < r1.restart['reset_duration']
    assert r1.restart['stream_lead'] + r1.restart['stream_period'] <= r1.actuator['buffer_depth']
    n = r1.numerical
    assert n['damping'] / (2 * (n['stiffness'] * n['mass']) ** 0.5) == pytest.approx(0.020, abs=5e-4)
    assert case.run_config('rlt-1', clock='accelerated').clock == 'accelerated'


def test_command_line_settings_apply_last_and_are_checked():
    from rlt_bringup.case import parse_settings
    case = load_case(str(SRC / 'rlt_bringup/cases/paper-experiment.yaml'))
    s = parse_settings(['restart_node.stream_lead=0.5', 'actuator_node.buffer_depth=0.6'])
    assert s == {'restart_node': {'stream_lead': 0.5}, 'actuator_node': {'buffer_depth': 0.6}}
    rc = case.run_config('rlt-2', settings=s)
    assert rc.restart['stream_lead'] == 0.5 and rc.restart['cycle_period'] == 8.0
    with pytest.raises(ConfigError, match=r"stream_lead: 0\.95 s plus one stream_period \(0\.01 s\) exceeds the "
                                          r"actuator's buffer_depth 0\.6 s"):
        case.run_config('rlt-1', settings=parse_settings(['restart_node.stream_lead=0.95',
                                                          'actuator_node.buffer_depth=0.6']))
    with pytest.raises(ConfigError, match='--set: restart_node: expected NODE.PARAM=VALUE'):
        parse_settings(['restart_node'])
    with pytest.raises(ConfigError, match=r'stream_lead: must be > 0\.0 s'):
        case.run_config('rlt-1', settings=parse_settings(['restart_node.stream_lead=-1']))
    with pytest.raises(ConfigError, match="unknown run 'rlt-3' \\(known: rlt-1, rlt-2, rtht, rlt-window, rlt-best, rlt, rtht\\)"):
        case.run_config('rlt-3')


def test_bad_run_definitions_are_refused(tmp_path):
    p = write_case(tmp_path, lambda d: d.update(runs={'a': {'method': 'pseudo'}}))
    with pytest.raises(ConfigError, match=r"runs\.a\.method: must be one of rlt, rtht, got 'pseudo'"):
        load_case(str(p))
    p = write_case(tmp_path, lambda d: d.update(runs={'a': {'method': 'rlt', 'period': 7}}))
    with pytest.raises(ConfigError, match=r"runs\.a: unknown key 'period'"):
        load_case(str(p))


def test_progress_line_gives_an_eta_and_the_playback_figures():
    from rlt_bringup.graph import progress_line
    line = progress_line('rlt-1', 60, 600, 420.0, {'actuator_node: playback': {
        'underruns': '0', 'buffer_level_min_samples': '512', 'lateness_p99_s': '0.0521'}}, period=7.0)
    assert line == ('rlt: rlt-1 step 60/600 (10.0 %)  elapsed 0:07:00  ETA 1:03:00  underruns 0  buffer min 512 '
                    'samples  playback p99 52.10 ms')
    assert progress_line('rlt', 0, 10, 1.0, {}).endswith('ETA --:--:--')


@pytest.mark.parametrize('name, model, integrator', [('frame-mdof', 'shear_building', 'cr'),
                                                     ('frame-opensees', 'opensees', 'alpha_os'),
                                                     ('frame-opensees-nonlinear', 'opensees', 'alpha_os')])
def test_refined_model_cases_are_valid(name, model, integrator):
    case = load_case(str(SRC / f'rlt_bringup/cases/{name}.yaml'))
    for method in ('rlt', 'rtht'):
        rc = case.run_config(method)
        assert (rc.numerical['model'], rc.numerical['integrator']) == (model, integrator)
        assert rc.numerical['dt'] == rc.restart['dt'] == 0.01 and len(rc.ground_motion().acceleration) == 3700
        integ = rc.substructure()
        assert integ.total_steps == 3700
    if name == 'frame-mdof':
        desc = integ.describe()
        assert desc['dofs'] == 5 and desc['integrator'] == 'cr'


def test_model_file_relative_to_the_case_and_errors_name_it(tmp_path):
    import numpy as np
    np.savez(tmp_path / 'two.npz', M=np.diag([1.0e5, 1.0e5]), K=np.array([[4.0e7, -2.0e7], [-2.0e7, 2.0e7]]))
    src = (SRC / 'rlt_bringup/cases/frame-mdof.yaml').read_text()
    case = tmp_path / 'c.yaml'
    case.write_text(src.replace('model: shear_building', 'model: matrices\n      model_file: two.npz'))
    rc = load_case(str(case)).run_config('rlt')
    assert rc.numerical['model_file'] == str(tmp_path / 'two.npz')  # absolute for the node processes
    assert rc.substructure().describe()['dofs'] == 2
    case.write_text(src.replace('model: shear_building', 'model: matrices\n      model_file: none.npz'))
    with pytest.raises(ConfigError, match=f'{tmp_path / "none.npz"}: model file not found'):
        load_case(str(case)).run_config('rlt')
    case.write_text(src.replace('model: shear_building', 'model: matrices'))
    with pytest.raises(ConfigError, match=r'c\.yaml: nodes\.numerical_node: model_file: model matrices needs a model_file'):
        load_case(str(case)).run_config('rlt')
    case.write_text(src.replace('integrator: cr ', 'integrator: newmark '))
    with pytest.raises(ConfigError, match="integrator: 'newmark' is not one of central_difference, cr, alpha_os"):
        load_case(str(case)).run_config('rlt')
