"""Authentication of the graph's messages (rlt_common.graphauth), the run key and session files, the
configuration hash of a run across hosts (rlt_common.params, rlt_bringup.remote): no ROS graph."""

import os

import pytest
from hypothesis import given
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message

from rlt_bringup.remote import (
    mark_session_used,
    multi_host_options,
    parse_remote,
    read_session_file,
    write_session_file,
)
from rlt_common.errors import ConfigError
from rlt_common.graphauth import GraphKey, Verdict, sequence_of
from rlt_common.keys import generate_key_file
from rlt_common.ledger import authenticated
from rlt_common.params import config_hash, first_difference, run_configuration
from rlt_msgs.msg import Heartbeat, LoadingTarget, MeasurementBlock, RestoringForce, SetpointBlock
from rlt_numerical.params import PARAMETERS as NUMERICAL


def _sealed(key: GraphKey, topic: str, msg, sealer=None) -> bytes:
    sealer = sealer or key.sealer(topic)
    msg.auth_sequence = sealer.next_sequence()
    return sealer.seal(serialize_message(msg))


def _block(n: int = 10) -> SetpointBlock:
    m = SetpointBlock()
    m.session, m.cycle, m.sample_count, m.command = 0x1234, 3, n, [0.001 * i for i in range(n)]
    return m


def test_the_four_graph_types_and_only_they_are_authenticated():
    assert all(authenticated(t) for t in (SetpointBlock, MeasurementBlock, LoadingTarget, RestoringForce))
    assert not authenticated(Heartbeat)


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
    assert v.check(msgs[4]) is Verdict.OK and v.last == 5
    assert v.refusals() == {'unauthenticated': 0, 'replayed': 3}
