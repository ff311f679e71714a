"""Specimen models with a memory, without ROS, against closed-form responses."""

import math

import numpy as np
import pytest

from rlt_actuator_sim.actuator import SecondOrderActuator
from rlt_actuator_sim.simulated import SimulatedHardware
from rlt_actuator_sim.specimen import BoucWenSpecimen, MaxwellDamper, ViscousDamper
from rlt_common.errors import ConfigError
from rlt_common.stream import Phase, Setpoints

TS = 0.001


def test_a_linear_maxwell_damper_under_a_velocity_step_follows_the_closed_form():
    c, tau, v = 20000.0, 0.3, 0.05
    m = MaxwellDamper(c, 1.0, tau, TS)
    k = np.arange(1, 2001)
    f = m.respond(np.zeros(2000), np.full(2000, v))
    np.testing.assert_allclose(f, c * v * (1.0 - np.exp(-k * TS / tau)), rtol=1e-12, atol=1e-9)
    # and relaxes at rest: F e^{-t/tau}
    g = m.respond(np.zeros(1000), np.zeros(1000))
    assert g[-1] == pytest.approx(f[-1] * math.exp(-1.0 / tau), rel=1e-9)


def test_a_nonlinear_maxwell_damper_tends_to_its_dashpot_and_converges_in_the_sample_period():
    c, alpha, tau, v = 4000.0, 0.5, 0.05, 0.04
    coarse = MaxwellDamper(c, alpha, tau, TS).respond(np.zeros(3000), np.full(3000, v))
    fine = MaxwellDamper(c, alpha, tau, TS / 20).respond(np.zeros(60000), np.full(60000, v))[19::20]
    assert coarse[-1] == pytest.approx(c * v ** alpha, rel=1e-6)  # the dashpot carries it all in the end
    # implicit Euler: first order, so the error at Ts is about 20 times that at Ts / 20, small either way
    assert np.max(np.abs(coarse - fine)) < 0.02 * c * v ** alpha
    assert np.all(np.diff(coarse) >= -1e-9)  # monotone towards it


def test_a_bouc_wen_specimen_under_monotonic_loading_follows_the_closed_form():
    # n = 1, v > 0, z > 0: dz/dx = A - (beta + gamma) z, so z = A / (beta + gamma) (1 - exp(-(beta + gamma) x))
    k, a, A, beta, gamma = 2.0e5, 0.1, 1.0, 150.0, 50.0
    s = BoucWenSpecimen(k, a, A, beta, gamma, 1.0, TS)
    v = 0.02
    x = v * TS * np.arange(1, 1001)
    f = s.respond(x, np.full(1000, v))
    z = A / (beta + gamma) * (1.0 - np.exp(-(beta + gamma) * x))
    np.testing.assert_allclose(f, a * k * x + (1 - a) * k * z, rtol=1e-5)


def test_a_bouc_wen_specimen_keeps_its_state_through_a_return_to_zero():
    s = BoucWenSpecimen(2.0e5, 0.1, 1.0, 150.0, 50.0, 1.0, TS)
    t = TS * np.arange(1, 2001)
    x = 0.01 * np.sin(np.pi * t)  # out to 10 mm and back to 0 in 1 s
    v = 0.01 * np.pi * np.cos(np.pi * t)
    f = s.respond(x, v)
    assert abs(x[-1]) < 1e-12 and abs(f[-1]) > 0.05 * np.max(np.abs(f))  # a residual force at x = 0: plastic
    s.reset()
    assert s.z == 0.0


@pytest.mark.parametrize('make,key', [(lambda: MaxwellDamper(4000.0, 0.5, 0.0, TS), 'relaxation_time'),
                                      (lambda: MaxwellDamper(0.0, 0.5, 0.3, TS), 'damper_coefficient'),
                                      (lambda: BoucWenSpecimen(2e5, 1.0, 1.0, 1.0, 1.0, 1.0, TS),
                                       'bouc_wen_post_yield_ratio'),
                                      (lambda: BoucWenSpecimen(2e5, 0.1, 1.0, -1.0, 0.5, 1.0, TS), 'bouc_wen_beta')])
def test_bad_specimen_parameters_are_refused_naming_them(make, key):
    with pytest.raises(ConfigError, match=key):
        make()


def test_the_simulated_hardware_plays_a_hold_through_a_specimen_with_memory():
    hw = SimulatedHardware(SecondOrderActuator(100.0, 0.8, TS), MaxwellDamper(20000.0, 1.0, 0.3, TS), 0.25)
    hw.activate()
    ramp = Setpoints(cycle=1, attempt=1, phase=Phase.LOAD, sample_index=0, cycle_sample=0, count=500, held=False,
                     end_of_cycle=False, end_of_test=False, command=np.linspace(0.0, 0.01, 500), aborted=False)
    f_end = float(hw.apply(ramp).force[-1])
    hold = Setpoints(cycle=1, attempt=1, phase=Phase.WAIT, sample_index=500, cycle_sample=500, count=1500,
                     held=True, end_of_cycle=True, end_of_test=False, command=np.array([0.01]), aborted=False)
    f_hold = float(hw.apply(hold).force[-1])
    assert abs(f_hold) < 0.02 * abs(f_end)  # 1.5 s = 5 tau of relaxation happened during the hold
    viscous = SimulatedHardware(SecondOrderActuator(100.0, 0.8, TS), ViscousDamper(4000.0, 0.5), 0.25)
    assert not viscous.damper.memory
