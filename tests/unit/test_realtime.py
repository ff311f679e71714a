"""Real-time pieces without ROS: loop statistics, the look-ahead player, and the paced stream core."""

import math
import time

import numpy as np
import pytest

from rlt_actuator_sim.actuator import SecondOrderActuator
from rlt_actuator_sim.playback import Player
from rlt_actuator_sim.simulated import SimulatedHardware
from rlt_actuator_sim.specimen import ViscousDamper
from rlt_common.errors import SafetyError
from rlt_common.looptiming import (
    BINS_PER_DECADE,
    N_BINS,
    LoopStats,
    decode_histogram,
    encode_histogram,
    hist_percentile,
    sleep_until,
)
from rlt_common.safety import ReturnToRest
from rlt_common.stream import Measurements, Phase, Setpoints
from rlt_restart_module.core import ConventionalCore, CycleJudged, ForceReady, RestartLoadingCore, StreamConfig
from rlt_restart_module.judgment import Decision, JudgmentConfig

BIN_FACTOR = 10.0 ** (1.0 / BINS_PER_DECADE)  # a histogram percentile is at most this factor above the exact one


def hardware():
    hw = SimulatedHardware(SecondOrderActuator(100.0, 0.8, 0.001), ViscousDamper(4000.0, 0.5), 0.25)
    hw.activate()
    return hw


STOP = ReturnToRest(0.0, 0.05, 10.0, 0.001, settle_time=0.0).profile


def block(index, values, cycle=1, phase=Phase.LOAD, cycle_sample=0, held=False, count=None, end=False):
    v = np.atleast_1d(np.asarray(values, dtype=float))
    return Setpoints(cycle=cycle, attempt=1, phase=phase, sample_index=index, cycle_sample=cycle_sample,
                     count=count or len(v), held=held, end_of_cycle=end, end_of_test=end, command=v)


# -- loop statistics ---------------------------------------------------------------------------------------
def test_loop_stats_percentiles_bound_the_exact_ones():
    rng = np.random.default_rng(1)
    lat = np.concatenate([rng.lognormal(np.log(1e-4), 0.5, 20_000), rng.uniform(0.002, 0.06, 300), [0.0, -1e-5]])
    st = LoopStats(0.001, window=1000)
    for x in lat:
        st.add(float(x))
    for q in (50.0, 99.0, 99.9):
        exact = np.percentile(lat, q, method='inverted_cdf')
        assert exact <= st.percentile(q) <= exact * BIN_FACTOR
    assert st.max == lat.max() and st.ticks == len(lat)
    assert st.misses == int(np.count_nonzero(lat > 0.001))
    s = st.summary()
    assert s['window_lateness_max_s'] == lat[-1000:].max()
    assert s['window_lateness_p99_s'] == pytest.approx(np.percentile(lat[-1000:], 99.0), rel=1e-12)
    assert np.array_equal(decode_histogram(encode_histogram(st.hist)), np.asarray(st.hist))
    assert math.isnan(hist_percentile(np.zeros(N_BINS, dtype=int), 50.0))


def test_loop_stats_period_and_bad_histogram_text():
    st = LoopStats(0.01)
    for k in range(5):
        st.add(0.0, wake=1.0 + 0.01 * k + (0.002 if k == 3 else 0.0))
    s = st.summary()
    assert s['period_mean_s'] == pytest.approx(0.01, abs=1e-12)
    assert s['period_max_s'] == pytest.approx(0.012, abs=1e-12)
    assert s['period_min_s'] == pytest.approx(0.008, abs=1e-12)
    with pytest.raises(ValueError, match='bin 999 out of range'):
        decode_histogram('3:1 999:2')


def test_sleep_until_never_wakes_early():
    for spin in (0.0, 0.0002):
        deadline = time.monotonic() + 0.003
        assert sleep_until(deadline, spin) >= deadline


