"""The controller protocol as a contract, without ROS: version 2 (tags, keys, the replay window, the handshake and
its declarations), what the bridge refuses and counts, the feedback-timing check, and the conformance kit
against the emulator and its deliberately broken variants."""

import os
import stat
import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rlt_actuator_sim import protocol as pr
from rlt_actuator_sim.actuator import SecondOrderActuator
from rlt_actuator_sim.channel import Channel
from rlt_actuator_sim.conformance import Kit
from rlt_actuator_sim.conformance_client import KitClient
from rlt_actuator_sim.controller import ControllerCore
from rlt_actuator_sim.controller_link import ControllerLink
from rlt_actuator_sim.controller_store import Defect
from rlt_actuator_sim.emulator import serve
from rlt_actuator_sim.link_account import BridgeStats, LinkOptions, RefusalLog
from rlt_actuator_sim.linkauth import KEY_BYTES, LinkKey, ReplayWindow, generate_key_file, new_nonce, read_key_file
from rlt_actuator_sim.protocol import Datagram, DatagramError, Flag, MessageType, NackReason
from rlt_actuator_sim.simulated import SimulatedHardware
from rlt_actuator_sim.specimen import ViscousDamper
from rlt_actuator_sim.timing_check import TimingCheck, step_statistic, timing_statistic, verdict
from rlt_actuator_sim.udp_bridge import open_bridge
from rlt_common.errors import ConfigError, SafetyError

TS = 0.001
KEY = bytes(range(KEY_BYTES))


def sim(initial: float = 0.0) -> SimulatedHardware:
    return SimulatedHardware(SecondOrderActuator(100.0, 0.8, TS, initial), ViscousDamper(4000.0, 0.5), 0.25)


def session_key() -> LinkKey:
    k = LinkKey(KEY)
    k.start_session(new_nonce(), new_nonce())
    return k


# -- version 2 datagrams --------------------------------------------------------------------------------
V2 = [Datagram(MessageType.HELLO, 1, flags=int(Flag.HANDSHAKE), values=np.array([TS, 0.1, 1.0]), nonce=b'n' * 16),
      Datagram(MessageType.WELCOME, 2, flags=int(Flag.HANDSHAKE | Flag.ACTIVE), values=np.array([TS, 0.0, 1.0]),
               timing=1, capacity=59, nonce=b'n' * 16, peer_nonce=b'c' * 16),
      Datagram(MessageType.COMMAND, 3, 10, 2, values=np.array([1e-3, 2e-3])),
      Datagram(MessageType.FEEDBACK, 4, 10, 1, values=np.array([[1e-3, 0.1, -5.0]])),
      Datagram(MessageType.NACK, 5, 7, reason=int(NackReason.WRONG_PERIOD), detail=2e-3),
      Datagram(MessageType.HEARTBEAT, 6, 99, flags=int(Flag.ACTIVE))]


@pytest.mark.parametrize('d', V2, ids=[d.type.name for d in V2])
def test_version_2_round_trips_and_every_altered_byte_is_refused(d):
    key = session_key()
    data = pr.encode(d, key)
    assert len(data) == pr.expected_length(d.type, d.count, d.flags, 2) and data[4] == 2
    e = pr.decode(data, key)
    assert (e.type, e.sequence, e.sample_index, e.count, e.version) == (d.type, d.sequence, d.sample_index, d.count, 2)
    np.testing.assert_array_equal(e.values, np.asarray(d.values, dtype=float).reshape(e.values.shape))
    assert (e.nonce, e.peer_nonce, e.timing, e.capacity, e.detail) == (d.nonce, d.peer_nonce, d.timing, d.capacity,
                                                                      d.detail)
    for i in range(len(data)):  # a flipped bit anywhere (header, payload or tag) is never accepted
        bad = bytearray(data)
        bad[i] ^= 0x10
        with pytest.raises(DatagramError):
            pr.decode(bytes(bad), key)
    with pytest.raises(DatagramError, match='this side has no key') as e1:
        pr.decode(data)
    assert e1.value.reason == 'no_key'
    other = LinkKey(bytes(KEY_BYTES))
    other.start_session(b'n' * 16, b'c' * 16)
    with pytest.raises(DatagramError, match='tag does not authenticate') as e2:
        pr.decode(data, other)
    assert e2.value.reason == 'bad_tag'


