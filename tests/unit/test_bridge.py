"""The controller bridge without ROS: protocol v1, the emulator's logic, and bridge + emulator on loopback
(with injected loss, duplication and reordering) against the simulated backend."""

import re
import struct
import threading
import time

import numpy as np
import pytest

from rlt_actuator_sim import protocol as pr
from rlt_actuator_sim.actuator import SecondOrderActuator
from rlt_actuator_sim.channel import Channel, Faults
from rlt_actuator_sim.emulator import ControllerCore, serve
from rlt_actuator_sim.hardware import play_block
from rlt_actuator_sim.protocol import Datagram, Flag, MessageType, NackReason
from rlt_actuator_sim.simulated import SimulatedHardware
from rlt_actuator_sim.specimen import ViscousDamper
from rlt_actuator_sim.udp_bridge import open_bridge
from rlt_common.errors import ConfigError, ProtocolError, SafetyError
from rlt_common.stream import Phase, Setpoints

TS = 0.001


def sim() -> SimulatedHardware:
    return SimulatedHardware(SecondOrderActuator(100.0, 0.8, TS), ViscousDamper(4000.0, 0.5), 0.25)


# -- protocol ------------------------------------------------------------------------------------------
ROUND_TRIPS = [
    Datagram(MessageType.HELLO, 7, values=np.array([TS])),
    Datagram(MessageType.WELCOME, 8, flags=int(Flag.ACTIVE), values=np.array([TS, 0.002])),
    Datagram(MessageType.COMMAND, 9, 1000, 3, values=np.array([0.001, 0.002, -0.003])),
    Datagram(MessageType.COMMAND, 10, 1003, 500, int(Flag.HOLD), values=np.array([0.004])),
    Datagram(MessageType.FEEDBACK, 11, 77, 2, int(Flag.ACTIVE | Flag.UNDERRUN),
             values=np.array([[0.001, 0.02, -150.0], [0.0011, 0.021, -152.5]])),
    Datagram(MessageType.UPLOAD, 12, 4096, 2, int(Flag.END), values=np.array([0.5e-3, 0.25e-3]), trajectory=3,
             block=1, blocks=2),
    Datagram(MessageType.UPLOAD_ACK, 13, count=2, values=np.array([0, 5]), trajectory=3, block=4),
    Datagram(MessageType.START, 14, 4096, trajectory=3),
    Datagram(MessageType.RESEND, 15, 4096, 56),
    Datagram(MessageType.HEARTBEAT, 16, 123456789012, flags=int(Flag.ACTIVE | Flag.PLAYING)),
    Datagram(MessageType.ABORT, 17, 42),
    Datagram(MessageType.NACK, 18, 1000, reason=int(NackReason.GAP)),
    Datagram(MessageType.BYE, 2**32 + 5, 99),  # the sequence number wraps at 2**32
]


@pytest.mark.parametrize('d', ROUND_TRIPS, ids=[d.type.name for d in ROUND_TRIPS])
def test_every_message_type_survives_a_round_trip(d):
    data = pr.encode(d)
    assert len(data) == pr.expected_length(d.type, d.count, d.flags)
    e = pr.decode(data)
    assert (e.type, e.sequence, e.sample_index, e.count, e.flags) == (d.type, d.sequence % 2**32, d.sample_index,
                                                                      d.count, d.flags)
    assert (e.trajectory, e.reason) == (d.trajectory, d.reason)
    if d.type is MessageType.UPLOAD:
        assert (e.block, e.blocks) == (d.block, d.blocks)
    np.testing.assert_array_equal(e.values, d.values)  # float64 on the wire: bit for bit


def _raw(t, count, flags=0, payload=b'', magic=b'RLTB', version=1):
    return pr.HEADER.pack(magic, version, t, flags, 1, 0, count) + payload


