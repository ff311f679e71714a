"""Resuming at an accepted step (rlt resume) without ROS: the restart core restored at a point built from what a
record holds, the substructure re-integrated with the recorded forces, and the continuation equal to the
uninterrupted run, bit for bit, with the deterministic simulated specimen."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rlt_bringup.case import load_case
from rlt_bringup.offline import run_offline
from rlt_common.errors import ResumeError
from rlt_common.resume import ResumePoint
from rlt_common.stream import Phase
from rlt_numerical.substructure import replay_to
from rlt_restart_module.core import make_core
from rlt_restart_module.params import config_from_params
from rlt_restart_module.resume import RecordedLoad, RecordedSteps, refusal, resume_point


@dataclass
class Capture:
    """The loads of every cycle as a bag would hold them: ``{cycle: {attempt: [first, commands, forces]}}``."""

    loads: dict[int, dict[int, list]] = field(default_factory=dict)

    def __call__(self, sp, meas) -> None:
        if sp.phase is not Phase.LOAD or sp.aborted:
            return
        entry = self.loads.setdefault(sp.cycle, {}).setdefault(sp.attempt, [sp.sample_index, [], []])
        entry[1].append(np.asarray(sp.command, dtype=float))
        entry[2].append(np.asarray(meas.force, dtype=float))


def _point(rc, hist, cap: Capture, i: int) -> ResumePoint:
    """The point after step i, from the uninterrupted run's history and its loads (what the bag gives)."""
    core = make_core('rlt', config_from_params(rc.restart_params), paced=False)
    delay = rc.numerical['compute_delay']
    ft = np.asarray(hist.force_test_time[:i + 1], dtype=float)
    checks = {}
    for c in hist.info.get('window', {}).get('check_log', []):
        checks[c['cycle']] = checks.get(c['cycle'], 0) + int(not c['passed'])
    per_window = hist.info.get('window', {}).get('per_step_window_s', [0.0] * i)
    steps = RecordedSteps(np.asarray(hist.target[1:i + 1], dtype=float), ft[:i] + delay, np.asarray(hist.force[1:i + 1]),
                          ft[1:], np.asarray(hist.attempts[1:i + 1]), np.asarray(per_window[:i], dtype=float),
                          np.array([checks.get(k, 0) for k in range(1, i + 1)], dtype=float), np.zeros(i),
                          np.asarray(hist.flagged[1:i + 1]))
    loads = [RecordedLoad(a, first, np.concatenate(c), np.concatenate(f))
             for a, (first, c, f) in sorted(cap.loads[i].items())]
    return resume_point(core, steps, loads, hist.total_steps, 2, 'test')


COLUMNS = ('target', 'force', 'measured_displacement', 'measured_velocity', 'attempts', 'repeatability_error',
           'flagged', 'force_test_time')


def _same_after(a, b, i: int) -> None:
    for name in COLUMNS:
        x, y = np.asarray(getattr(a, name))[i + 1:], np.asarray(getattr(b, name))[i + 1:]
        assert np.array_equal(x, y, equal_nan=True), (name, np.flatnonzero(~((x == y) | (np.isnan(x) & np.isnan(y)))))


@pytest.fixture(scope='module')
def paper():
    rc = load_case('paper-simulation').run_config('rlt', duration=2.0)
    cap = Capture()
    return rc, run_offline(rc, observer=cap), cap


@pytest.mark.parametrize('i', [1, 2, 57, 150, 199])
def test_a_resumed_paper_run_equals_the_uninterrupted_one_bit_for_bit(paper, i):
    rc, full, cap = paper
    point = _point(rc, full, cap, i)
    resumed = run_offline(rc, resume=point)
    assert not resumed.info['aborted'], resumed.info['reason']
    _same_after(full, resumed, i)
    # the point's own steps are the record's, so the whole history is the uninterrupted one's
    assert np.array_equal(full.force[1:i + 1], resumed.force[1:i + 1])


def test_the_resume_point_survives_its_file(paper, tmp_path):
    rc, full, cap = paper
    point = _point(rc, full, cap, 80)
    path = tmp_path / 'p.npz'
    point.write(path)
    back = ResumePoint.read(path)
    assert back.header() == point.header()
    for name in ('targets', 'available_at', 'forces', 'previous_force', 'previous_command'):
        assert np.array_equal(getattr(back, name), getattr(point, name))
    assert not list(tmp_path.glob('.*tmp'))  # written to a temporary name, renamed


@pytest.mark.parametrize('garbage', [b'', b'not a zip', b'PK\x03\x04' + bytes(40)])
def test_a_garbage_resume_file_is_one_line_naming_it(tmp_path, garbage):
    path = tmp_path / 'bad.npz'
    path.write_bytes(garbage)
    with pytest.raises(ResumeError) as exc:
        ResumePoint.read(path)
    assert str(path) in str(exc.value) and '\n' not in str(exc.value)


def test_a_point_that_does_not_fit_is_refused(paper):
    rc, full, cap = paper
    point = _point(rc, full, cap, 20)
    with pytest.raises(ResumeError, match='step 200 cannot be resumed'):
        ResumePoint(**{**_fields(point), 'step': 200, 'targets': np.zeros(200), 'available_at': np.zeros(200),
                       'forces': np.zeros(200)})
    with pytest.raises(ResumeError, match='targets has shape'):
        ResumePoint(**{**_fields(point), 'targets': np.zeros(3)})


