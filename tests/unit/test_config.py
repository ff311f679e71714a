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
