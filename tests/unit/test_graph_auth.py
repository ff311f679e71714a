"""Authentication of the graph's messages (rlt_common.graphauth), the run key and session files, the
configuration hash of a run across hosts (rlt_common.params, rlt_bringup.remote): no ROS graph."""

import os

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from hypothesis import given
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import String

from rlt_bringup.remote import (
    mark_session_used,
    multi_host_options,
    parse_remote,
    read_session_file,
    write_session_file,
)
from rlt_common.commandauth import COMMAND_FRESHNESS, command_guard, command_signer
from rlt_common.errors import ConfigError
from rlt_common.graphauth import (
    AUTH_KEY,
    GraphKey,
    Layout,
    Order,
    Verdict,
    publisher_id,
    sequence_of,
    session_of,
    strip_auth,
)
from rlt_common.keys import generate_key_file
from rlt_common.ledger import authenticated
from rlt_common.params import config_hash, first_difference, run_configuration
from rlt_msgs.msg import (
    Heartbeat,
    LoadingTarget,
    MeasurementBlock,
    NumericalState,
    PublicationCount,
    RecordProgress,
    RestoringForce,
    SetpointBlock,
    TestStatus,
)
from rlt_numerical.params import PARAMETERS as NUMERICAL


def _sealed(key: GraphKey, topic: str, msg, sealer=None) -> bytes:
    sealer = sealer or key.sealer(topic)
    sealer.stamp(msg)
    return sealer.seal(serialize_message(msg))


def _block(n: int = 10) -> SetpointBlock:
    m = SetpointBlock()
    m.session, m.cycle, m.sample_count, m.command = 0x1234, 3, n, [0.001 * i for i in range(n)]
    return m


def test_the_graph_types_and_only_they_are_authenticated():
    assert all(authenticated(t) for t in (SetpointBlock, MeasurementBlock, LoadingTarget, RestoringForce, TestStatus,
                                          Heartbeat, PublicationCount, RecordProgress, DiagnosticArray))
    assert not authenticated(NumericalState) and not authenticated(String)  # records, recorded as they are


def test_a_sealed_message_verifies_once_and_deserializes_unchanged():
    key = GraphKey(os.urandom(32))
    data = _sealed(key, '/rlt/setpoints', _block())
    v = key.verifier('/rlt/setpoints')
    assert v.check(data) is Verdict.OK
    assert v.check(data) is Verdict.REPLAYED  # the same message again: a replay
    m = deserialize_message(data, SetpointBlock)
    assert list(m.command) == list(_block().command) and m.auth_sequence == 1 and bytes(m.auth_tag) == data[-32:]
    assert sequence_of(data) == 1


@given(st.integers(min_value=0, max_value=10**6), st.integers(min_value=0, max_value=7))
def test_any_flipped_bit_is_refused(position, bit):
    key = GraphKey(b'k' * 32)
    data = bytearray(_sealed(key, '/rlt/target', LoadingTarget(session=7, step=3, displacement=0.01)))
    data[position % len(data)] ^= 1 << bit
    assert key.verifier('/rlt/target').check(bytes(data)) is Verdict.UNAUTHENTICATED


def test_other_key_other_topic_no_tag_and_garbage_are_refused():
    key, other = GraphKey(os.urandom(32)), GraphKey(os.urandom(32))
    data = _sealed(key, '/rlt/restoring_force', RestoringForce(session=1, step=1, force=2.0))
    assert other.verifier('/rlt/restoring_force').check(data) is Verdict.UNAUTHENTICATED
    assert key.verifier('/rlt/target').check(data) is Verdict.UNAUTHENTICATED  # not moved between topics
    assert key.verifier('/rlt/restoring_force').check(serialize_message(RestoringForce())) is Verdict.UNAUTHENTICATED
    v = key.verifier('/x')
    for junk in (b'', b'\x00\x01', os.urandom(100)):
        assert v.check(junk) is Verdict.UNAUTHENTICATED
    assert v.counts[Verdict.UNAUTHENTICATED] == 3 and v.refused == 3


def test_reordering_within_the_window_is_accepted_and_old_ones_refused():
    key = GraphKey(os.urandom(32))
    s = key.sealer('/rlt/setpoints')
    msgs = [_sealed(key, '/rlt/setpoints', _block(2), s) for _ in range(5)]
    v = key.verifier('/rlt/setpoints', window=3)
    assert [v.check(msgs[i]).value for i in (0, 2, 1, 4, 1, 0)] == ['ok', 'ok', 'ok', 'ok', 'replayed', 'replayed']
    assert v.check(msgs[3]) is Verdict.OK


