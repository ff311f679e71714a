"""Cycle builder, fixed-period arithmetic and the repeatability judgment."""

import math

import numpy as np
import pytest

from rlt_common.errors import ConfigError
from rlt_restart_module.cycle_builder import CycleBuilder, check_period, fixed_period_wait
from rlt_restart_module.judgment import Decision, JudgmentConfig, decide, repeatability_error


def test_load_interpolates_linearly_through_the_history():
    b = CycleBuilder(10, 1000)
    targets = np.array([0.01, -0.02, 0.005])
    u = b.load(targets)
    assert len(u) == b.load_length(3) == 31
    assert u[0] == 0.0 and u[10] == 0.01 and u[20] == -0.02 and u[30] == 0.005
    assert u[15] == pytest.approx(0.01 + 0.5 * (-0.03))
    # Continuity: no jump bigger than one step's increment / 10.
    assert np.max(np.abs(np.diff(u))) <= 0.03 / 10 + 1e-15


def test_reset_ends_at_rest_at_the_initial_state():
    b = CycleBuilder(10, 1000, initial_displacement=0.001)
    r = b.reset(0.02)
    assert len(r) == 1000 and r[-1] == 0.001
    tau = np.arange(1, 1001) / 1000
    assert np.allclose(r, 0.001 + 0.019 * (1 - tau) ** 2)
    # Quadratic: the last increment is the smallest (arrives with zero velocity).
    steps = np.abs(np.diff(np.concatenate(([0.02], r))))
    assert steps[-1] < 1e-7 and steps[0] == pytest.approx(2 * 0.019 / 1000, rel=1e-3)


def test_fixed_period_arithmetic():
    assert fixed_period_wait(37001 - 100 + 1000, 38000) == 99
    assert fixed_period_wait(39000, 38000) == 0
    assert fixed_period_wait(500, 0) == 0
    check_period(38.0, 3700, 0.01, 1.0, 'case')  # the paper: 37 s + 1 s fits exactly
    with pytest.raises(ConfigError, match=r'cycle_period.*37\.9.*38'):
        check_period(37.9, 3700, 0.01, 1.0, 'case')


def test_repeatability_error_hand_case():
    prev = np.array([0.0, 10.0, -10.0])
    cur = np.array([0.0, 11.0, -9.0, 50.0])
    # common history is prev's 3 samples: rms diff = sqrt(2/3), rms prev = sqrt(200/3)
    assert repeatability_error(cur, prev, 1.0) == pytest.approx(math.sqrt(2 / 200))
    assert repeatability_error(cur, np.zeros(3), 2.0) == pytest.approx(math.sqrt((0 + 121 + 81) / 3) / 2.0)
    assert math.isnan(repeatability_error(cur, None, 1.0))


def test_decisions():
    cfg = JudgmentConfig(tolerance=0.02, max_attempts=3, exhausted_policy='abort')
    assert decide(0.01, 1, cfg) is Decision.ACCEPT
    assert decide(math.nan, 1, cfg) is Decision.ACCEPT
    assert decide(0.05, 1, cfg) is Decision.REPEAT
    assert decide(0.05, 2, cfg) is Decision.REPEAT
    assert decide(0.05, 3, cfg) is Decision.ABORT
    flag = JudgmentConfig(tolerance=0.02, max_attempts=2, exhausted_policy='accept')
    assert decide(0.05, 2, flag) is Decision.ACCEPT_FLAGGED
    with pytest.raises(ConfigError, match='max_attempts'):
        JudgmentConfig(max_attempts=0)