# -- the player --------------------------------------------------------------------------------------------
def test_player_ticks_equal_block_playback():
    cmd = 0.01 * np.sin(np.linspace(0.0, 6.0, 300))
    blocks = [block(k, cmd[k:k + 10], cycle_sample=k) for k in range(0, 300, 10)]
    blocks.append(block(300, [cmd[-1]], phase=Phase.WAIT, held=True, count=40, cycle_sample=300))
    ref_hw = hardware()
    ref = [ref_hw.apply(b) for b in blocks]
    p = Player(hardware(), capacity=1000, starvation_ticks=10, stop=STOP)
    for b in blocks:
        p.push(b)
    got = []
    while len(got) < len(blocks):
        m = p.tick()
        if m is not None:
            got.append(m)
    assert p.stats.samples == 340 and p.stats.underruns == 0
    for a, b in zip(got, ref):
        assert a.setpoints is not None and a.underruns == 0
        np.testing.assert_allclose(a.force, b.force, rtol=1e-9, atol=1e-9)       # N
        np.testing.assert_allclose(a.displacement, b.displacement, rtol=1e-12, atol=1e-15)  # m


def test_underrun_holds_then_resumes_without_a_jump_and_is_reported():
    hw = hardware()
    p = Player(hw, capacity=100, starvation_ticks=50, stop=STOP)
    p.push(block(0, np.linspace(0.0, 0.009, 10)))
    outs = [p.tick() for _ in range(10)]
    assert outs[-1] is not None and outs[-1].underruns == 0
    for _ in range(3):  # the stream is late: hold the last command
        assert p.tick() is None
        assert p.last_command == pytest.approx(0.009)
    assert (p.stats.underruns, p.stats.underrun_events, p.stats.longest_starvation) == (3, 1, 3)
    p.push(block(10, np.linspace(0.010, 0.019, 10), cycle_sample=10))
    p.tick()
    assert p.last_command == pytest.approx(0.010)  # the stream resumes where it paused: no skipped samples
    outs = [p.tick() for _ in range(9)]
    assert outs[-1].underruns == 3 and outs[-1].setpoints.sample_index == 10
    assert p.stats.samples == 20 and p.stats.ticks == 23


def test_starvation_aborts_along_a_bounded_ramp_to_the_initial_state():
    hw = hardware()
    limit, d, v_max, a_max = 25, 0.02, 0.05, 2.0
    p = Player(hw, capacity=100, starvation_ticks=limit, stop=ReturnToRest(0.0, v_max, a_max, 0.001, settle_time=0.0))
    p.push(block(0, np.full(10, d)))
    played = []
    while not p.stopped:
        p.tick()
        played.append(p.last_command)
        assert len(played) < 5000
    assert 'starved for 25 ticks' in p.abort_reason and p.stats.underruns == limit
    ramp = np.array(played[10 + limit:])
    assert ramp[-1] == 0.0 and np.all(np.diff(ramp) <= 0.0)  # monotonic return from d to d_0, at rest there
    # Trapezoid from rest: cruise at v_max, accelerate and brake at a_max; 0.02 m takes d/v + v/a = 0.425 s.
    u = np.concatenate([[d, d], ramp, [0.0]])
    v = np.diff(u) / 0.001
    a = np.diff(v) / 0.001
    assert np.abs(v).max() <= v_max * (1 + 1e-9) and np.abs(a).max() <= a_max * (1 + 1e-6)
    assert len(ramp) == pytest.approx((d / v_max + v_max / a_max) / 0.001, abs=1)
    assert p.tick() is None and hw.samples_played == 10 + limit + len(ramp)  # stopped: nothing more moves


def test_player_refuses_overflow_gaps_and_bad_commands_before_playing_them():
    p = Player(hardware(), capacity=20, starvation_ticks=5, stop=STOP)
    p.push(block(0, np.zeros(15)))
    with pytest.raises(SafetyError, match=r'overflow the look-ahead buffer \(15 \+ 10 > buffer_depth 20'):
        p.push(block(15, np.zeros(10)))
    with pytest.raises(SafetyError, match='gap: expected sample 15, got 16'):
        p.push(block(16, np.zeros(2)))
    with pytest.raises(SafetyError, match='non-finite command'):
        p.push(block(15, [0.0, math.nan]))
    with pytest.raises(SafetyError, match='exceeds the stroke limit'):
        p.push(block(15, [0.3]))
    assert p.stats.level == 15 and p.stats.blocks == 1