def test_a_forged_high_sequence_cannot_move_the_window():
    key = GraphKey(os.urandom(32))
    forged = bytearray(_sealed(key, '/t', _block(1)))
    forged[-40:-32] = (10**12).to_bytes(8, 'little')  # tag no longer matches
    v = key.verifier('/t')
    assert v.check(bytes(forged)) is Verdict.UNAUTHENTICATED
    assert v.check(_sealed(key, '/t', _block(1))) is Verdict.OK  # sequence 1 still accepted


def test_key_fingerprint_is_stable_and_not_the_key():
    k = os.urandom(32)
    assert GraphKey(k).fingerprint == GraphKey(k).fingerprint != GraphKey(os.urandom(32)).fingerprint
    assert k.hex()[:16] != GraphKey(k).fingerprint
    with pytest.raises(ValueError, match='bytes; 32 expected'):
        GraphKey(b'short')


def test_key_file_mode_is_checked(tmp_path):
    f = tmp_path / 'run.key'
    generate_key_file(f)
    assert oct(f.stat().st_mode & 0o777) == '0o600'
    GraphKey.from_file(f)
    f.chmod(0o644)
    with pytest.raises(ConfigError, match='open to others'):
        GraphKey.from_file(f)


def test_session_files(tmp_path):
    f = tmp_path / 's'
    session = write_session_file(f)
    assert read_session_file(f, unused=True) == session
    with pytest.raises(ConfigError, match='never overwritten'):
        write_session_file(f)
    mark_session_used(f, tmp_path)
    assert read_session_file(f) == session  # a remote node may still read it
    with pytest.raises(ConfigError, match=f'{f}: this session was used by the run'):
        read_session_file(f, unused=True)
    with pytest.raises(ConfigError, match='cannot read the session file'):
        read_session_file(tmp_path / 'none')


@given(text=st.text(max_size=40))
def test_a_garbage_session_file_is_one_line_naming_it(tmp_path_factory, text):
    f = tmp_path_factory.mktemp('s') / 'session'
    f.write_text(text, errors='replace')
    try:
        s = read_session_file(f)
    except ConfigError as exc:
        assert str(f) in str(exc) and '\n' not in str(exc)
    else:
        assert 1 <= s < 2**63


def test_remote_options(tmp_path, monkeypatch):
    assert parse_remote('numerical_node, actuator_node') == ('numerical_node', 'actuator_node')
    for bad, why in (('numerical', 'not a node'), ('numerical_node,numerical_node', 'once'), ('', 'once'),
                     ('numerical_node,actuator_node,restart_node', 'every node remote')):
        with pytest.raises(ConfigError, match=why):
            parse_remote(bad)
    key, session = tmp_path / 'k', tmp_path / 's'
    generate_key_file(key)
    write_session_file(session)
    with pytest.raises(ConfigError, match='needs --session-file and --key-file'):
        multi_host_options('numerical_node', None, key, ['rlt'])
    with pytest.raises(ConfigError, match='give --method'):
        multi_host_options('numerical_node', session, key, ['rlt', 'rtht'])
    monkeypatch.delenv('ROS_DOMAIN_ID', raising=False)
    with pytest.raises(ConfigError, match='ROS_DOMAIN_ID'):
        multi_host_options('numerical_node', session, key, ['rlt'])
    monkeypatch.setenv('ROS_DOMAIN_ID', '9')
    hosts = multi_host_options('numerical_node', session, key, ['rlt'])
    assert hosts.remote == ('numerical_node',) and hosts.session == read_session_file(session)


def test_config_hash_names_the_first_difference():
    base = run_configuration(NUMERICAL, {'dt': 0.01, 'key_file': '/a/k', 'resume_file': ''})
    assert 'key_file' not in base  # a host-local path
    same = run_configuration(NUMERICAL, {'dt': 0.01, 'key_file': '/other/host/k'})
    assert config_hash(base, 'f1') == config_hash(same, 'f1') != config_hash(base, 'f2')
    other = run_configuration(NUMERICAL, {'dt': 0.005})
    assert config_hash(other, 'f1') != config_hash(base, 'f1')
    assert first_difference(base, other) == 'dt: 0.01 here, 0.005 there'
    assert first_difference(base, dict(base)) is None
    assert first_difference(base, {}).endswith('not declared there')