def test_a_session_datagram_of_another_session_is_refused():
    a, b = LinkKey(KEY), LinkKey(KEY)
    a.start_session(b'1' * 16, b'2' * 16)
    b.start_session(b'1' * 16, b'3' * 16)  # the same lab key, another controller nonce
    data = pr.encode(V2[2], a)
    assert pr.decode(data, a).type is MessageType.COMMAND
    with pytest.raises(DatagramError, match='tag does not authenticate'):
        pr.decode(data, b)


def test_key_files_are_private_and_checked(tmp_path):
    f = tmp_path / 'lab.key'
    generate_key_file(f)
    assert stat.S_IMODE(f.stat().st_mode) == 0o600 and len(read_key_file(f)) == KEY_BYTES
    with pytest.raises(ConfigError, match=f'{f}: exists; a key is never overwritten'):
        generate_key_file(f)
    os.chmod(f, 0o644)
    with pytest.raises(ConfigError, match=rf'{f}: the key file is open to others \(mode 0644\); chmod 600'):
        read_key_file(f)
    f.write_text('not a key\n')
    os.chmod(f, 0o600)
    with pytest.raises(ConfigError, match='not a key: 64 hex digits expected'):
        read_key_file(f)
    with pytest.raises(ConfigError, match='cannot read the key file'):
        read_key_file(tmp_path / 'missing.key')


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 5000), min_size=1, max_size=300))
def test_the_replay_window_accepts_each_sequence_number_once_and_nothing_too_old(seqs):
    w = ReplayWindow(64)
    seen: set[int] = set()
    highest = -1
    for s in seqs:
        kind = w.accept(s)
        if s > highest:
            assert kind == 'new'
        elif highest - s >= 64:
            assert kind == 'replayed'
        else:
            assert kind == ('repeated' if s in seen else 'new')
        seen.add(s)
        highest = max(highest, s)


# -- the controller's side of the checks --------------------------------------------------------------
def _link(key=KEY, allow_v1=False, initial=0.0):
    core = ControllerCore(sim(initial), 'accelerated')
    return core, ControllerLink(core, LinkKey(key) if key else None, allow_v1)


def _hello(bridge_key: LinkKey, period=TS, nonce=None):
    d = Datagram(MessageType.HELLO, 1, flags=int(Flag.HANDSHAKE), nonce=nonce or new_nonce(),
                 values=np.array([period, 0.1, 1.0]))
    return d, pr.encode(d, bridge_key)


BRIDGE = ('127.0.0.1', 40000)


