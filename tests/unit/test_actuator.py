"""Actuator discretisation against scipy.signal and the damper law."""

import numpy as np
import pytest
from scipy import signal

from rlt_actuator_sim.actuator import SecondOrderActuator
from rlt_actuator_sim.specimen import ViscousDamper
from rlt_common.errors import ConfigError

WN, Z, TS = 100.0, 0.8, 0.001


def test_step_response_matches_continuous_system_at_the_samples():
    act = SecondOrderActuator(WN, Z, TS)
    n = 200
    d, v = act.respond(np.ones(n))
    t = np.arange(n) * TS
    sys = signal.lti([WN**2], [1, 2 * Z * WN, WN**2])
    _, y = signal.step(sys, T=t)
    # ZOH of a step is exact: the sampled continuous response, to rounding.
    assert np.max(np.abs(d - y)) < 1e-12
    _, yv = signal.impulse(sys, T=t)  # velocity of a unit step = impulse response
    assert np.max(np.abs(v - yv)) < 1e-9 * np.max(np.abs(yv))


def test_matches_scipy_cont2discrete_simulation():
    act = SecondOrderActuator(WN, Z, TS)
    rng = np.random.default_rng(0)
    u = rng.normal(0, 0.01, 500)
    a, b, c, dd, _ = signal.cont2discrete((np.array([[0, 1], [-WN**2, -2 * Z * WN]]), np.array([[0], [WN**2]]), np.eye(2),
                                           np.zeros((2, 1))),
                                          TS, method='zoh')
    x = np.zeros(2)
    ref = []
    for uk in u:
        ref.append(x.copy())
        x = a @ x + b[:, 0] * uk
    ref = np.array(ref)
    d, v = act.respond(u)
    assert np.allclose(d, ref[:, 0], rtol=0, atol=1e-15)
    assert np.allclose(v, ref[:, 1], rtol=0, atol=1e-12)


def test_blocks_and_holds_are_consistent():
    rng = np.random.default_rng(2)
    u = np.concatenate([rng.normal(0, 0.01, 300), np.full(700, 0.004)])
    one = SecondOrderActuator(WN, Z, TS)
    d_all, v_all = one.respond(u)
    parts = SecondOrderActuator(WN, Z, TS)
    d_a, _ = parts.respond(u[:123])
    d_b, _ = parts.respond(u[123:300])
    d_h, v_h = parts.hold(0.004, 700)
    assert np.allclose(np.concatenate([d_a, d_b]), d_all[:300], atol=1e-16)
    assert d_h == pytest.approx(d_all[-1], abs=1e-15)
    assert v_h == pytest.approx(v_all[-1], abs=1e-13)
    assert np.allclose(parts.state, one.state, atol=1e-15)


def test_static_gain_is_one():
    act = SecondOrderActuator(WN, Z, TS)
    d, v = act.hold(0.02, 10_000)
    assert d == pytest.approx(0.02, abs=1e-15)
    assert v == pytest.approx(0.0, abs=1e-15)


def test_bad_parameters():
    with pytest.raises(ConfigError, match='natural_frequency'):
        SecondOrderActuator(0.0, Z, TS)
    with pytest.raises(ConfigError, match='damper_exponent'):
        ViscousDamper(4000.0, 0.0)


def test_damper_law():
    dmp = ViscousDamper(4000.0, 0.5)
    v = np.array([-0.04, -0.01, 0.0, 0.01, 0.25])
    assert np.allclose(dmp.force(v), [-800.0, -400.0, 0.0, 400.0, 2000.0])
    assert dmp.force_scalar(-0.04) == pytest.approx(-800.0)
    assert dmp.force_scalar(0.0) == 0.0


def test_the_actuators_filter_is_scipys_lfilter_bit_for_bit_without_importing_scipy_signal(tmp_path):
    """The actuator takes lfilter's C routine without scipy.signal's import (1.3 s of CPU per node): a fresh
    interpreter that propagates blocks imports no scipy.signal, and its bits are those of scipy.signal.lfilter."""
    import subprocess
    import sys

    from rlt_actuator_sim import actuator
    rng = np.random.default_rng(7)
    for n in (1, 2, 9, 3000):
        x, b = rng.normal(size=n), rng.normal(size=3)
        a = np.array([1.0, -1.6, 0.7])
        assert np.array_equal(actuator.iir_filter()(b, a, x), signal.lfilter(b, a, x))
        assert np.array_equal(actuator.lfilter([0.5, 0.25], [2.0], x), signal.lfilter([0.5, 0.25], [2.0], x))
    script = (
        'import sys, numpy as np\n'
        'from rlt_actuator_sim.actuator import SecondOrderActuator\n'
        'act = SecondOrderActuator(100.0, 0.8, 0.001, 0.002)\n'
        'u = np.random.default_rng(3).normal(0, 0.01, 2500)\n'
        'd1, v1 = act.respond(u[:1000]); d2, v2 = act.respond(u[1000:])\n'
        f'np.save({str(tmp_path / "out.npy")!r}, np.concatenate((d1, v1, d2, v2)))\n'
        'print("scipy.signal" in sys.modules)\n')
    r = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == 'False', r.stderr
    saved = actuator._iir
    actuator._iir = signal.lfilter  # the reference: scipy.signal's own
    try:
        act = SecondOrderActuator(100.0, 0.8, 0.001, 0.002)
        u = np.random.default_rng(3).normal(0, 0.01, 2500)
        d1, v1 = act.respond(u[:1000])
        d2, v2 = act.respond(u[1000:])
    finally:
        actuator._iir = saved
    assert np.array_equal(np.load(tmp_path / 'out.npy'), np.concatenate((d1, v1, d2, v2)))