def _fields(p: ResumePoint) -> dict:
    return {k: getattr(p, k) for k in p.__dataclass_fields__}


def test_a_load_that_does_not_end_at_the_accepted_force_is_refused(paper):
    rc, full, cap = paper
    core = make_core('rlt', config_from_params(rc.restart_params), paced=False)
    point = _point(rc, full, cap, 30)
    steps = RecordedSteps(*(np.asarray(point.targets),) * 1, point.available_at, point.forces + 1.0,
                          np.zeros(30), np.ones(30), np.zeros(30), np.zeros(30), np.zeros(30), np.zeros(30))
    loads = [RecordedLoad(1, 0, point.previous_command, point.previous_force)]
    with pytest.raises(ResumeError, match='no recorded load of this cycle ends at its force R_30'):
        resume_point(core, steps, loads, full.total_steps, 2, 'bag')


@pytest.mark.parametrize('model, integrator', [
    ('paper-simulation', 'central_difference'), ('paper-simulation', 'cr'), ('paper-simulation', 'alpha_os'),
    ('frame-mdof', 'central_difference'), ('frame-mdof', 'cr'), ('frame-mdof', 'alpha_os'),
    ('frame-opensees', 'alpha_os'),
    ('frame-opensees-nonlinear', 'alpha_os'), ('rc-frame-kip-in', 'alpha_os')])
def test_the_substructure_replays_to_the_same_state_bit_for_bit(model, integrator):
    rc = load_case(model).run_config('rlt', duration=0.6,
                                     settings={'numerical_node': {'integrator': integrator}})
    a = rc.substructure()
    forces = 50.0 * np.sin(np.arange(1, a.total_steps + 1) * 0.3)  # any forces: the record is what it is
    targets, d = [], a.start()
    for k in range(1, 41):
        targets.append(d)
        d = a.step(float(forces[k - 1]))
    after = a.step(float(forces[40]))
    b = rc.substructure()  # OpenSees holds one model per process: built after the first has run
    assert replay_to(b, forces[:40], np.array(targets)) == d
    assert b.step(float(forces[40])) == after  # and the state goes on the same


def test_a_target_that_the_model_does_not_give_names_the_step():
    rc = load_case('paper-simulation').run_config('rlt', duration=1.0)
    a = rc.substructure()
    targets, d = [], a.start()
    for _ in range(10):
        targets.append(d)
        d = a.step(1.0)
    targets[6] += 1e-12
    with pytest.raises(ResumeError, match='step 7: the model gives d_7'):
        replay_to(rc.substructure(), np.ones(10), np.array(targets))


def test_what_cannot_be_resumed_is_refused_naming_the_parameter():
    case = load_case('paper-simulation')
    best = case.run_config('rlt-best', duration=1.0)
    assert 'restart_node.compensation=ilc' in refusal('rlt', config_from_params(best.restart_params))
    rtht = case.run_config('rtht', duration=1.0)
    assert 'conventional RTHT cannot resume' in refusal('rtht', config_from_params(rtht.restart_params))
    assert refusal('rlt', config_from_params(case.run_config('rlt', duration=1.0).restart_params)) == ''


def test_a_windowed_run_resumes_with_its_window_state():
    # the Maxwell damper makes the window widen (its memory: the simulated one restarts virgin, a real one
    # would not), so the continuation agrees to the judgment's tolerance and takes the same decisions
    case = load_case('viscoelastic-damper')
    rc = case.run_config('rlt-window')
    cap = Capture()
    full = run_offline(rc, observer=cap)
    log = full.info['window']['check_log']
    failed = sorted({c['cycle'] for c in log if not c['passed']})
    assert failed, 'the case no longer widens its window'
    i = failed[0] + 5
    resumed = run_offline(rc, resume=_point(rc, full, cap, i))
    assert not resumed.info['aborted'], resumed.info['reason']
    assert resumed.info['window']['per_step_window_s'] == full.info['window']['per_step_window_s'][i:]
    f0, f1 = np.asarray(full.force[i + 1:]), np.asarray(resumed.force[i + 1:])
    assert np.max(np.abs(f1 - f0)) <= 1e-6 * np.max(np.abs(f0))


@settings(max_examples=25, deadline=None)
@given(st.integers(min_value=1, max_value=199))
def test_any_cut_of_the_paper_run_resumes_to_the_same_forces(paper, i):
    rc, full, cap = paper
    resumed = run_offline(rc, resume=_point(rc, full, cap, i))
    assert np.array_equal(np.asarray(full.force[i + 1:]), np.asarray(resumed.force[i + 1:]))
    assert math.isclose(float(full.force_test_time[-1]), float(resumed.force_test_time[-1]), rel_tol=0, abs_tol=0)


@pytest.mark.parametrize('case, duration', [('frame-mdof', 1.5), ('frame-opensees', 1.0),
                                            ('frame-opensees-nonlinear', 1.0)])
def test_a_resumed_mdof_or_opensees_run_equals_the_uninterrupted_one_bit_for_bit(case, duration):
    rc = load_case(case).run_config('rlt', duration=duration)
    cap = Capture()
    full = run_offline(rc, observer=cap)
    assert not full.info['aborted'], full.info['reason']
    i = full.total_steps // 2
    resumed = run_offline(rc, resume=_point(rc, full, cap, i))  # OpenSees: one model per process, built anew
    assert not resumed.info['aborted'], resumed.info['reason']
    _same_after(full, resumed, i)