@pytest.mark.parametrize('data, message', [
    (b'RLTB\x01\x03', 'shorter than the 24-byte header'),
    (_raw(3, 1, payload=struct.pack('<d', 0.0), magic=b'XXXX'), "magic b'XXXX'"),
    (_raw(3, 1, payload=struct.pack('<d', 0.0), version=3), 'protocol version 3 is not supported'),
    (_raw(99, 0), 'unknown message type 99'),
    (_raw(3, 2, payload=struct.pack('<d', 0.0)), 'COMMAND datagram of 32 bytes; count 2 needs 40'),
    (_raw(3, 0), 'COMMAND at sample 0 carries no samples'),
    (_raw(3, 1, payload=struct.pack('<d', float('nan'))), 'non-finite command'),
    (_raw(4, 1, payload=struct.pack('<3d', 0.0, float('inf'), 0.0)), 'non-finite measurement'),
    (_raw(5, 1, payload=struct.pack('<IIId', 1, 2, 2, 0.0)), 'UPLOAD block 2 of a 2-block trajectory'),
    (_raw(1, 0, payload=struct.pack('<d', -1.0)), 'HELLO: periods .-1.0. must be finite numbers > 0'),
], ids=['short', 'magic', 'version', 'type', 'length', 'empty', 'nan-command', 'inf-feedback', 'block', 'period'])
def test_malformed_datagrams_are_refused_with_a_precise_error(data, message):
    with pytest.raises(ProtocolError, match=message.replace('(', r'\(').replace(')', r'\)')):
        pr.decode(data)


def test_encoder_refuses_non_finite_commands_and_wrong_counts():
    with pytest.raises(ProtocolError, match='non-finite value, not sent'):
        pr.encode(Datagram(MessageType.COMMAND, 1, 0, 1, values=np.array([np.nan])))
    with pytest.raises(ProtocolError, match='2 values for count 3'):
        pr.encode(Datagram(MessageType.COMMAND, 1, 0, 3, values=np.array([0.0, 0.0])))
    assert pr.command_capacity(1472) == 181 and pr.feedback_capacity(1472) == 60  # one Ethernet frame


def test_sequence_monitor_classifies_duplicates_reordering_and_gaps():
    m = pr.SequenceMonitor()
    kinds = [m.observe(s) for s in (1, 2, 4, 3, 4, 7, 5)]
    assert kinds == ['new', 'new', 'new', 'reordered', 'duplicate', 'new', 'reordered']
    assert (m.received, m.duplicates, m.reordered, m.gaps) == (7, 1, 2, 1 + 2)


def test_fault_injection_is_seeded_and_counted():
    rx = Channel(('127.0.0.1', 0))
    tx = Channel(('127.0.0.1', 0), rx.address, Faults(drop=0.2, duplicate=0.2, reorder=0.2, seed=5))
    try:
        for i in range(200):
            tx.send(struct.pack('<I', i))
        tx.release_held()
        got = []
        while (r := rx.receive(0.2)) is not None:
            got.append(struct.unpack('<I', r[0])[0])
    finally:
        rx.close()
        tx.close()
    assert tx.dropped > 20 and tx.duplicated > 20 and tx.reordered > 20
    assert len(got) == 200 - tx.dropped + tx.duplicated
    assert any(b < a for a, b in zip(got, got[1:]))  # some arrived out of order
    with pytest.raises(ConfigError, match='drop: must be in'):
        Faults(drop=1.0)


# -- bridge + emulator on loopback ---------------------------------------------------------------------
class Link:
    """An emulator serving on a loopback port in a thread, and a bridge to it."""

    def __init__(self, mode, faults_bridge=None, faults_controller=None, clock='accelerated', **bridge_kw):
        self.core = ControllerCore(sim(), clock, heartbeat_timeout=bridge_kw.pop('controller_timeout', 1.0))
        self.ch = Channel(('127.0.0.1', 0), faults=faults_controller)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=serve, args=(self.core, self.ch, self.stop.is_set), daemon=True)
        self.thread.start()
        self.bridge = open_bridge('127.0.0.1', self.ch.address[1], mode, TS, 0.25, faults=faults_bridge,
                                  **bridge_kw)

    def close(self):
        self.bridge.deactivate()
        self.stop.set()
        self.thread.join(timeout=5)
        self.ch.close()


def _blocks():
    """A load, a hold, a one-sample block and more load: 20 000 samples of a 0.5-Hz, 50-mm sine."""
    cmd = 0.05 * np.sin(2 * np.pi * 0.5 * np.arange(20000) * TS)
    k = 0
    for n in (4096, 4096, 1, 3000, 4096, 4711):
        held = n == 3000
        yield Setpoints(cycle=1, attempt=1, phase=Phase.WAIT if held else Phase.LOAD, sample_index=k, cycle_sample=0,
                        count=n, held=held, end_of_cycle=False, end_of_test=k + n == 20000,
                        command=cmd[k:k + 1] if held else cmd[k:k + n])
        k += n


FAULTS = Faults(drop=0.1, duplicate=0.1, reorder=0.1, seed=3)


