"""The restart compensators (feedforward inverse, learning across restarts, identification) without ROS.

Tolerances come from the physics: the inverse of the exact model is exact up to the zero-order hold's
half-sample approximation, O(Ts^2 p''') = 1e-6 x 2.5 m/s^3 / 24 ~ 1e-7 m for the paths here (1e-6 of a 0.25-m
stroke is 2.5e-7 m); a least-squares fit of clean data is exact up to the optimiser's tolerance; one of noisy data
is within a few of its standard deviations.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from rlt_actuator_sim.actuator import SecondOrderActuator
from rlt_actuator_sim.simulated import SimulatedHardware
from rlt_actuator_sim.specimen import ViscousDamper
from rlt_common.errors import ConfigError
from rlt_restart_module.compensation import (
    ActuatorModel,
    Compensation,
    CompensationConfig,
    DesiredPath,
    QFilter,
    inverse_command,
    limit_violation,
    quintic_runup,
)
from rlt_restart_module.core import CycleJudged, ForceReady, RestartLoadingCore, StreamConfig, TestEnded
from rlt_restart_module.identification import identify, simulate
from rlt_restart_module.restart_compensator import RestartCompensator
from rlt_restart_module.window import LoadSpan, WindowConfig

TS, DT, N = 0.001, 0.01, 10
STROKE = 0.25
TRUE = ActuatorModel(100.0, 0.8)


def smooth_targets(steps: int, amplitude: float = 0.01, f: float = 1.0) -> np.ndarray:
    """d_1 .. d_steps of p(t) = A (1 - cos w t)^2 / 4 sin(w t / 3): at rest at t = 0 with p'' = 0 there."""
    t = np.arange(1, steps + 1) * DT
    w = 2 * math.pi * f
    return amplitude * (1 - np.cos(w * t)) ** 2 / 4 * np.cos(w * t / 3)


def play(command: np.ndarray, model: ActuatorModel = TRUE) -> np.ndarray:
    """The measured displacement of the simulated actuator (at rest at 0) for ``command``."""
    act = SecondOrderActuator(model.natural_frequency, model.damping_ratio, TS)
    u = command
    lag = round(model.delay / TS)
    if lag:
        u = np.concatenate((np.zeros(lag), command[:-lag]))
    return act.respond(u)[0]


def test_the_exact_inverse_tracks_a_smooth_path_to_1e_6_of_the_stroke():
    d = smooth_targets(200)
    span = LoadSpan(0, 0, N * 200)
    path = DesiredPath(0.0, d, DT, span, N, TS)
    u = inverse_command(path, TRUE, QFilter(40.0, TS))
    x, p = play(u), path.samples()
    assert np.max(np.abs(x - p)) <= 1e-6 * STROKE
    assert np.max(np.abs(p[::N][1:] - d)) < 1e-15  # the path goes through the targets
    lin = np.interp(np.arange(len(p)) * TS, np.arange(201) * DT, np.concatenate(([0.0], d)))
    assert np.max(np.abs(play(lin) - lin)) > 100 * np.max(np.abs(x - p))  # uncompensated it lags


def test_a_windowed_path_runs_up_matching_position_velocity_and_acceleration():
    d = smooth_targets(150)
    span = LoadSpan(500, 1000, 1500)  # a 0.5-s run-up to history sample 1000, then to d_150
    path = DesiredPath(0.0, d, DT, span, N, TS)
    eps = 1e-9
    before, after = path(np.array([0.5 - eps])), path(np.array([0.5 + eps]))
    for a, b in zip(before, after):
        assert a[0] == pytest.approx(b[0], rel=1e-6, abs=1e-9)
    p, dp, ddp = quintic_runup(0.0, 1.0, 2.0, 3.0, 0.5, np.array([0.0, 0.5]))
    assert list(p) == pytest.approx([0.0, 1.0]) and list(dp) == pytest.approx([0.0, 2.0])
    assert list(ddp) == pytest.approx([0.0, 3.0])
    u = inverse_command(path, TRUE, QFilter(40.0, TS))
    assert np.max(np.abs(play(u) - path.samples())) <= 1e-6 * STROKE


def _cycles(comp: RestartCompensator, d: np.ndarray, loads: int, plant: ActuatorModel = TRUE) -> list[float]:
    """Play the same full-restart load ``loads`` times; the tracking RMS of each."""
    span = LoadSpan(0, 0, N * len(d))
    linear = np.zeros(N * len(d) + 1)
    out = []
    for k in range(loads):
        u, p = comp.command(d, span, linear)
        out.append(comp.observe(len(d), k + 1, span, u, p, play(u, plant)).tracking_rms)
    return out


@pytest.mark.parametrize('wn,zeta', [(120.0, 0.96), (80.0, 0.64), (120.0, 0.64), (80.0, 0.96)])
def test_learning_converges_on_a_repeated_trajectory_with_a_model_20_percent_off(wn, zeta):
    cfg = CompensationConfig(Compensation.ILC, ActuatorModel(wn, zeta), learning_gain=0.5)
    comp = RestartCompensator(cfg, N, TS, DT, 0.0)
    e = _cycles(comp, smooth_targets(150), 12)
    assert e[0] > 1e-6  # the wrong model's inverse alone misses by micrometres
    assert all(b < a for a, b in zip(e, e[1:6]))  # it learns from every load
    assert e[-1] < 0.05 * e[0]
    assert comp.mode is Compensation.ILC and not comp.fallback


def test_divergent_learning_is_detected_and_falls_back_to_the_inverse():
    # gamma 1.9 with a model whose wn is half the true one: |1 - gamma G / G_model| > 1 above a few Hz
    cfg = CompensationConfig(Compensation.ILC, ActuatorModel(50.0, 0.8), learning_gain=1.9, q_cutoff=200.0,
                             divergence_cycles=3)
    comp = RestartCompensator(cfg, N, TS, DT, 0.0)
    d = smooth_targets(150, f=3.0)
    e = _cycles(comp, d, 20)
    assert comp.mode is Compensation.INVERSE and 'diverged' in comp.fallback
    k = next(i for i in range(1, len(e)) if e[i] > 2 * e[0])  # it grew before the watch stopped it
    assert k < 15
    # after the fallback every load is the inverse alone: the same commands, the same error
    assert e[-1] == pytest.approx(e[-2], rel=1e-12)


def _excitation(samples: int, seed: int = 1) -> np.ndarray:
    """A band-limited random command (below 30 Hz, 1 mm), starting and ending at rest."""
    rng = np.random.default_rng(seed)
    white = rng.normal(size=samples)
    u = QFilter(30.0, TS)(white)
    u *= 0.001 / np.max(np.abs(u))
    u *= np.sin(np.pi * np.arange(samples) / samples) ** 2
    return u


def test_identification_recovers_the_model_from_clean_data():
    truth = ActuatorModel(90.0, 0.7, 0.003)
    u = _excitation(4000)
    x = play(u, truth)  # delayed by whole samples through the actuator model itself: another code path
    fit = identify(u, x, TS, ActuatorModel(100.0, 0.8, 0.0), x0=0.0)
    assert fit is not None and fit.confident
    assert fit.model.natural_frequency == pytest.approx(90.0, rel=0.01)
    assert fit.model.damping_ratio == pytest.approx(0.7, rel=0.01)
    assert fit.model.delay == pytest.approx(0.003, rel=0.01)
    assert fit.residual_rms < 1e-9


def test_identification_of_noisy_data_is_within_its_stated_uncertainty():
    truth = ActuatorModel(100.0, 0.8, 0.0025)  # a delay between samples
    u = _excitation(6000, seed=4)
    x = simulate(truth, u, TS, 0.0)
    misses = []
    for seed in range(5):
        noisy = x + np.random.default_rng(100 + seed).normal(0.0, 2e-6, x.shape)  # not the excitation's seed
        fit = identify(u, noisy, TS, ActuatorModel(80.0, 0.96), x0=0.0)
        assert fit is not None
        assert fit.residual_rms == pytest.approx(2e-6, rel=0.1)  # the fit leaves the noise
        for got, std, want in ((fit.model.natural_frequency, fit.natural_frequency_std, 100.0),
                               (fit.model.damping_ratio, fit.damping_ratio_std, 0.8),
                               (fit.model.delay, fit.delay_std, 0.0025)):
            assert 0 < std < 0.05 * want
            misses.append(abs(got - want) / std)
    assert max(misses) < 4.0  # 15 estimates: each within 4 sigma (a 1 in 16 000 miss for a normal estimate)


def test_identification_declines_without_data_or_motion():
    model = ActuatorModel(100.0, 0.8)
    assert identify(np.zeros(1000), np.zeros(1000), TS, model) is None
    assert identify(np.ones(50), np.ones(50), TS, model) is None
    with pytest.raises(ValueError, match='one shape'):
        identify(np.zeros(300), np.zeros(301), TS, model)


def test_bad_compensator_settings_name_the_parameter():
    with pytest.raises(ConfigError, match='compensator_q_cutoff'):
        CompensationConfig(q_cutoff=600.0).validate(TS)
    with pytest.raises(ConfigError, match='ilc_gain'):
        CompensationConfig(learning_gain=2.5).validate(TS)
    with pytest.raises(ConfigError, match='compensator_damping_ratio'):
        ActuatorModel(100.0, -0.1)
    with pytest.raises(ConfigError, match='compensator_delay'):
        ActuatorModel(100.0, 0.8, math.nan)


def test_limit_violation_names_the_limit_value_and_sample():
    u = np.array([0.0, 0.0001, 0.0003, 0.0006])
    assert limit_violation(u, 0.0, TS, 0.25, 0.5, 500.0, 0.002) == ''
    why = limit_violation(u, 0.0, TS, 0.25, 0.25, 500.0, 0.002)
    assert why.startswith('command velocity 0.3 m/s at load sample 3 exceeds the velocity limit 0.25')
    assert 'acceleration limit 50' in limit_violation(u, 0.0, TS, 0.25, 0.5, 50.0, 0.002)
    assert 'jump limit 0.0001' in limit_violation(u, 0.0, TS, 0.25, 0.5, 500.0, 0.0001)
    assert 'stroke limit 0.0005' in limit_violation(u, 0.0, TS, 0.0005, 0.5, 500.0, 0.002)


def drive(core: RestartLoadingCore, targets: np.ndarray, block: int = 333) -> list[object]:
    """Run a core against the simulated damper with every target available at once; its events."""
    hw = SimulatedHardware(SecondOrderActuator(100.0, 0.8, TS), ViscousDamper(4000.0, 0.5), STROKE)
    hw.activate()
    for k, d in enumerate(targets, 1):
        core.add_target(k, float(d), 0.0, len(targets))
    events: list[object] = []
    while not core.finished:
        sp = core.next_block(block)
        assert sp is not None
        events += core.on_measurements(hw.apply(sp))
    return events


def config(mode: Compensation, **kw: object) -> StreamConfig:
    comp = CompensationConfig(mode, ActuatorModel(80.0, 0.96))
    base = StreamConfig(reset_duration=0.2, settle_time=0.3, reset_profile='smooth', compensation=comp,
                        window=WindowConfig(0.0, 0.5, 100, 0.5, 500.0), jump_limit=0.002)
    return dataclasses.replace(base, **kw)


def test_a_compensated_load_over_a_limit_is_refused_before_it_starts_and_the_test_rests():
    d = smooth_targets(60, amplitude=0.02)
    cfg = config(Compensation.INVERSE)
    cfg = dataclasses.replace(cfg, window=dataclasses.replace(cfg.window, acceleration_limit=0.5))
    core = RestartLoadingCore(cfg, paced=False)
    events = drive(core, d)
    ended = [e for e in events if isinstance(e, TestEnded)]
    assert ended and ended[0].aborted
    reason = core.abort_reason
    assert reason.startswith('cycle ') and 'inverse compensator' in reason and 'acceleration limit 0.5' in reason
    assert '\n' not in reason
    cycle = int(reason.split()[1].rstrip(','))
    forces = [e for e in events if isinstance(e, ForceReady)]
    assert [f.step for f in forces] == list(range(1, cycle))  # no load of that cycle was sent
    assert core._last_command == 0.0  # the stream ends at rest at d_0


def test_ilc_in_the_core_replays_changed_commands_and_converges():
    d = smooth_targets(80)
    core = RestartLoadingCore(config(Compensation.ILC), paced=False)
    events = drive(core, d)
    forces = [e for e in events if isinstance(e, ForceReady)]
    assert [f.step for f in forces] == list(range(1, 81)) and core.ended is not None and not core.ended.aborted
    replays = [e for e in events if isinstance(e, CycleJudged) and e.replay]
    assert replays and core.stats.replays == len(replays) == sum(f.replays for f in forces)
    assert all(f.repeats == 0 for f in forces)  # a replay is not a repeat
    assert all(f.repeatability_error <= 0.02 for f in forces if math.isfinite(f.repeatability_error))
    late = [f.tracking.tracking_error for f in forces[-10:]]
    early = [f.tracking.tracking_error for f in forces[5:15]]
    assert max(late) < 0.2 * min(early)
    assert core.stats.replays < 20  # the commands stop changing as it converges


def test_without_compensation_the_loads_are_the_papers(monkeypatch):
    d = smooth_targets(30)
    plain = RestartLoadingCore(StreamConfig(reset_duration=0.2, settle_time=0.3), paced=False)
    loads = []
    orig = plain._start_attempt

    def spy(*a: object, **k: object) -> None:
        orig(*a, **k)
        loads.append(np.array(plain._queue[-2].values))
    monkeypatch.setattr(plain, '_start_attempt', spy)
    events = drive(plain, d)
    assert plain.compensator.mode is Compensation.NONE and plain.stats.replays == 0
    assert len(loads) == 30
    for i, u in enumerate(loads, 1):
        assert np.array_equal(u, plain.builder.load(d[:i]))  # bitwise the targets' interpolation
    forces = [e for e in events if isinstance(e, ForceReady)]
    # the tracking is still reported, against the command itself: the actuator's lag, uncompensated
    assert all(f.tracking is not None and f.tracking.mode is Compensation.NONE and f.tracking.model is None
               for f in forces)
    assert forces[-1].tracking.tracking_error > 0.01


def test_a_replayed_load_teaches_nothing_twice():
    """A replay plays the previous load's commands again: learning from it would apply the same error twice (an
    effective gain of 2 gamma), so the correction is left as it is and the divergence watch skips it."""
    cfg = CompensationConfig(Compensation.ILC, ActuatorModel(80.0, 0.96))
    comp = RestartCompensator(cfg, N, TS, DT, 0.0)
    d = smooth_targets(100)
    span = LoadSpan(0, 0, N * 100)
    u, p = comp.command(d, span, np.zeros(N * 100 + 1))
    comp.observe(100, 1, span, u, p, play(u))
    u2, _ = comp.command(d, span, np.zeros(N * 100 + 1))
    assert not np.array_equal(u2, u)  # it learned from the first load
    comp.observe(100, 2, span, u2, p, play(u2), replay=True)
    u3, _ = comp.command(d, span, np.zeros(N * 100 + 1))
    assert np.array_equal(u3, u2)  # and nothing from the replay


def test_a_pretest_identification_run_sets_the_model_before_the_first_cycle():
    """A 3-s chirp (0.5 mm, up to 20 Hz) before cycle 1: its fit recovers the simulated actuator from a model 20 %
    off, and the first load is commanded with it."""
    cfg = dataclasses.replace(config(Compensation.INVERSE), identification_run=3.0)
    core = RestartLoadingCore(cfg, paced=False)
    events = drive(core, smooth_targets(20))
    fit = core.pretest_fit
    assert fit is not None and fit.confident and fit.samples == 3000
    assert fit.model.natural_frequency == pytest.approx(100.0, rel=1e-6)
    assert fit.model.damping_ratio == pytest.approx(0.8, rel=1e-6) and fit.model.delay < 1e-6
    forces = [e for e in events if isinstance(e, ForceReady)]
    assert forces[0].tracking.model == fit.model  # the first cycle already used it
    assert core.compensator.fits[0] == (0, fit)
    assert core.stats.load_samples >= 3000 + sum(N * i + 1 for i in range(1, 21))


def test_an_identification_run_over_the_limits_is_refused_before_it_starts():
    cfg = dataclasses.replace(config(Compensation.INVERSE), identification_run=2.0, identification_amplitude=0.01,
                              identification_max_frequency=30.0)  # 0.01 m at 30 Hz: 1.9 m/s
    core = RestartLoadingCore(cfg, paced=False)
    events = drive(core, smooth_targets(5))
    assert isinstance(events[-1], TestEnded) and events[-1].aborted
    assert core.abort_reason.startswith('the identification run is refused before it starts: command velocity ')
    assert 'lower identification_amplitude' in core.abort_reason
    assert not [e for e in events if isinstance(e, ForceReady)] and core.stats.load_samples == 0


@pytest.mark.parametrize('setting,message', [
    ('restart_node.compensation=ilc-ish', "compensation: 'ilc-ish' is not one of none, inverse, ilc, polynomial, ats"),
    ('restart_node.compensator_q_cutoff=700', 'compensator_q_cutoff: 700.0 Hz must be > 0 and below the Nyquist'),
    ('restart_node.identification_max_frequency=500', 'identification_max_frequency: 500.0 Hz is not below the '
                                                      'Nyquist frequency 500 Hz'),
    ('restart_node.ilc_gain=0', 'ilc_gain: must be > 0.0'),
])
def test_bad_compensator_settings_of_a_case_are_one_line_errors_naming_the_parameter(setting, message):
    from rlt_bringup.case import load_case, parse_settings
    with pytest.raises(ConfigError, match=message) as exc:
        load_case('paper-simulation').run_config('rlt-best', settings=parse_settings([setting]))
    assert '\n' not in str(exc.value) and 'paper-simulation' in str(exc.value)


def test_a_conventional_compensator_on_restart_loading_is_refused_by_the_case():
    from rlt_bringup.case import load_case, parse_settings
    with pytest.raises(ConfigError, match=r"paper-simulation\.yaml: nodes\.restart_node: compensation: 'ats' is not a "
                                          r'compensator of the rlt method \(it has: none, inverse, ilc\)'):
        load_case('paper-simulation').run_config('rlt', settings=parse_settings(['restart_node.compensation=ats']))


def test_identification_of_a_short_slow_load_from_a_model_20_percent_off_finds_the_true_one():
    """The first load long enough to fit in the paper's case: 201 samples of slow motion from rest. A delay that
    interpolated the command between samples made the cost kinked at whole samples, and the fit stopped at
    (121 rad/s, 0.85, 2 ms), 'confident'; the exact fractional delay (simulate) has no kinks."""
    d = smooth_targets(20, amplitude=2e-6, f=0.7)
    span = LoadSpan(0, 0, N * 20)
    path = DesiredPath(0.0, d, DT, span, N, TS)
    u = inverse_command(path, ActuatorModel(80.0, 0.96), QFilter(40.0, TS))
    fit = identify(u, play(u), TS, ActuatorModel(80.0, 0.96), x0=0.0)
    assert fit is not None and fit.confident
    assert fit.model.natural_frequency == pytest.approx(100.0, rel=1e-4)
    assert fit.model.damping_ratio == pytest.approx(0.8, rel=1e-4) and fit.model.delay < 1e-6


def test_the_exact_fractional_delay_is_smooth_through_whole_samples():
    u = _excitation(1000)
    base = simulate(ActuatorModel(100.0, 0.8, 0.003), u, TS, 0.0)
    below = simulate(ActuatorModel(100.0, 0.8, 0.003 - 1e-7), u, TS, 0.0)
    above = simulate(ActuatorModel(100.0, 0.8, 0.003 + 1e-7), u, TS, 0.0)
    # the one-sided differences agree: no kink at 3 samples (interpolating the command put one there)
    step = np.max(np.abs(base - below))
    assert step > 0
    np.testing.assert_allclose(base - below, above - base, rtol=0, atol=1e-3 * step)
    shifted = play(u, ActuatorModel(100.0, 0.8, 0.003))  # a whole-sample delay through the actuator model
    assert np.max(np.abs(base - shifted)) < 1e-15