def test_the_hosts_launch_roles_split_one_graph(tmp_path):
    from rlt_bringup.launch_plan import plan
    from rlt_bringup.remote import expected_hash
    key, session = tmp_path / 'k', tmp_path / 's'
    generate_key_file(key)
    sid = write_session_file(session)
    num = plan('paper-simulation', 'rlt', bag=str(tmp_path / 'n'), role='numerical', session_file=str(session),
               key_file=str(key))
    lab = plan('paper-simulation', 'rlt', bag=str(tmp_path / 'l'), role='lab', session_file=str(session),
               key_file=str(key))
    assert [p.name for p in num.processes] == ['numerical_node']
    assert [p.name for p in lab.processes] == ['recorder_node', 'actuator_node', 'restart_node', 'start_gate']
    fp = GraphKey.from_file(key).fingerprint
    # the numerical host runs exactly what the lab host's runner would check it against
    assert expected_hash('numerical_node', num.parameters, fp) == expected_hash('numerical_node', lab.parameters, fp)
    for name in ('numerical_node', 'restart_node', 'actuator_node'):
        assert lab.parameters[name]['ros__parameters']['session'] == sid
        assert lab.parameters[name]['ros__parameters']['key_file'] == str(key.resolve())
    with pytest.raises(ConfigError, match='needs session_file and key_file'):
        plan('paper-simulation', 'rlt', bag=str(tmp_path / 'x'), role='lab')
    with pytest.raises(ConfigError, match="'gpu': expected one of all, numerical, lab"):
        plan('paper-simulation', 'rlt', bag=str(tmp_path / 'y'), role='gpu')


def test_a_node_takes_each_message_only_as_the_next_of_its_publisher():
    """An authentic copy that arrives before the messages ahead of it (an intruder on a faster path) is
    refused; the same copy as the very next message is the message itself."""
    key = GraphKey(os.urandom(32))
    s = key.sealer('/rlt/setpoints')
    msgs = [_sealed(key, '/rlt/setpoints', _block(2), s) for _ in range(6)]
    v = key.verifier('/rlt/setpoints', in_order=True)
    assert v.check(msgs[1]) is Verdict.OK  # the first seen: a late joiner's history may start anywhere
    assert v.check(msgs[3]) is Verdict.REPLAYED  # ahead of 2, still in flight from the publisher
    assert v.check(msgs[2]) is Verdict.OK and v.check(msgs[3]) is Verdict.OK
    assert v.check(msgs[3]) is Verdict.REPLAYED and v.check(msgs[0]) is Verdict.REPLAYED
    assert v.check(msgs[4]) is Verdict.OK and v.last == {0: 5}
    assert v.refusals() == {'unauthenticated': 0, 'replayed': 3}


def _sealed_as(key: GraphKey, topic: str, publisher: str, msg, sealer=None, layout=Layout.FIELDS, session=0):
    sealer = sealer or key.sealer(topic, publisher, layout, session)
    sealer.stamp(msg)
    return sealer.seal(serialize_message(msg))


def test_each_publisher_of_a_shared_topic_keeps_its_own_order():
    """Every node publishes its statuses on one topic: their sequence numbers carry the publisher's id, and a
    receiver takes each publisher's in its own order (a replay of one node's is refused, the other's go on)."""
    key = GraphKey(os.urandom(32))
    a, b = key.sealer('/rlt/status', '/restart_node'), key.sealer('/rlt/status', '/actuator_node')
    msgs = {n: [_sealed_as(key, '/rlt/status', '', TestStatus(session=1, source=n), s) for _ in range(3)]
            for n, s in (('a', a), ('b', b))}
    assert publisher_id('/restart_node') != publisher_id('/actuator_node') != 0
    assert sequence_of(msgs['a'][1]) == publisher_id('/restart_node') << 40 | 2
    for order in (Order.IN_ORDER, Order.INCREASING, Order.WINDOW):
        v = key.verifier('/rlt/status', order=order)
        got = [v.check(m).value for m in (msgs['a'][0], msgs['b'][0], msgs['b'][1], msgs['a'][1], msgs['a'][0],
                                           msgs['b'][2], msgs['a'][2])]
        assert got == ['ok', 'ok', 'ok', 'ok', 'replayed', 'ok', 'ok'], (order, got)


