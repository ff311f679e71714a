"""The restart window without ROS: the run-up's continuity, the window's indexing at its edges, bad settings,
forces equal to full restarts' for a short-memory specimen, and the check widening the window for a long one."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rlt_actuator_sim.actuator import SecondOrderActuator
from rlt_actuator_sim.simulated import SimulatedHardware
from rlt_actuator_sim.specimen import MaxwellDamper, ViscousDamper
from rlt_common.errors import ConfigError
from rlt_common.stream import Phase
from rlt_restart_module.core import ForceReady, RestartLoadingCore, StreamConfig, WindowChecked
from rlt_restart_module.cycle_builder import CycleBuilder
from rlt_restart_module.window import LoadSpan, WindowConfig, runup, runup_peaks, runup_state, shared

TS, DT, N = 0.001, 0.01, 10


@pytest.mark.parametrize('d0,x,v,T', [(0.0, 0.01, 0.05, 0.5), (0.002, -0.03, -0.2, 0.25), (0.0, 0.0, 0.1, 0.1)])
def test_the_run_up_starts_at_rest_and_joins_the_command_in_position_velocity_and_acceleration(d0, x, v, T):
    p, vel, acc = runup_state(d0, x, v, T, np.array([0.0, 1.0]))
    assert p[0] == pytest.approx(d0, abs=1e-12) and vel[0] == pytest.approx(0.0, abs=1e-12)
    assert acc[0] == pytest.approx(0.0, abs=1e-12)
    assert abs(p[1] - x) < 1e-9 and abs(vel[1] - v) < 1e-9 and abs(acc[1]) < 1e-9
    samples = round(T / TS)
    u = runup(d0, x, v, samples, TS)
    assert u.shape == (samples,) and u[0] == d0
    # the sampled run-up is the continuous one at j Ts
    np.testing.assert_allclose(u, runup_state(d0, x, v, T, np.arange(samples) / samples)[0], rtol=0, atol=1e-15)
    # and the discrete velocity across the joint (last run-up sample -> the window's first) is v to O(Ts^2)
    assert abs((x - u[-1]) / TS - v) < 1e-3 * max(1.0, abs(v))


def test_run_up_peaks_are_those_of_the_quintic():
    # From rest to rest over T the quintic's peak speed is 1.875 X / T and its peak acceleration 5.7735 X / T^2.
    vmax, amax = runup_peaks(0.0, 0.02, 0.0, 0.5)
    assert vmax == pytest.approx(1.875 * 0.02 / 0.5, rel=1e-12)
    assert amax == pytest.approx(10.0 / math.sqrt(3.0) * 0.02 / 0.25, rel=1e-12)


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-0.05, 0.05), v=st.floats(-0.2, 0.2), T=st.floats(0.05, 2.0))
def test_run_up_peaks_bound_the_run_up_everywhere(x, v, T):
    # the closed-form extrema against a dense grid: never below it, and above it only by the grid's error
    vmax, amax = runup_peaks(0.001, x, v, T)
    tau = np.linspace(0.0, 1.0, 200_001)
    _p, vel, acc = runup_state(0.001, x, v, T, tau)
    gv, ga = float(np.max(np.abs(vel))), float(np.max(np.abs(acc)))
    assert gv <= vmax * (1 + 1e-12) + 1e-15 and ga <= amax * (1 + 1e-12) + 1e-15
    # the grid misses a smooth extremum by O(h^2) of the curvature: (5e-6)^2 x |p''| <= 1e-9 of the scale
    assert vmax - gv <= 1e-9 * (abs(x - 0.001) / T + abs(v)) + 1e-15
    assert amax - ga <= 1e-9 * (abs(x - 0.001) / T**2 + abs(v) / T) + 1e-15


def _targets(i: int) -> np.ndarray:
    return 0.01 * np.sin(2 * np.pi * 0.7 * DT * np.arange(1, i + 1))


@pytest.mark.parametrize('steps,windowed', [(69, False), (70, True), (71, True), (300, True)])
def test_a_window_applies_once_the_history_covers_it_and_its_run_up(steps, windowed):
    # W = 0.5 s (50 steps), T_run = 0.2 s (200 samples): a cycle needs i dt >= 0.7 s, i >= 70.
    b = CycleBuilder(N, 100, 0.0)
    d = _targets(steps)
    load, span = b.windowed_load(d, 50, 200, TS)
    full = b.load(d)
    if not windowed:
        assert span == LoadSpan(0, 0, N * steps) and np.array_equal(load, full)
        return
    assert span == LoadSpan(200, N * (steps - 50), N * steps)
    assert len(load) == 200 + N * 50 + 1
    assert np.array_equal(load[200:], full[N * (steps - 50):])  # the window is the full load's tail, bit for bit
    assert load[0] == 0.0 and load[-1] == d[-1]


def test_shared_history_excludes_the_run_ups():
    cur, prev = LoadSpan(200, 10 * 21, 10 * 71), LoadSpan(200, 10 * 20, 10 * 70)
    a, b = shared(cur, prev)
    # the current window covers history 210 .. 710: its second half, 460 .. 700, is compared
    assert (a.start, a.stop) == (200 + 250, 200 + 490 + 1) and (b.start, b.stop) == (210 + 250, 210 + 491)
    full_cur, full_prev = LoadSpan(0, 0, 710), LoadSpan(0, 0, 700)
    a, b = shared(full_cur, full_prev)
    assert (a.start, a.stop, b.start, b.stop) == (0, 701, 0, 701)  # the paper's shared history 0 .. n (i-1)


@pytest.mark.parametrize('cfg,key', [
    (WindowConfig(window=-0.1), 'restart_window'),
    (WindowConfig(window=0.015), 'restart_window'),  # not a multiple of dt = 0.01 s
    (WindowConfig(window=0.5, runup_duration=0.0), 'runup_duration'),
    (WindowConfig(window=0.5, runup_duration=0.0005), 'runup_duration'),  # half a sample
    (WindowConfig(window=0.5, check_every=0), 'window_check_every'),
])
def test_bad_window_settings_are_refused_naming_the_parameter(cfg, key):
    with pytest.raises(ConfigError) as e:
        cfg.validate(DT, TS)
    assert key in str(e.value) and '\n' not in str(e.value)
    with pytest.raises(ConfigError, match=key):
        RestartLoadingCore(StreamConfig(window=cfg), paced=False)


def _drive(core, targets, specimen):
    hw = SimulatedHardware(SecondOrderActuator(100.0, 0.8, TS), specimen, 0.25)
    hw.activate()
    events, blocks = [], []
    core.add_target(1, targets[0], 0.0, len(targets))
    while not core.finished:
        sp = core.next_block(4096)
        assert sp is not None, 'stream stalled'
        blocks.append(sp)
        for ev in core.on_measurements(hw.apply(sp)):
            events.append(ev)
            if isinstance(ev, ForceReady) and ev.step < len(targets):
                core.add_target(ev.step + 1, targets[ev.step], ev.test_time, len(targets))
    return events, blocks


def _config(window: float, runup_duration: float = 0.2, check_every: int = 1000, **kw) -> StreamConfig:
    return StreamConfig(reset_duration=0.2, settle_time=kw.pop('settle_time', 0.2),
                        window=WindowConfig(window, runup_duration, check_every), **kw)


def test_a_viscous_damper_gives_the_full_restarts_forces_from_a_short_window():
    targets = _targets(150)
    full, _ = _drive(RestartLoadingCore(_config(0.0), paced=False), targets, ViscousDamper(4000.0, 0.5))
    win, blocks = _drive(RestartLoadingCore(_config(0.3, 0.2, 50), paced=False), targets, ViscousDamper(4000.0, 0.5))
    f_full = np.array([e.force for e in full if isinstance(e, ForceReady)])
    f_win = np.array([e.force for e in win if isinstance(e, ForceReady)])
    assert len(f_full) == len(f_win) == 150
    # the actuator's transient after the run-up decays as exp(-zeta wn t) = exp(-80 * 0.3): 4e-11 of it is left
    assert np.max(np.abs(f_win - f_full)) <= 1e-8 * np.max(np.abs(f_full))
    ready = [e for e in win if isinstance(e, ForceReady)]
    assert [e.window for e in ready[:49]] == [0.0] * 49 and all(e.window == 0.3 for e in ready[49:])
    checks = [e for e in win if isinstance(e, WindowChecked)]
    assert [c.cycle for c in checks] == [50, 100, 150] and all(c.passed for c in checks)  # first, then every 50th
    # a windowed cycle loads run-up + W + 1 samples, not the whole history
    load = sum(b.count for b in blocks if b.cycle == 120 and b.phase is Phase.LOAD)
    assert load == 200 + 300 + 1


def test_a_specimen_with_a_long_memory_makes_the_check_widen_the_window_until_the_forces_agree():
    targets = 0.01 * np.sin(2 * np.pi * 1.0 * DT * np.arange(1, 301))
    spec = dict(coefficient=20000.0, exponent=1.0, relaxation_time=0.3, sample_period=TS)
    full, _ = _drive(RestartLoadingCore(_config(0.0, settle_time=3.0), paced=False), targets, MaxwellDamper(**spec))
    win, _ = _drive(RestartLoadingCore(_config(0.05, 0.1, 100, settle_time=3.0), paced=False), targets,
                    MaxwellDamper(**spec))
    checks = [e for e in win if isinstance(e, WindowChecked)]
    failed = [c for c in checks if not c.passed]
    assert len(failed) >= 1 and checks[0].window == 0.05 and not checks[0].passed
    # each failure doubles W: 0.05 -> 0.1 -> 0.2 ...
    assert [c.window for c in failed] == [0.05 * 2 ** k for k in range(len(failed))]
    f_full = np.array([e.force for e in full if isinstance(e, ForceReady)])
    f_win = np.array([e.force for e in win if isinstance(e, ForceReady)])
    final = [e for e in win if isinstance(e, ForceReady)][-1].window
    assert final > 0.05
    peak = np.max(np.abs(f_full))
    late = slice(200, 300)  # after the window settled: within the judgment's 2 % of the peak
    assert np.max(np.abs(f_win[late] - f_full[late])) <= 0.02 * peak


@pytest.mark.parametrize('x,v', [(0.02, 0.05), (-0.01, 0.08), (0.0, -0.03)])
def test_the_smooth_reset_leaves_the_load_with_its_velocity_and_arrives_at_rest(x, v):
    b = CycleBuilder(N, 1000, 0.0, 'smooth')
    u = b.reset(x, v, TS)
    assert u.shape == (1000,) and u[-1] == 0.0
    vel = np.diff(np.concatenate(([x], u))) / TS
    assert abs(vel[0] - v) < 1e-3 * max(abs(v), 1e-3)  # no velocity step at the end of the load
    acc = np.diff(vel) / TS
    # at rest, and the acceleration fades out (O(1/N_r) of its peak at the last sample, not a step)
    assert abs(vel[-1]) < 1e-3 * np.max(np.abs(vel)) and abs(acc[-1]) < 1e-2 * np.max(np.abs(acc))
    # the paper's quadratic starts from rest instead: a velocity step of v
    q = CycleBuilder(N, 1000, 0.0, 'quadratic').reset(x, v, TS)
    assert abs((q[0] - x) / TS - v) > 0.5 * abs(v) or v == 0


def test_a_reset_too_fast_for_the_actuator_is_refused_by_the_plan():
    from rlt_bringup.case import load_case
    from rlt_bringup.plan import plan_run
    rc = load_case('paper-simulation').run_config('rlt-window', duration=2.0, settings={'restart_node': {
        'reset_profile': 'smooth', 'reset_duration': 0.01}})
    plan = plan_run(rc)
    with pytest.raises(ConfigError, match='reset_duration'):
        plan.check_limits(0.5, 500.0, 'case')
    ok = plan_run(load_case('paper-simulation').run_config('rlt-window', duration=2.0, settings={
        'restart_node': {'reset_profile': 'smooth'}}))
    ok.check_limits(0.5, 500.0, 'case')
    assert ok.peaks['reset'][1] < 0.2 * plan.peaks['reset'][1]


def test_successive_loads_share_their_history_and_equal_loads_built_afresh():
    b = CycleBuilder(N, 100, 0.001)
    d = _targets(400)
    handed = [b.load(d[:i]) for i in (1, 2, 57, 58, 200, 400, 399, 400)]
    for load, i in zip(handed, (1, 2, 57, 58, 200, 400, 399, 400)):
        assert np.array_equal(load, CycleBuilder(N, 100, 0.001).load(d[:i])), i  # bit for bit
        assert not load.flags.writeable
    other = d.copy()
    other[10] += 0.001  # another history: built again, the loads handed out unchanged
    assert np.array_equal(b.load(other[:300]), CycleBuilder(N, 100, 0.001).load(other[:300]))
    assert np.array_equal(handed[5], CycleBuilder(N, 100, 0.001).load(d))