def test_the_controller_opens_an_authenticated_session_and_refuses_forgeries_replays_and_strangers():
    core, link = _link()
    bk = LinkKey(KEY)
    hello, data = _hello(bk)
    (w, to), = link.receive(data, BRIDGE, 0.0)
    welcome = pr.decode(w, bk)
    assert to == BRIDGE and welcome.type is MessageType.WELCOME and welcome.nonce == hello.nonce
    assert welcome.timing == pr.FeedbackTiming.BEFORE_COMMAND and welcome.capacity == 59
    assert link.receive(data, BRIDGE, 0.01) == [(w, BRIDGE)]  # a repeated HELLO: the same WELCOME
    bk.start_session(hello.nonce, welcome.peer_nonce)
    cmd = pr.encode(Datagram(MessageType.COMMAND, 2, 0, 3, values=np.full(3, 1e-4)), bk)
    forged = cmd[:-1] + bytes([cmd[-1] ^ 1])
    assert link.receive(forged, BRIDGE, 0.02) == [] and core.next_sample == 0
    assert link.receive(cmd, ('127.0.0.1', 40001), 0.02) == [] and core.next_sample == 0  # not the session's bridge
    (fb, _), = link.receive(cmd, BRIDGE, 0.02)
    assert pr.decode(fb, bk).type is MessageType.FEEDBACK and core.next_sample == 3
    assert link.receive(cmd, BRIDGE, 0.03) == []  # the same bytes again: dropped, not answered from the store
    v1 = pr.encode(Datagram(MessageType.COMMAND, 3, 3, 1, values=np.array([1e-4])))
    assert link.receive(v1, BRIDGE, 0.03) == [] and core.next_sample == 3
    assert core.stats.refused == {'bad_tag': 1, 'stranger': 1, 'repeated': 1, 'unauthenticated': 1}
    (n, _), = link.receive(_hello(LinkKey(KEY), nonce=b'x' * 16)[1], BRIDGE, 0.04)  # displaced: refused
    assert pr.decode(n, LinkKey(KEY)).reason == NackReason.NOT_AT_REST and core.next_sample == 3
    assert link.receive(_hello(LinkKey(KEY), nonce=b'x' * 16)[1], BRIDGE, 0.05)  # a refused nonce: answered afresh
    (n, _), = link.receive(pr.encode(Datagram(MessageType.HELLO, 9, values=np.array([TS]))), BRIDGE, 0.06)
    assert pr.decode(n).reason == NackReason.AUTH and link.version == 2  # no downgrade to version 1


def test_a_hello_that_opened_a_session_cannot_open_another_and_a_refused_one_changes_nothing():
    core, link = _link()
    first = _hello(LinkKey(KEY))[1]
    h2, second = _hello(LinkKey(KEY))
    (w1, _), = link.receive(first, BRIDGE, 0.0)
    (n, _), = link.receive(second, ('127.0.0.1', 40002), 0.5)  # the session's bridge is alive: in use
    assert pr.decode(n, LinkKey(KEY)).reason == NackReason.BUSY and link.peer == BRIDGE
    (w2, _), = link.receive(second, ('127.0.0.1', 40002), 1.5)  # silent past the watchdog: a new bridge takes over
    assert link.peer == ('127.0.0.1', 40002) and w1 != w2
    assert link.receive(first, BRIDGE, 1.6) == [] and core.stats.refused == {'in_use': 1, 'replayed': 1}
    assert link.receive(second, ('127.0.0.1', 40002), 1.7) == [(w2, ('127.0.0.1', 40002))]  # its WELCOME lost
    core.hw.actuator.state[:] = [1e-3, 0.0]
    heard, period = core._last_heard, core.heartbeat_period
    hello = Datagram(MessageType.HELLO, 5, flags=int(Flag.HANDSHAKE), nonce=new_nonce(), values=np.array([TS, 0.02,
                                                                                                            1.0]))
    (n, to), = link.receive(pr.encode(hello, LinkKey(KEY)), ('127.0.0.1', 40009), 5.0)
    assert to == ('127.0.0.1', 40009) and pr.decode(n, LinkKey(KEY)).reason == NackReason.NOT_AT_REST
    assert (core._last_heard, core.heartbeat_period) == (heard, period)  # the refused HELLO disturbed nothing
    bk = LinkKey(KEY)
    bk.start_session(h2.nonce, pr.decode(w2, bk).peer_nonce)
    fb = pr.encode(Datagram(MessageType.FEEDBACK, 6, 0, 1, values=np.zeros((1, 3))), bk)
    assert link.receive(fb, ('127.0.0.1', 40002), 5.0) == [] and core.stats.refused['direction'] == 1