def test_a_state_topic_takes_newer_messages_after_a_loss():
    """Heartbeats are volatile and a stalled reader loses the oldest: a state topic takes any newer one, never an
    older one (in order only, the loss would refuse everything after it)."""
    key = GraphKey(os.urandom(32))
    s = key.sealer('/rlt/heartbeat', '/numerical_node')
    msgs = [_sealed_as(key, '/rlt/heartbeat', '', Heartbeat(session=2, source='numerical_node'), s) for _ in range(5)]
    inc, strict = (key.verifier('/rlt/heartbeat', order=o) for o in (Order.INCREASING, Order.IN_ORDER))
    assert [inc.check(msgs[i]).value for i in (0, 3, 2, 4)] == ['ok', 'ok', 'replayed', 'ok']
    assert [strict.check(msgs[i]).value for i in (0, 3, 4)] == ['ok', 'replayed', 'replayed']


def _diagnostics(n: int = 2) -> DiagnosticArray:
    status = DiagnosticStatus(name='actuator_node: playback', hardware_id='actuator_node', message='ok')
    status.values = [KeyValue(key=f'k{i}', value=str(0.5 * i)) for i in range(n)]
    return DiagnosticArray(status=[status])


def test_diagnostics_carry_their_tag_in_a_last_key_value():
    key = GraphKey(os.urandom(32))
    data = _sealed_as(key, '/diagnostics', '/actuator_node', _diagnostics(), layout=Layout.KEYVALUE, session=0xAB)
    v = key.verifier('/diagnostics', layout=Layout.KEYVALUE, order=Order.INCREASING)
    assert v.check(data) is Verdict.OK and v.check(data) is Verdict.REPLAYED
    assert session_of(data, Layout.KEYVALUE) == 0xAB
    assert sequence_of(data, Layout.KEYVALUE) == publisher_id('/actuator_node') << 40 | 1
    # DDS pads a payload to 4 bytes: the same message with its padding is the same message (and a replay)
    for pad in (b'\0', b'\0\0\0'):
        assert session_of(data + pad, Layout.KEYVALUE) == 0xAB
        assert v.check(data + pad) is Verdict.REPLAYED
    fresh = key.verifier('/diagnostics', layout=Layout.KEYVALUE)
    assert fresh.check(data + b'\0\0') is Verdict.OK
    assert fresh.check(data[:-1] + b'x') is Verdict.UNAUTHENTICATED  # no NUL: not a string's end
    msg = deserialize_message(data, DiagnosticArray)
    assert msg.status[-1].values[-1].key == AUTH_KEY
    shown = strip_auth(msg)
    assert [kv.key for kv in shown.status[0].values] == ['k0', 'k1']  # what readers show: the figures alone
    # one of another key, an untagged array, a ROS tool's plain one: refused
    assert other_key_refuses(data)
    plain = serialize_message(_diagnostics())
    assert key.verifier('/diagnostics', layout=Layout.KEYVALUE).check(plain) is Verdict.UNAUTHENTICATED
    assert session_of(plain, Layout.KEYVALUE) is None or session_of(plain, Layout.KEYVALUE) != 0xAB
    with pytest.raises(ValueError, match='without a status'):
        key.sealer('/diagnostics', 'x', Layout.KEYVALUE).stamp(DiagnosticArray())


def other_key_refuses(data: bytes) -> bool:
    return GraphKey(os.urandom(32)).verifier('/diagnostics', layout=Layout.KEYVALUE).check(data) \
        is Verdict.UNAUTHENTICATED


@given(st.integers(min_value=0, max_value=10**6), st.integers(min_value=0, max_value=7),
       st.integers(min_value=0, max_value=5))
def test_any_flipped_bit_of_a_diagnostics_array_is_refused(position, bit, n):
    key = GraphKey(b'd' * 32)
    data = bytearray(_sealed_as(key, '/diagnostics', '/restart_node', _diagnostics(n), layout=Layout.KEYVALUE,
                                session=9))
    data[position % len(data)] ^= 1 << bit
    assert key.verifier('/diagnostics', layout=Layout.KEYVALUE).check(bytes(data)) is Verdict.UNAUTHENTICATED


