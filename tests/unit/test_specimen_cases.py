"""The shipped cases with specimens that have a memory, offline (the same cores as the graph)."""

import numpy as np

from rlt_bringup.case import load_case
from rlt_bringup.offline import run_offline
from rlt_bringup.results import references


def test_a_maxwell_damper_makes_the_check_widen_a_short_window_until_the_forces_agree():
    case = load_case('viscoelastic-damper')
    full = run_offline(case.run_config('rlt'))
    win = run_offline(case.run_config('rlt-window'))
    assert not full.info['aborted'] and not win.info['aborted']
    w = win.info['window']
    assert w['checks_failed'] >= 1 and w['final_window_s'] > 0.2  # widened at least once from 0.2 s
    f0, f = np.asarray(full.force[1:]), np.asarray(win.force[1:])
    peak = np.max(np.abs(f0))
    # the final forces agree with the full restarts' within the judgment's tolerance (2 %, of the peak here)
    assert np.max(np.abs(f[-300:] - f0[-300:])) <= 0.02 * peak
    assert win.info['test_duration_s'] < full.info['test_duration_s']


def test_a_hysteretic_specimen_is_never_accepted_silently():
    case = load_case('hysteretic-specimen')
    strict = run_offline(case.run_config('rlt'))
    assert strict.info['aborted'] and 'repeatability error' in strict.info['reason']
    lenient = run_offline(case.run_config('rlt-flag'))
    assert not lenient.info['aborted'] and lenient.info['flagged'] > 0  # accepted, and flagged
    assert int(np.sum(np.asarray(lenient.flagged[1:]))) == lenient.info['flagged']


def test_specimens_without_a_reference_get_none_rather_than_a_wrong_one():
    case = load_case('viscoelastic-damper')
    assert references({'rlt': case.run_config('rlt')}) == {}
    assert set(references({'rlt': load_case('paper-simulation').run_config('rlt', duration=0.1)})) == {'rlt'}