def test_a_hello_the_controller_cannot_authenticate_is_refused_with_an_unauthenticated_nack_auth():
    core, link = _link()
    (n, _), = link.receive(_hello(LinkKey(bytes(KEY_BYTES)))[1], BRIDGE, 0.0)  # another key
    nack = pr.decode(n)
    assert nack.version == 1 and nack.reason == NackReason.AUTH and not core.active
    core, link = _link(key=None)
    (n, _), = link.receive(_hello(LinkKey(KEY))[1], BRIDGE, 0.0)  # this controller has no key
    assert pr.decode(n).reason == NackReason.AUTH
    v1_hello = pr.encode(Datagram(MessageType.HELLO, 1, values=np.array([TS])))
    (n, _), = link.receive(v1_hello, ('10.1.2.3', 40000), 0.0)  # version 1 from another host: refused
    assert pr.decode(n).reason == NackReason.AUTH and not core.active
    (w, _), = link.receive(v1_hello, BRIDGE, 0.0)  # from loopback, to a controller without a key, it is allowed
    assert pr.decode(w).type is MessageType.WELCOME and core.active
    core, link = _link()
    (n, _), = link.receive(v1_hello, BRIDGE, 0.0)  # a controller with a key speaks version 2 only
    assert pr.decode(n).reason == NackReason.AUTH and not core.active


def test_a_wrong_period_is_refused_naming_the_controllers_period():
    core, link = _link()
    bk = LinkKey(KEY)
    hello, data = _hello(bk, period=2e-3)
    (n, _), = link.receive(data, BRIDGE, 0.0)
    nack = pr.decode(n, bk)
    assert nack.reason == NackReason.WRONG_PERIOD and nack.detail == TS and nack.nonce == hello.nonce


# -- the bridge's side ---------------------------------------------------------------------------------
class Emulator:
    """``rlt emulator``'s loop in a thread, on a free loopback port."""

    def __init__(self, key=KEY, initial=0.0, defect=Defect.NONE, clock='accelerated', hostile=0.0):
        self.core = ControllerCore(sim(initial), clock, defect=defect)
        self.link = ControllerLink(self.core, LinkKey(key) if key else None)
        self.ch = Channel(('127.0.0.1', 0))
        self.port = self.ch.address[1]
        self.stop = threading.Event()
        self.thread = threading.Thread(target=serve, args=(self.core, self.ch, self.stop.is_set),
                                       kwargs={'link': self.link, 'hostile': hostile}, daemon=True)
        self.thread.start()

    def close(self):
        self.stop.set()
        self.thread.join(timeout=5)
        self.ch.close()


@pytest.fixture
def emulator():
    made = []

    def make(**kw):
        made.append(Emulator(**kw))
        return made[-1]
    yield make
    for e in made:
        e.close()


def test_the_bridge_checks_what_welcome_declares(emulator):
    e = emulator(initial=1e-3)
    br = open_bridge('127.0.0.1', e.port, 'stream', TS, 0.25, options=LinkOptions(key=LinkKey(KEY),
                                                                                  initial_position=0.0))
    with pytest.raises(SafetyError, match=r"rests at 0.001 m; the case's initial displacement is 0 m "
                                          r'\(actuator_node.initial_position, tolerance 0.0001 m\)'):
        br.activate()
    br.deactivate()
    e = emulator()
    br = open_bridge('127.0.0.1', e.port, 'stream', 2e-3, 0.25, options=LinkOptions(key=LinkKey(KEY)))
    with pytest.raises(SafetyError, match=r'refused the session: wrong period \(it runs at sample period 0.001 s, '
                                          r'the test at 0.002 s\)'):
        br.activate()
    br.deactivate()
    br = open_bridge('127.0.0.1', e.port, 'stream', TS, 0.25, options=LinkOptions(key=LinkKey(bytes(KEY_BYTES))))
    with pytest.raises(SafetyError, match=r'refused the session: auth \(no common authentication: the keys differ'):
        br.activate()
    br.deactivate()
    with pytest.raises(ConfigError, match=r'actuator_node: controller_key_file: needed for the controller at '
                                          r'10.0.0.9 \(not loopback\)'):
        open_bridge('10.0.0.9', 47000, 'stream', TS, 0.25)
    e.core.hw.actuator.state[:] = [0.0, 0.0]
    br = open_bridge('127.0.0.1', e.port, 'upload', TS, 0.25, options=LinkOptions(key=LinkKey(KEY)))
    br.activate()
    assert br.stats.version == 2 and br.controller_watchdog == 1.0 and br.up_cap == 175
    br.deactivate()