def test_a_command_is_taken_once_fresh_and_proved():
    key, other = GraphKey(os.urandom(32)), GraphKey(os.urandom(32))
    guard = command_guard(key, '/rlt/stop', 77)
    signer = command_signer(key, '/rlt/stop', 77, 'rlt stop')
    t = 1.7e9
    nonce, stamp, tag = signer.sign(t)
    assert guard.check(77, nonce, stamp, 'rlt stop', tag, t + 1.0) is Verdict.OK
    assert guard.check(77, nonce, stamp, 'rlt stop', tag, t + 2.0) is Verdict.REPLAYED  # the same request again
    n2, s2, t2 = signer.sign(t - COMMAND_FRESHNESS - 1.0)
    assert guard.check(77, n2, s2, 'rlt stop', t2, t) is Verdict.REPLAYED  # stale: recorded long ago
    n3, s3, t3 = signer.sign(t)
    assert guard.check(77, n3, s3, 'dashboard', t3, t) is Verdict.UNAUTHENTICATED  # another requester's name
    assert guard.check(78, n3, s3, 'rlt stop', t3, t) is Verdict.UNAUTHENTICATED  # another session
    assert guard.check(77, n3, s3 + 1.0, 'rlt stop', t3, t) is Verdict.UNAUTHENTICATED  # its time moved
    assert guard.check(77, n3, s3, 'rlt stop', b'', t) is Verdict.UNAUTHENTICATED  # no proof (a plain request)
    n4, s4, t4 = command_signer(other, '/rlt/stop', 77, 'rlt stop').sign(t)
    assert guard.check(77, n4, s4, 'rlt stop', t4, t) is Verdict.UNAUTHENTICATED  # another run's key
    n5, s5, t5 = command_signer(key, '/rlt/start', 77, 'rlt stop').sign(t)
    assert guard.check(77, n5, s5, 'rlt stop', t5, t) is Verdict.UNAUTHENTICATED  # proved for the other service
    assert guard.refusals() == {'unauthenticated': 6, 'replayed': 2} and guard.refused == 8
    assert guard.check(77, n3, s3, 'rlt stop', t3, t) is Verdict.OK  # refusals did not spend its nonce
    # the answer is the run's: tagged over the request's nonce
    answer = guard.answer(n3, True, 'stopping')
    assert signer.answer_ok(n3, True, 'stopping', answer)
    assert not signer.answer_ok(n3, False, 'stopping', answer) and not signer.answer_ok(nonce, True, 'stopping', answer)
    assert not signer.answer_ok(n3, True, 'stopping', bytes(32))


@given(st.integers(min_value=0, max_value=2**64 - 1), st.floats(allow_nan=True, allow_infinity=True),
       st.text(max_size=40), st.binary(max_size=40))
def test_no_made_up_command_is_taken(nonce, stamp, requester, tag):
    guard = command_guard(GraphKey(b'c' * 32), '/rlt/start', 5)
    assert guard.check(5, nonce, stamp, requester, tag, 1.7e9) is Verdict.UNAUTHENTICATED


def test_a_message_whose_serialization_runs_past_its_data_is_sealed_at_its_end():
    """rclpy serializes a message with an empty 8-byte sequence into a buffer longer than its data (here a
    PublicationCount that refused nothing: 8 bytes more); the sealer finds the tag's place, so what is sent ends
    with the tag, verifies, and deserializes to the same message."""
    key = GraphKey(os.urandom(32))
    msg = PublicationCount(session=3, node='/restart_node', topics=['/rlt/setpoints'], counts=[7])
    sealer = key.sealer('/rlt/publication_counts', '/restart_node')
    sealer.stamp(msg)
    raw = serialize_message(msg)
    data = sealer.seal(raw)
    assert len(raw) - len(data) == 8  # the quirk this guards against (4 bytes per empty uint64[] here)
    assert sequence_of(data) == publisher_id('/restart_node') << 40 | 1
    assert key.verifier('/rlt/publication_counts').check(data) is Verdict.OK
    back = deserialize_message(data, PublicationCount)
    assert back.node == '/restart_node' and list(back.counts) == [7] and bytes(back.auth_tag) == data[-32:]
    with pytest.raises(ValueError, match='no stamped tag'):
        sealer.seal(serialize_message(PublicationCount()))  # not stamped: refused, never sent half-tagged
