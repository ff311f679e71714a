"""The conventional RTHT's causal compensators (polynomial extrapolation, ATS) without ROS."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from rlt_actuator_sim.actuator import SecondOrderActuator
from rlt_actuator_sim.simulated import SimulatedHardware
from rlt_actuator_sim.specimen import ViscousDamper
from rlt_common.errors import ConfigError
from rlt_common.modes import Method
from rlt_restart_module.compensation import ActuatorModel, Compensation, CompensationConfig
from rlt_restart_module.core import ConventionalCore, ForceReady, StreamConfig, TestEnded
from rlt_restart_module.params import PARAMETERS, RestartParams, config_from_params
from rlt_restart_module.rtht_compensation import AdaptiveTimeSeries, PolynomialExtrapolation, lead_of
from rlt_restart_module.window import WindowConfig

TS, DT, N = 0.001, 0.01, 10


def two_tones(k: np.ndarray) -> np.ndarray:
    """Targets of two frequencies (0.5 and 2 Hz, mm): x and x'' are then not collinear, as in a real response. They
    start at rest and fade in over the first second (a cubic envelope), as a response from rest does."""
    t = k * DT
    return np.minimum(t, 1.0) ** 3 * (0.002 * np.sin(math.pi * t) + 0.0005 * np.sin(4 * math.pi * t + 0.3))


def test_ats_coefficients_converge_to_the_lag_of_a_pure_delay_plant():
    """Chae et al. 2013: for a pure delay tau the command that produced the measured motion is x_m(t + tau)
    = x_m + tau x_m' + tau^2/2 x_m'' + O(tau^3): a0 -> 1, a1 -> tau, a2 -> tau^2 / 2 (to O((w tau)^2) = 2.5 % at
    2 Hz for a1, the next Taylor term)."""
    tau = 0.020  # 20 samples
    ats = AdaptiveTimeSeries(0.005, DT, N, TS, 0.0, window=1.0, threshold=1e-4)
    sent: list[float] = [0.0] * 20
    for k in range(1, 1201):  # 12 s of record
        u = ats.ramp(float(two_tones(np.array([k]))[0]))
        sent.extend(u)
        x = np.array(sent[-20 - N:-20])  # what the plant does with the commands 20 samples ago
        ats.observe(u, x)
    a0, a1, a2 = ats.coefficients
    assert a0 == pytest.approx(1.0, abs=0.01)
    assert a1 == pytest.approx(tau, rel=0.03)
    assert a2 == pytest.approx(tau**2 / 2, rel=0.1)
    assert len(ats.history) > 1000  # an estimate every step once the window is full


def test_ats_coefficients_stay_within_their_bounds_and_rate_limits():
    ats = AdaptiveTimeSeries(0.005, DT, N, TS, 0.0, window=0.2, threshold=1e-4)
    for k in range(1, 200):
        u = ats.ramp(float(two_tones(np.array([k]))[0]))
        ats.observe(u, -5.0 * u)  # a plant no compensator could follow: the estimate is far outside the bounds
    h = np.array(ats.history)
    assert np.all(h[:, 1] >= 0.7) and np.all(h[:, 1] <= 1.3)
    assert np.all(h[:, 2] >= 0.0) and np.all(h[:, 2] <= 0.08)
    assert np.all(np.abs(np.diff(h[:, 1])) <= 2.0 * N * TS + 1e-12)  # 2 per second, an update per 10 samples


def test_ats_waits_for_motion_above_its_threshold():
    ats = AdaptiveTimeSeries(0.01, DT, N, TS, 0.0, window=0.1, threshold=1e-3)
    for k in range(1, 100):
        u = ats.ramp(1e-5 * math.sin(k * 0.1))
        ats.observe(u, u)
    assert ats.history == [] and list(ats.coefficients) == [1.0, 0.01, 0.5 * 0.01**2]


def test_polynomial_extrapolation_is_exact_for_a_cubic_history():
    lead = 0.017
    poly = PolynomialExtrapolation(lead, DT, N, 0.0)

    def cubic(t: np.ndarray) -> np.ndarray:
        return 0.001 * (t - 0.3 * t**2 + 0.5 * t**3)

    for k in range(1, 9):
        u = poly.ramp(float(cubic(np.array([k * DT]))[0]))
    t = (7 + np.arange(1, N + 1) / N) * DT + lead  # the last ramp's samples, one lead ahead
    assert np.max(np.abs(u - cubic(t))) < 1e-15


def test_the_lead_is_the_models_lag_plus_half_a_sample():
    assert lead_of(ActuatorModel(100.0, 0.8, 0.002), TS) == pytest.approx(0.016 + 0.002 + 0.0005)


def drive(core: ConventionalCore, targets: np.ndarray) -> list[object]:
    hw = SimulatedHardware(SecondOrderActuator(100.0, 0.8, TS), ViscousDamper(4000.0, 0.5), 0.25)
    hw.activate()
    events: list[object] = []
    core.add_target(1, float(targets[0]), 0.0, len(targets))
    while not core.finished:
        sp = core.next_block(4096)
        assert sp is not None
        for ev in core.on_measurements(hw.apply(sp)):
            events.append(ev)
            if isinstance(ev, ForceReady) and ev.step < len(targets):
                core.add_target(ev.step + 1, float(targets[ev.step]), 0.0, len(targets))
    return events


@pytest.mark.parametrize('mode', [Compensation.POLYNOMIAL, Compensation.ATS])
def test_compensated_conventional_tracks_better_and_ends_at_rest(mode):
    targets = two_tones(np.arange(1, 801)) * 5
    errs = {}
    for m in (Compensation.NONE, mode):
        cfg = StreamConfig(compensation=CompensationConfig(m, ActuatorModel(100.0, 0.8)),
                           window=WindowConfig(0.0, 0.5, 100, 0.5, 500.0), jump_limit=0.002)
        core = ConventionalCore(cfg, paced=False)
        events = drive(core, targets)
        assert isinstance(events[-1], TestEnded) and not events[-1].aborted, core.abort_reason
        forces = [e for e in events if isinstance(e, ForceReady)]
        d = np.array([f.displacement for f in forces])
        errs[m] = float(np.sqrt(np.mean((d - targets) ** 2)))
        assert core._last_command == 0.0
    assert errs[mode] < 0.2 * errs[Compensation.NONE]  # the measured displacement at each step's end


def test_a_compensated_ramp_over_a_limit_is_refused_before_it_starts():
    cfg = StreamConfig(compensation=CompensationConfig(Compensation.POLYNOMIAL, ActuatorModel(100.0, 0.8)),
                       window=WindowConfig(0.0, 0.5, 100, 0.5, 500.0), jump_limit=1e-6)
    core = ConventionalCore(cfg, paced=False)
    events = drive(core, two_tones(np.arange(1, 100)) * 5)
    assert isinstance(events[-1], TestEnded) and events[-1].aborted
    assert core.abort_reason.startswith('step ') and "polynomial compensator's ramp is refused" in core.abort_reason
    assert 'jump limit 1e-06 m' in core.abort_reason and core._last_command == 0.0


def test_a_compensator_of_the_other_method_is_refused_by_name():
    base = RestartParams.from_values({s.name: s.default for s in PARAMETERS})
    for method, mode in (('rtht', 'ilc'), ('rlt', 'ats')):
        p = dataclasses.replace(base, method=Method(method), compensation=Compensation(mode))
        with pytest.raises(ConfigError, match=rf"restart_node: compensation: '{mode}' is not a compensator of the "
                                              rf'{method} method'):
            config_from_params(p)
