"""Ground-motion readers: AT2 header and units, NPTS checks, two-column files, scaling and cutting."""

import hashlib

import numpy as np
import pytest

from rlt_common.errors import GroundMotionError
from rlt_numerical.ground_motion import STANDARD_GRAVITY, load_ground_motion, read_at2

SHIPPED_SHA256 = '8d790c830a2b69b07eb953770316ddc8432f247624f0d1ea027ab2c56bbc166d'


def write_at2(path, values, npts=None, units='ACCELERATION TIME SERIES IN UNITS OF G', dt='.0100'):
    npts = len(values) if npts is None else npts
    lines = ['PEER NGA STRONG MOTION DATABASE RECORD', 'Test event', units, f'NPTS=   {npts}, DT=   {dt} SEC']
    for i in range(0, len(values), 5):
        lines.append(' '.join(f'{v:.7E}' for v in values[i:i + 5]))
    path.write_text('\n'.join(lines) + '\n')
    return path


def test_shipped_el_centro_record(record_file):
    assert hashlib.sha256(record_file.read_bytes()).hexdigest() == SHIPPED_SHA256
    gm = read_at2(record_file)
    assert len(gm.acceleration) == 5372 and gm.dt == pytest.approx(0.01)
    assert gm.pga / STANDARD_GRAVITY == pytest.approx(0.281, abs=0.0015)  # PEER: PGA 0.281 g


def test_paper_scaling_and_cut(record_file):
    gm = load_ground_motion(str(record_file), dt=0.01, target_pga=0.30, duration=37.0)
    assert len(gm.acceleration) == 3700
    assert np.max(np.abs(gm.acceleration)) == pytest.approx(0.30, rel=1e-12)


def test_units_and_resampling(tmp_path):
    p = write_at2(tmp_path / 'a.AT2', [0.0, 1.0, 2.0, 3.0, 4.0], units='ACCELERATION IN CM/S2')
    gm = load_ground_motion(str(p), dt=0.005)
    assert gm.acceleration[:3] == pytest.approx([0.0, 0.005, 0.01])


def test_npts_mismatch_and_truncation(tmp_path):
    p = write_at2(tmp_path / 't.AT2', [0.1] * 7, npts=10)
    with pytest.raises(GroundMotionError, match=r't\.AT2: truncated file: header says NPTS=10, found 7'):
        read_at2(p)
    p = write_at2(tmp_path / 'x.AT2', [0.1] * 12, npts=10)
    with pytest.raises(GroundMotionError, match='extra values'):
        read_at2(p)


def test_malformed_files(tmp_path):
    with pytest.raises(GroundMotionError, match='file not found'):
        read_at2(tmp_path / 'missing.AT2')
    (tmp_path / 'h.AT2').write_text('only\nthree\nlines\n')
    with pytest.raises(GroundMotionError, match='header needs 4 lines'):
        read_at2(tmp_path / 'h.AT2')
    p = write_at2(tmp_path / 'u.AT2', [0.1] * 5, units='ACCELERATION IN FURLONGS')
    with pytest.raises(GroundMotionError, match='no known units'):
        read_at2(p)
    p = write_at2(tmp_path / 'n.AT2', [0.1] * 5)
    p.write_text(p.read_text().replace('1.0000000E-01', 'abc', 1))
    with pytest.raises(GroundMotionError, match="line 5: 'abc' is not a number"):
        read_at2(p)


def test_two_column_file(tmp_path):
    p = tmp_path / 'gm.txt'
    p.write_text('# t a\n0.0 0.0\n0.01 0.1\n0.02 -0.2\n0.03 0.05\n')
    gm = load_ground_motion(str(p), units='g', dt=0.01, target_pga=1.0)
    assert gm.acceleration == pytest.approx([0.0, 0.5, -1.0, 0.25])
    with pytest.raises(GroundMotionError, match='set ground_motion_units'):
        load_ground_motion(str(p), units='auto', dt=0.01)
    p.write_text('0.0 0.0\n0.01 0.1\n0.03 0.2\n')
    with pytest.raises(GroundMotionError, match='not uniformly'):
        load_ground_motion(str(p), units='g', dt=0.01)
