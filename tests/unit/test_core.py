"""Stream state machines driven with the simulated hardware, without ROS."""

import math

import numpy as np
import pytest

from rlt_actuator_sim.actuator import SecondOrderActuator
from rlt_actuator_sim.simulated import SimulatedHardware
from rlt_actuator_sim.specimen import ViscousDamper
from rlt_common.stream import Phase
from rlt_restart_module.core import (  # noqa: E501
    ConventionalCore,
    CycleJudged,
    ForceReady,
    RestartLoadingCore,
    StreamConfig,
    TestEnded,
)
from rlt_restart_module.judgment import Decision, JudgmentConfig


def hardware(force_noise=0.0):
    return SimulatedHardware(SecondOrderActuator(100.0, 0.8, 0.001), ViscousDamper(4000.0, 0.5), 0.25,
                             force_noise=force_noise, noise_seed=3)


def drive(core, targets, delay=0.0, block=256, hw=None):
    """Lock-step driver: target k+1 is given when force k is out. Returns (blocks, events)."""
    hw = hw or hardware()
    hw.activate()
    blocks, events = [], []
    core.add_target(1, targets[0], delay, len(targets))
    while not core.finished:
        sp = core.next_block(block)
        assert sp is not None, 'stream stalled'
        blocks.append(sp)
        for ev in core.on_measurements(hw.apply(sp)):
            events.append(ev)
            if isinstance(ev, ForceReady) and ev.step < len(targets):
                core.add_target(ev.step + 1, targets[ev.step], ev.test_time + delay, len(targets))
    return blocks, events


TARGETS = 0.01 * np.sin(np.linspace(0.3, 3.0, 20))


def test_restart_cycles_have_the_right_phases_and_period():
    cfg = StreamConfig(reset_duration=0.1, cycle_period=0.4)
    blocks, events = drive(RestartLoadingCore(cfg, paced=False), TARGETS, delay=0.023)
    forces = [e for e in events if isinstance(e, ForceReady)]
    assert [f.step for f in forces] == list(range(1, 21))
    for i in (1, 7, 20):
        cyc = [b for b in blocks if b.cycle == i]
        load = sum(b.count for b in cyc if b.phase is Phase.LOAD)
        reset = sum(b.count for b in cyc if b.phase is Phase.RESET)
        wait = sum(b.count for b in cyc if b.phase is Phase.WAIT and not b.end_of_test)
        assert load == 10 * i + 1 and reset == 100
        if i < 20:
            assert load + reset + wait == 400  # fixed 0.4-s period
    # Cycle 0 waits for the first target (23 ms); the force of step i is read at the load's last sample.
    assert sum(b.count for b in blocks if b.cycle == 0) == 23
    assert forces[0].command == TARGETS[0]
    assert all(f.attempts == 1 for f in forces)
    assert blocks[-1].end_of_test and blocks[-1].command[0] == 0.0


def test_restart_loading_equals_continuous_loading_from_rest():
    # Each cycle starts from rest, so reloading reproduces the continuous test's force exactly.
    _, ev_rlt = drive(RestartLoadingCore(StreamConfig(reset_duration=0.2, cycle_period=0.0, settle_time=0.3),
                                         paced=False), TARGETS)
    _, ev_rtht = drive(ConventionalCore(StreamConfig(reset_duration=0.2), paced=False), TARGETS)
    f1 = np.array([e.force for e in ev_rlt if isinstance(e, ForceReady)])
    f2 = np.array([e.force for e in ev_rtht if isinstance(e, ForceReady)])
    assert np.allclose(f1, f2, rtol=1e-9, atol=1e-9)


def test_rtht_pauses_while_the_next_target_is_late():
    blocks, events = drive(ConventionalCore(StreamConfig(reset_duration=0.05), paced=False), TARGETS, delay=0.023)
    waits = [b.count for b in blocks if b.phase is Phase.WAIT and not b.end_of_test]
    # First target at 23 ms: hold samples 0..22; later: force at tick k, next target usable from k + 23.
    assert waits[0] == 23 and set(waits[1:]) == {22}
    assert blocks[-2].phase is Phase.RESET and blocks[-2].command[-1] == 0.0


def test_noisy_cycles_are_repeated_then_aborted():
    cfg = StreamConfig(reset_duration=0.05, judgment=JudgmentConfig(tolerance=1e-6, max_attempts=2,
                                                                      exhausted_policy='abort'))
    blocks, events = drive(RestartLoadingCore(cfg, paced=False), TARGETS, hw=hardware(force_noise=5.0))
    judged = [e for e in events if isinstance(e, CycleJudged)]
    assert judged[0].decision is Decision.ACCEPT and math.isnan(judged[0].error)
    assert [j.decision for j in judged[1:3]] == [Decision.REPEAT, Decision.ABORT]
    end = [e for e in events if isinstance(e, TestEnded)][0]
    assert end.aborted and 'cycle 2' in end.reason
    assert blocks[-1].end_of_test and blocks[-1].command[0] == 0.0


def test_exhausted_attempts_accepted_with_flag():
    cfg = StreamConfig(reset_duration=0.05, judgment=JudgmentConfig(tolerance=1e-6, max_attempts=2,
                                                                      exhausted_policy='accept'))
    _, events = drive(RestartLoadingCore(cfg, paced=False), TARGETS[:5], hw=hardware(force_noise=5.0))
    forces = [e for e in events if isinstance(e, ForceReady)]
    assert len(forces) == 5 and all(f.flagged and f.attempts == 2 for f in forces[1:])


@pytest.mark.parametrize('bad', [math.nan, 0.3])
def test_bad_target_aborts_with_the_specimen_at_rest(bad):
    core = RestartLoadingCore(StreamConfig(reset_duration=0.05), paced=False)
    hw = hardware()
    hw.activate()
    core.add_target(1, 0.01, 0.0, 3)
    while not any(isinstance(e, ForceReady) for e in core.on_measurements(hw.apply(core.next_block(64)))):
        pass
    with pytest.raises(Exception, match='not finite|stroke') as exc:
        core.add_target(2, bad, 0.0, 3)
    core.abort(str(exc.value))
    last = None
    while not core.finished:
        last = core.next_block(64)
        core.on_measurements(hw.apply(last))
    assert core.ended.aborted and last.end_of_test and last.command[-1] == 0.0
    assert abs(hw.actuator.state[0]) < 1e-4