@pytest.mark.parametrize('mode', ['stream', 'upload'])
@pytest.mark.parametrize('faulty', [False, True], ids=['clean', 'lossy'])
def test_bridge_and_emulator_equal_the_simulated_backend(mode, faulty):
    """Through the socket, with 10 % of the datagrams lost, duplicated and reordered in both directions, the
    measurements are the simulated backend's to rounding (block splitting changes only the order of sums)."""
    link = Link(mode, FAULTS if faulty else None, Faults(0.1, 0.1, 0.1, seed=4) if faulty else None)
    ref = sim()
    ref.activate()
    try:
        link.bridge.activate()
        for sp in _blocks():
            a, b = play_block(link.bridge, sp), ref.apply(sp)
            assert len(a.force) == len(b.force)
            np.testing.assert_allclose(a.force, b.force, rtol=0, atol=1e-9 * 1600)  # |R| <= 1.6 kN
            np.testing.assert_allclose(a.displacement, b.displacement, rtol=0, atol=1e-12 * 0.05)
            assert a.underruns == 0
    finally:
        link.close()
    st = link.bridge.stats
    assert link.core.stats.samples_played == 20000 and link.bridge.samples_played == 20000
    if faulty:  # the faults happened and were recovered from
        assert st.resent > 0 and st.timeouts > 0 and st.reordered > 0 and link.core.stats.duplicates > 0
    elif st.resent or st.timeouts or st.duplicates:
        # Nothing was lost on the clean link: a resend means an answer came later than the resend timeout, which
        # only a loaded host does (the test's own thread and the emulator's share the cores with other work);
        # the measured round trip says so, and nothing was malformed or refused.
        assert st.round_trip_max_s >= link.bridge.timeout, st
        assert st.malformed == 0 and not st.refused, st  # late copies may arrive stale or out of order


def test_delayed_datagrams_only_slow_the_exchange():
    """5 ms more latency each way (longer than the bridge's 2-ms resend timeout): answers come late and are
    resent for, duplicates are discarded, the measurements are unchanged."""
    link = Link('stream', Faults(delay=0.005), Faults(delay=0.005), timeout=0.002, max_retries=200)
    ref = sim()
    ref.activate()
    try:
        link.bridge.activate()
        for sp in list(_blocks())[:3]:
            t0 = time.monotonic()
            a, b = play_block(link.bridge, sp), ref.apply(sp)
            assert time.monotonic() - t0 >= 0.010  # one round trip at least
            np.testing.assert_allclose(a.force, b.force, rtol=0, atol=1e-9 * 1600)
    finally:
        link.close()
    assert link.bridge.stats.timeouts > 0 and link.bridge.stats.duplicates + link.bridge.stats.stale > 0


def test_realtime_streaming_plays_one_setpoint_per_call():
    link = Link('stream')
    ref = sim()
    ref.activate()
    try:
        link.bridge.activate()
        for u in 0.01 * np.sin(np.arange(300) * 0.02):
            assert link.bridge.step(float(u)) == pytest.approx(ref.step(float(u)), rel=1e-12, abs=1e-15)
    finally:
        link.close()
    # one command per setpoint; a command the bridge resent because its answer was late (a loaded host) is a
    # duplicate that the controller answers again and does not play: every sample is played once
    st = link.core.stats
    assert st.samples_played == 300 and st.commands == 300 + st.duplicates, st
    assert st.duplicates <= link.bridge.stats.resent, (st, link.bridge.stats)