def test_sustained_refusals_abort_naming_the_reason_and_single_ones_are_logged_once_a_second():
    lines = []
    stats = BridgeStats()
    log = RefusalLog(stats, LinkOptions(refusal_min=20, refusal_limit=0.5, log=lines.append), 'host:1')
    stats.received = 100
    for _ in range(5):
        log.refuse('bad_tag', 'a forged FEEDBACK')
    for _ in range(50):
        log.refuse('repeated', 'a duplicate')  # benign: counted, not logged, not in the rate
    assert stats.refused == {'bad_tag': 5, 'repeated': 50} and stats.refused_total == 5
    assert len(lines) == 1 and 'refused a datagram (bad_tag): a forged FEEDBACK; 1 refused' in lines[0]
    with pytest.raises(SafetyError, match=r'controller link host:1: (\d+) of the last (\d+) datagrams refused '
                                          r'\(limit 50%\), most for length'):
        for _ in range(200):
            log.refuse('length', 'truncated')


# -- the feedback-timing check ----------------------------------------------------------------------------
def _motion(seed: int, n: int = 4000) -> np.ndarray:
    """Smooth commands as a restart load streams them: targets every 10 ms, interpolated to 1 kHz (m)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0, n * TS + 0.02, 0.01)
    x = np.convolve(np.cumsum(rng.normal(0, 1, len(t))), np.ones(20) / 20, 'same') * 1e-3
    return np.interp(np.arange(n) * TS, t, x)


def _measure(u: np.ndarray, late: bool, noise: float = 0.0, delay: int = 0, seed: int = 0) -> np.ndarray:
    d, _ = SecondOrderActuator(100.0, 0.8, TS).respond(np.concatenate([np.full(delay, u[0]), u, u[-1:]]))
    d = d[1:len(u) + 1] if late else d[:len(u)]  # late: sample k measured once command k has acted
    return d + np.random.default_rng(seed).normal(0, noise, len(d)) if noise else d


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_the_timing_check_tells_the_two_conventions_apart_on_a_normal_load(seed):
    u = _motion(seed, 1000)
    rho, z = timing_statistic(u, _measure(u, late=False))
    assert verdict(rho, z) == 'ok' and abs(rho) < 1e-6
    rho, z = timing_statistic(u, _measure(u, late=True))
    # one sample late, a second-order actuator's step response at sample 0 over sample 1: (wn Ts)^2/2 over 4x that
    assert verdict(rho, z) == 'abort' and rho == pytest.approx(0.264, abs=0.01) and z > 100


@pytest.mark.parametrize('seed', [1, 2, 3])
def test_the_timing_check_raises_no_false_alarm_with_noise_or_a_delay_and_says_so_when_it_cannot_tell(seed):
    u = _motion(seed)
    for d in (_measure(u, False, noise=1e-6, seed=seed), _measure(u, False, delay=2), _measure(u, True, delay=1)):
        assert verdict(*timing_statistic(u, d)) in ('ok', 'undecided')  # a delay hides the wrong timing (documented)
    assert verdict(*timing_statistic(np.zeros(2000), np.zeros(2000))) == 'undecided'
    check = TimingCheck(window=1000)
    for j in range(0, 4000, 250):  # blocks with gaps between them (held blocks are not fed)
        check.feed(2 * j, u[j:j + 250], _measure(u, True)[j:j + 250])
    found = check.evaluate()
    assert len(found) == 4 and all(verdict(r, z) == 'abort' for r, z, _ in found)


def test_the_kits_square_wave_decides_with_a_micrometre_of_noise():
    u = np.concatenate([np.zeros(100)] + [np.full(100, 5e-4 * (i % 2)) for i in range(100)])
    ok = step_statistic(u, _measure(u, False, noise=1e-6))
    late = step_statistic(u, _measure(u, True, noise=1e-6))
    assert verdict(*ok) == 'ok' and verdict(*late) == 'abort', (ok, late)


# -- the conformance kit ---------------------------------------------------------------------------------
def _kit(port: int, mode: str, key: bytes | None = KEY) -> dict[str, str]:
    """Each requirement's status; a failed or undecided one's detail after it (``FAIL: ...``)."""
    client = KitClient('127.0.0.1', port, TS, LinkKey(key) if key else None)
    try:
        return {r.rid: r.status if r.status == 'pass' else f'{r.status}: {r.detail}'
                for r in Kit(client, mode, key=key).run()}
    finally:
        client.close()


@pytest.mark.parametrize('mode', ['stream', 'upload'])
def test_the_emulator_passes_the_conformance_kit(emulator, mode):
    got = _kit(emulator().port, mode)
    assert got and all(s == 'pass' for s in got.values()), got
    assert len(got) == (20 if mode == 'stream' else 21)


@pytest.mark.slow
@pytest.mark.parametrize('mode,defect,failed', [
    ('stream', Defect.FEEDBACK_AFTER_COMMAND, {'R12'}), ('stream', Defect.HOLD_FIRST_SAMPLE, {'R10'}),
    ('stream', Defect.NO_HEARTBEAT, {'R3'}), ('upload', Defect.HOLD_FIRST_SAMPLE, {'U6'}),
    ('upload', Defect.NO_HEARTBEAT, {'R3'})])
def test_the_kit_fails_a_broken_controller_on_the_requirement_it_breaks(emulator, mode, defect, failed):
    got = _kit(emulator(defect=defect).port, mode)
    assert {k for k, s in got.items() if s != 'pass'} == failed, got


@pytest.mark.slow
def test_the_kit_passes_a_version_1_emulator_on_loopback_and_a_real_time_one_in_upload_mode(emulator):
    got = _kit(emulator(key=None).port, 'stream', key=None)
    assert all(s == 'pass' for s in got.values()) and 'R14' not in got, {k: s for k, s in got.items() if s != 'pass'}
    got = _kit(emulator(clock='realtime').port, 'upload')
    assert all(s == 'pass' for s in got.values()), {k: s for k, s in got.items() if s != 'pass'}


def test_forged_replayed_truncated_and_non_finite_feedback_is_refused_and_the_measurements_are_unchanged(emulator):
    from rlt_actuator_sim.hardware import play_block
    from rlt_common.stream import Phase, Setpoints
    u = 0.01 * np.sin(2 * np.pi * np.arange(40000) * TS)  # 2000 blocks: a replay 1100 datagrams old is possible
    got = {}
    for hostile in (0.0, 0.05):
        e = emulator(hostile=hostile)
        br = open_bridge('127.0.0.1', e.port, 'stream', TS, 0.25, options=LinkOptions(key=LinkKey(KEY)))
        br.activate()
        d = [play_block(br, Setpoints(cycle=1, attempt=1, phase=Phase.LOAD, sample_index=j, cycle_sample=j,
                                      count=20, command=u[j:j + 20])).force for j in range(0, 40000, 20)]
        got[hostile] = (np.concatenate(d), dict(br.stats.refused))
        br.deactivate()
    np.testing.assert_array_equal(got[0.05][0], got[0.0][0])
    assert got[0.0][1] == {}
    assert {k for k, n in got[0.05][1].items() if n > 0} >= {'bad_tag', 'replayed', 'length', 'non_finite'}, got
