"""The stream's plain data (issue 9): setpoint and measurement blocks are built by keyword and refuse a
shape that does not match their count, with the project's own error naming the block."""

import numpy as np
import pytest

from rlt_common.errors import ProtocolError
from rlt_common.stream import Measurements, Phase, Setpoints


def test_a_block_is_built_by_keyword_with_its_flags_off_by_default():
    sp = Setpoints(cycle=3, attempt=1, phase=1, sample_index=40, cycle_sample=0, count=4, command=np.zeros(4))
    assert sp.phase is Phase.RESET and not (sp.held or sp.end_of_cycle or sp.end_of_test or sp.aborted)
    with pytest.raises(TypeError):
        Setpoints(3, 1, Phase.LOAD, 40, 0, 4, np.zeros(4))  # positional: three booleans in a row are no more
    held = Setpoints(cycle=3, attempt=1, phase=Phase.WAIT, sample_index=44, cycle_sample=4, count=500, held=True,
                     command=np.array([0.0]))
    m = Measurements(setpoints=held, displacement=np.zeros(1), velocity=np.zeros(1), force=np.zeros(1))
    assert m.underruns == 0 and m.setpoints.count == 500


@pytest.mark.parametrize('kw, message', [
    (dict(count=4, command=np.zeros(3)), r'command has shape \(3,\), expected \(4,\) for a streamed block of 4 '
                                         r'samples \(sample 40\)'),
    (dict(count=4, held=True, command=np.zeros(4)), r'expected \(1,\) for a held block of 4 samples'),
    (dict(count=2, command=np.zeros((2, 1))), r'shape \(2, 1\), expected \(2,\)'),
    (dict(count=0, command=np.zeros(0)), 'count must be >= 1, got 0'),
    (dict(count=1, command=np.zeros(1), phase=7), 'no phase 7'),
])
def test_a_block_of_the_wrong_shape_is_refused_naming_it(kw, message):
    base = dict(cycle=3, attempt=1, phase=Phase.LOAD, sample_index=40, cycle_sample=0)
    with pytest.raises(ProtocolError, match=message):
        Setpoints(**{**base, **kw})


def test_measurements_must_answer_every_command_of_their_block():
    sp = Setpoints(cycle=1, attempt=1, phase=Phase.LOAD, sample_index=7, cycle_sample=7, count=3,
                   command=np.zeros(3))
    with pytest.raises(ProtocolError, match=r'force has shape \(2,\), expected \(3,\) .*block at sample 7'):
        Measurements(setpoints=sp, displacement=np.zeros(3), velocity=np.zeros(3), force=np.zeros(2))