@pytest.mark.parametrize('faulty', [False, True], ids=['clean', 'lossy'])
def test_realtime_upload_feeds_the_controller_clock_ahead(faulty):
    """Real time in upload mode: 10-ms blocks submitted 0.5 s ahead of the controller's 1-kHz clock (as the
    actuator node forwards them), started once 0.3 s is queued; with 5 % of the datagrams lost, duplicated and
    reordered both ways the lost ones are recovered well within the lead: no hold, and the measurements are
    the simulated backend's playing the same commands back to back."""
    f = Faults(0.05, 0.05, 0.05, seed=8) if faulty else None
    link = Link('upload', f, Faults(0.05, 0.05, 0.05, seed=9) if faulty else None, clock='realtime')
    link.core.starvation_ticks = 100_000  # a hold would show in the comparison; do not also abort on it
    n = 3000
    cmd = 0.01 * np.sin(np.arange(n) * 0.004)
    ref = sim()
    ref.activate()
    expect = ref.apply(Setpoints(cycle=1, attempt=1, phase=Phase.LOAD, sample_index=0, cycle_sample=0, count=n,
                                 held=False, end_of_cycle=False, end_of_test=True, command=cmd))
    got, held = {}, 0
    lead = 0.5  # s of commands submitted ahead of the controller's clock
    try:
        br = link.bridge
        br.activate()
        t0, k = time.monotonic(), 0
        deadline, last, stall = t0 + 30.0, t0, 0.0
        while len(got) < n:
            now = time.monotonic()
            assert now < deadline, f'{len(got)} of {n} samples back'
            stall, last = max(stall, now - last), now  # this process's longest stall, as its loop saw it
            while k < n and k < (time.monotonic() - t0) * 1000 + lead * 1000:
                br.write(Setpoints(cycle=1, attempt=1, phase=Phase.LOAD, sample_index=k, cycle_sample=k, count=10,
                                    held=False, end_of_cycle=False, end_of_test=k + 10 == n, command=cmd[k:k + 10]))
                k += 10
            if k >= 300 and not br._go:
                br.start()
            for m in br.read():
                held += m.underruns
                for j, idx in enumerate(range(m.setpoints.sample_index, m.setpoints.sample_index + 10)):
                    got[idx] = m.force[j]
            time.sleep(0.0005)
    finally:
        link.close()
    if held and stall >= lead - 0.1:
        # The emulator's clock runs in this process: a stall of the process longer than the lead (less 0.1 s for a
        # lost block's recovery, 20-ms timeouts) holds the controller for want of commands it was not yet sent.
        pytest.skip(f'the host stalled this process {stall:.2f} s, about the {lead} s lead: {held} holds')
    assert held == 0 and link.core.stats.underruns == 0, f'longest stall of this process {stall:.3f} s'
    np.testing.assert_allclose([got[i] for i in range(n)], expect.force, rtol=0, atol=1e-9 * 300)
    if faulty:
        assert link.bridge.stats.resent > 0 and link.bridge.stats.trajectories == n // 10


def test_bridge_refuses_what_must_not_leave_and_a_controller_that_is_not_there():
    link = Link('stream')
    port = link.ch.address[1]
    try:
        link.bridge.activate()
        with pytest.raises(SafetyError, match='exceeds the stroke limit 0.25 m'):
            link.bridge.write(Setpoints(cycle=1, attempt=1, phase=Phase.LOAD, sample_index=0, cycle_sample=0, count=2,
                                        held=False, end_of_cycle=False, end_of_test=False, command=np.array([0.0, 0.3])))
        with pytest.raises(SafetyError, match='non-finite command'):
            link.bridge.write(Setpoints(cycle=1, attempt=1, phase=Phase.LOAD, sample_index=0, cycle_sample=0, count=1,
                                        held=False, end_of_cycle=False, end_of_test=False, command=np.array([np.nan])))
        assert link.core.stats.commands == 0  # nothing reached the controller
    finally:
        link.close()
    nobody = open_bridge('127.0.0.1', port, 'stream', TS, 0.25, timeout=0.01, max_retries=3)
    with pytest.raises(SafetyError, match=r'no controller answers at 127.0.0.1:\d+ \(HELLO version 1 sent 4 times\)'):
        nobody.activate()


@pytest.mark.parametrize('mode', ['stream', 'upload'])
def test_a_controller_that_stops_answering_mid_test_is_lost_after_max_retries(mode):
    """One exchange in each mode: the controller answers a first block, then hangs. The next block's wait ends
    after ``max_retries`` resends of ``timeout`` each (well before the 5-s heartbeat timeout), naming what went
    unanswered; nothing is measured of it."""
    link = Link(mode, timeout=0.01, max_retries=5, heartbeat_timeout=5.0, controller_timeout=5.0)
    blocks = list(_blocks())
    try:
        link.bridge.activate()
        assert len(play_block(link.bridge, blocks[0]).force) == 4096
        link.stop.set()
        link.thread.join(timeout=5)
        t0 = time.monotonic()
        what = 'commands of samples 4096..8191' if mode == 'stream' else 'upload of trajectory 2 (samples 4096..)'
        with pytest.raises(SafetyError, match=rf'did not answer the {re.escape(what)} after 5 resends \(10 ms each; actuator_node'):
            play_block(link.bridge, blocks[1])
        assert time.monotonic() - t0 < 2.0
        assert link.core.stats.samples_played == 4096  # nothing of the second block was played
    finally:
        link.bridge._active = False
        link.bridge.deactivate()
        link.ch.close()


