"""The actuator side's drivers without ROS: which one plays a stream, and the accelerated driver's ends."""

import numpy as np
import pytest

from rlt_actuator_sim.backends import simulated_from_params
from rlt_actuator_sim.block_driver import BlockDriver
from rlt_actuator_sim.clocked_driver import ClockedDriver
from rlt_actuator_sim.drivers import make_driver
from rlt_actuator_sim.forward_driver import ForwardDriver
from rlt_actuator_sim.hardware import HardwareClock, HardwareInterface
from rlt_actuator_sim.params import ActuatorParams
from rlt_actuator_sim.udp_bridge import open_bridge
from rlt_common.errors import ProtocolError
from rlt_common.stream import Measurements, Phase, Setpoints


def _params(**kw):
    return ActuatorParams.validated(kw, 'test')


def _block(k, cmd, end=False):
    return Setpoints(cycle=1, attempt=1, phase=Phase.LOAD, sample_index=k, cycle_sample=k, count=len(cmd),
                     held=False, end_of_cycle=end, end_of_test=end, command=np.asarray(cmd, dtype=float))


class _Neither(HardwareInterface):
    """A hardware that plays blocks, but neither single ticks nor queued blocks."""

    initial_position = 0.0
    samples_played = 0

    def activate(self):
        pass

    def deactivate(self):
        pass

    def write(self, block):
        pass

    def read(self, timeout=0.0):
        return []


def test_the_driver_follows_the_clock_mode_and_the_hardware_clock():
    sim = simulated_from_params(_params())
    sim.activate()
    assert sim.clock is HardwareClock.HOST
    assert type(make_driver(sim, _params(), print, str)) is BlockDriver
    assert type(make_driver(sim, _params(clock='realtime'), print, str)) is ClockedDriver
    upload = open_bridge('127.0.0.1', 9, 'upload', 0.001, 0.25)  # not connected: only its clock is asked
    try:
        assert upload.clock is HardwareClock.OWN
        assert type(make_driver(upload, _params(clock='realtime'), print, str)) is ForwardDriver
        assert type(make_driver(upload, _params(), print, str)) is BlockDriver  # accelerated: a block at a time
    finally:
        upload.ch.close()
    with pytest.raises(ProtocolError, match='_Neither plays neither ticks of the host clock nor on a clock of its own'):
        make_driver(_Neither(), _params(clock='realtime'), print, str)


def test_block_driver_plays_checks_and_ends_with_the_stream():
    sim = simulated_from_params(_params())
    sim.activate()
    out: list[Measurements] = []
    d = make_driver(sim, _params(), out.append, lambda: '')
    u = 0.001 * np.sin(np.arange(200) * 0.05)
    d.push(_block(0, u[:100]))
    assert d.outcome is None and len(out) == 1 and out[0].setpoints.sample_index == 0
    d.push(_block(100, u[100:], end=True))
    assert d.outcome == (True, 'end of test after 200 samples; specimen at rest') and sim.samples_played == 200
    ref = simulated_from_params(_params())
    ref.activate()
    # the same model playing the same commands as one block: equal to rounding (lfilter's sums split differently)
    np.testing.assert_allclose(np.concatenate([m.force for m in out]), ref.apply(_block(0, u)).force,
                               rtol=0, atol=1e-9 * np.abs(ref.damper.force(np.array([0.1]))).max())


def test_block_driver_refuses_a_violation_and_returns_to_rest_within_the_bounds():
    p = _params(abort_velocity=0.02, abort_acceleration=2.0)
    sim = simulated_from_params(p)
    sim.activate()
    out: list[Measurements] = []
    d = make_driver(sim, p, out.append, lambda: '')
    d.push(_block(0, np.arange(1, 41) * 1e-4))        # 4 mm at 0.1 m/s
    d.push(_block(40, 0.004 + np.full(10, 0.0006)))    # 0.6 m/s: beyond the 0.5-m/s velocity limit
    assert len(out) == 1 and d.outcome is not None and not d.outcome[0]
    assert 'velocity limit' in d.outcome[1] and 'specimen returned to the initial state' in d.outcome[1]
    ret = d.abort_block
    assert ret is not None and ret.setpoints.sample_index == 40 and ret.setpoints.command[-1] == 0.0
    u = np.concatenate(([0.0039, 0.004], ret.setpoints.command))
    v, a = np.diff(u) / 0.001, np.diff(u, 2) / 0.001 ** 2
    # braking from the 0.1 m/s it moved at, within abort_acceleration, never faster than that on the way back
    assert np.abs(a).max() <= 2.0 * (1 + 1e-6) and np.abs(v[1:]).max() <= 0.1 * (1 + 1e-9)
    assert abs(sim.actuator.state[0]) < 1e-4
    d.push(_block(40 + ret.setpoints.count, [0.0]))    # after the end nothing more is played
    assert len(out) == 1
