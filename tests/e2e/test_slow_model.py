"""A numerical model whose step holds Python's GIL for longer than the heartbeat timeout (OpenSeesPy does, so its
node's heartbeat thread cannot run while it steps): the node announces the silence first (step_timeout), the
restart node waits for the target at rest, as the method intends, and still finds a node silent beyond it."""

import json
from pathlib import Path

import pytest

from rlt_cli import rlt

FRAME = Path(__file__).resolve().parents[2] / 'ros2_ws/src/rlt_numerical/models/steel_frame_3story.py'


def _heavy_frame(path: Path) -> Path:
    """The shipped fibre frame, 8 elements per member, 1000/2000 fibres per flange/web: about 1 s per step."""
    src = FRAME.read_text()
    for old, new in (('ELEMENTS_PER_MEMBER = 1', 'ELEMENTS_PER_MEMBER = 8'),
                     ('N_FIBRES_FLANGE, N_FIBRES_WEB = 4, 8', 'N_FIBRES_FLANGE, N_FIBRES_WEB = 1000, 2000'),
                     ('INTEGRATION_POINTS = 5', 'INTEGRATION_POINTS = 10')):
        assert old in src, old
        src = src.replace(old, new)
    path.write_text(src)
    return path


@pytest.mark.slow
def test_a_model_silent_while_it_steps_is_waited_for_within_step_timeout(tmp_path):
    model = _heavy_frame(tmp_path / 'heavy_frame.py')
    args = ('frame-opensees-nonlinear', '--method', 'rlt', '--duration', '0.03', '--quiet',
            '--set', f'numerical_node.model_file={model}', '--set', 'numerical_node.delay_includes_compute=true',
            '--set', 'restart_node.heartbeat_timeout=0.3')
    g = rlt('run', *args, '--out', str(tmp_path / 'g'))
    assert g.returncode == 0, g.stderr
    run = json.loads((tmp_path / 'g' / 'report' / 'metrics.json').read_text())['runs']['rlt']
    assert run['ended'] == 'finished' and run['completed_steps'] == 3
    # the premise: each step kept the numerical node silent longer than the restart node's heartbeat_timeout
    assert run['timing']['compute_time_mean_s'] > 0.45, run['timing']
    # announcing nothing, the same silence is a lost node: the test stops at rest
    b = rlt('run', *args, '--set', 'numerical_node.step_timeout=0', '--out', str(tmp_path / 'b'))
    assert b.returncode != 0
    assert 'numerical_node lost: no heartbeat for' in b.stderr and '(heartbeat_timeout 0.3 s' in b.stderr, b.stderr
    assert 'at rest' in b.stderr