def test_abort_before_the_first_block_moves_nothing():
    hw = hardware()
    p = Player(hw, capacity=20, starvation_ticks=5, stop=STOP)
    p.abort('operator stop')
    assert p.stopped and p.tick() is None and hw.samples_played == 0


# -- the paced stream core ---------------------------------------------------------------------------------
CFG = StreamConfig(reset_duration=0.02, settle_time=0.1, judgment=JudgmentConfig(0.02, 1.0, 2, 'abort'))


def test_paced_core_holds_only_when_asked():
    core = RestartLoadingCore(CFG, paced=True)
    assert core.next_block(50, hold=False) is None          # no target yet: nothing known
    sp = core.next_block(50, hold=True)
    assert sp.held and sp.count == 50 and sp.phase is Phase.WAIT and sp.command[0] == 0.0
    core.add_target(1, 0.01, 0.0, 2)
    sp = core.next_block(4, hold=False)
    assert sp.phase is Phase.LOAD and sp.count == 4 and sp.sample_index == 50


def _run_paced(core, targets, underrun_at=None, underruns=3):
    """Drive a paced core with the simulated hardware, injecting underruns on one block."""
    hw = hardware()
    events = []
    core.add_target(1, targets[0], 0.0, len(targets))
    while not core.finished:
        sp = core.next_block(10, hold=True)
        m = hw.apply(sp)
        if underrun_at is not None and (sp.cycle, sp.attempt, sp.cycle_sample) == underrun_at:
            m = Measurements(setpoints=sp, displacement=m.displacement, velocity=m.velocity, force=m.force,
                             underruns=underruns)
        for ev in core.on_measurements(m):
            events.append(ev)
            if isinstance(ev, ForceReady) and ev.step < len(targets):
                core.add_target(ev.step + 1, targets[ev.step], 0.0, len(targets))
    return events


def test_a_load_paused_by_underruns_is_repeated():
    targets = [0.004, 0.008, 0.01]
    events = _run_paced(RestartLoadingCore(CFG, paced=True), targets, underrun_at=(2, 1, 10))
    judged = [e for e in events if isinstance(e, CycleJudged)]
    assert [(e.cycle, e.attempt, e.decision, e.underruns) for e in judged] == [
        (1, 1, Decision.ACCEPT, 0), (2, 1, Decision.REPEAT, 3), (2, 2, Decision.ACCEPT, 0), (3, 1, Decision.ACCEPT, 0)]
    # A pause before a cycle's first sample is a longer wait at the initial state: not a disturbance.
    events = _run_paced(RestartLoadingCore(CFG, paced=True), targets, underrun_at=(2, 1, 0))
    assert all(e.decision is Decision.ACCEPT for e in events if isinstance(e, CycleJudged))


def test_rtht_flags_a_ramp_paused_midway_only():
    targets = [0.004, 0.008, 0.01]
    forces = [e for e in _run_paced(ConventionalCore(CFG, paced=True), targets, underrun_at=(2, 1, 0))
              if isinstance(e, ForceReady)]
    assert [f.flagged for f in forces] == [False, False, False]  # a pause before a ramp is the RTHT's own
    core = ConventionalCore(CFG, paced=True)
    core.add_target(1, 0.004, 0.0, 1)
    hw = hardware()
    flagged = None
    while not core.finished:
        sp = core.next_block(5, hold=True)  # 5-sample blocks: the ramp's second half can be paused
        m = hw.apply(sp)
        if sp.phase is Phase.LOAD and sp.cycle_sample == 5:
            m = Measurements(setpoints=sp, displacement=m.displacement, velocity=m.velocity, force=m.force, underruns=2)
        for ev in core.on_measurements(m):
            if isinstance(ev, ForceReady):
                flagged = ev.flagged
    assert flagged is True and core.stats.disturbed == 1 and core.stats.underruns == 2