def test_a_silent_controller_is_detected_by_the_bridge():
    link = Link('stream', controller_timeout=5.0, heartbeat_timeout=0.3)
    try:
        link.bridge.activate()
        link.bridge.service()
        link.stop.set()          # the controller process hangs: no heartbeat, no answer
        link.thread.join(timeout=5)
        deadline = time.monotonic() + 5.0
        with pytest.raises(SafetyError, match=r'silent for 0\.\d+ s \(heartbeat_timeout 0.3 s\)'):
            while time.monotonic() < deadline:
                link.bridge.service()
                time.sleep(0.02)
    finally:
        link.bridge._active = False
        link.bridge.deactivate()
        link.ch.close()


# -- the emulated controller's own safety -------------------------------------------------------------
def _session(core, now=0.0):
    out = core.handle(pr.encode(Datagram(MessageType.HELLO, 1, values=np.array([TS]))), now)
    assert out[0].type is MessageType.WELCOME


def test_silent_bridge_makes_the_controller_return_to_rest_within_bounds_then_refuse_until_at_rest():
    core = ControllerCore(sim(), 'realtime', heartbeat_timeout=0.5, abort_velocity=0.05, abort_acceleration=2.0)
    _session(core)
    ramp_up = 0.02 * np.linspace(0, 1, 400) ** 2  # moving at 0.1 m/s when the bridge goes silent
    core.handle(pr.encode(Datagram(MessageType.COMMAND, 2, 0, 400, values=ramp_up)), 0.1)
    assert not core.watchdog(0.55) or not core.aborted
    core.watchdog(0.7)
    assert core.aborted and 'no datagram from the bridge' in core.abort_reason
    commands = [ramp_up[-2], ramp_up[-1]]
    while core.moving:
        core.tick(1.0)
        commands.append(core._last_command)
    u = np.array(commands)
    v = np.diff(u) / TS
    a = np.diff(v) / TS
    assert u[-1] == 0.0 and np.abs(a).max() <= 2.0 * (1 + 1e-6)
    assert np.abs(v).max() <= max(0.05, abs(v[0])) * (1 + 1e-9)  # brakes first from 0.1 m/s, then <= 0.05
    hb = core.watchdog(1.05)[0]
    assert hb.flags & Flag.ABORTED and not hb.flags & Flag.ABORTING
    assert core.watchdog(10.0) == [] and not core.active  # the bridge is gone: the aborted session ends
    # at rest at d_0 now: a new session is accepted, from rest
    _session(core, 11.0)
    assert not core.aborted and core.next_sample == 0


def test_controller_refuses_a_session_while_not_at_rest():
    core = ControllerCore(sim(), 'accelerated')
    core.hw.actuator.state[:] = [0.003, 0.0]  # left displaced by something else
    out = core.handle(pr.encode(Datagram(MessageType.HELLO, 1, values=np.array([TS]))), 0.0)
    assert out[0].type is MessageType.NACK and out[0].reason == NackReason.NOT_AT_REST
    link_core = ControllerCore(sim(), 'accelerated')
    link_core.hw.actuator.state[:] = [0.0, 0.01]  # still moving
    out = link_core.handle(pr.encode(Datagram(MessageType.HELLO, 1, values=np.array([TS]))), 0.0)
    assert out[0].reason == NackReason.NOT_AT_REST


def test_controller_answers_gaps_duplicates_and_malformed_datagrams():
    core = ControllerCore(sim(), 'accelerated')
    _session(core)
    cmd = lambda i, n: pr.encode(Datagram(MessageType.COMMAND, 5 + i, i, n, values=np.full(n, 1e-3)))  # noqa: E731
    skip = core.handle(cmd(10, 5), 0.1)
    assert skip[0].type is MessageType.NACK and skip[0].reason == NackReason.GAP and skip[0].sample_index == 0
    first = core.handle(cmd(0, 10), 0.1)
    again = core.handle(cmd(0, 10), 0.1)  # a duplicate: the stored feedback, nothing played twice
    assert [d.type for d in first] == [d.type for d in again] == [MessageType.FEEDBACK]
    np.testing.assert_array_equal(first[0].values, again[0].values)
    assert core.next_sample == 10 and core.stats.duplicates == 1
    assert core.handle(b'garbage that is not a datagram', 0.1) == [] and core.stats.malformed == 1
