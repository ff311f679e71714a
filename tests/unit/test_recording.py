"""The recorder's bag writer and the bag reader, without ROS: types from .msg files, loss accounting,
custom data, independent decoding (rosbags AnyReader and the mcap library), damaged and foreign bags."""

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.typesys import Stores, get_typestore

from rlt_analysis.bag import BagSource
from rlt_common.errors import BagError
from rlt_recorder.recording import Recording, summary_line

SRC = Path(__file__).resolve().parents[2] / 'ros2_ws' / 'src'
RELIABLE = {'history': 1, 'depth': 10, 'reliability': 1, 'durability': 1, 'liveliness': 1}
BEST_EFFORT = dict(RELIABLE, reliability=2, durability=2)


def find_msg(msgtype):
    pkg, _, name = msgtype.partition('/msg/')
    p = SRC / pkg / 'msg' / f'{name}.msg'
    return p if p.is_file() else None


@pytest.fixture
def ts():
    return _typestore()


def _typestore():
    r = get_typestore(Stores.ROS2_JAZZY)
    from rosbags.typesys import get_types_from_msg
    for f in sorted((SRC / 'rlt_msgs' / 'msg').glob('*.msg')):
        r.register(get_types_from_msg(f.read_text(), f'rlt_msgs/msg/{f.stem}'))
    return r


def header(ts, sec=0):
    return ts.types['std_msgs/msg/Header'](stamp=ts.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=0),
                                           frame_id='')


def measurement(ts, k, n=5, session=0):
    x = np.arange(n, dtype=np.float64) * 1e-3 + k
    return ts.serialize_cdr(ts.types['rlt_msgs/msg/MeasurementBlock'](
        session=session, header=header(ts, k), cycle=k, attempt=1, phase=0, sample_index=k * n, cycle_sample=0, sample_count=n,
        held=False, end_of_cycle=True, end_of_test=False, aborted=False, underruns=0, displacement=x, velocity=-x,
        force=2 * x, auth_sequence=0, auth_tag=np.zeros(32, np.uint8)),
        'rlt_msgs/msg/MeasurementBlock')


def counts(ts, node, topics, values):
    return ts.serialize_cdr(ts.types['rlt_msgs/msg/PublicationCount'](
        session=0, header=header(ts), node=node, topics=topics, counts=np.array(values, dtype=np.uint64),
        complete=True, dropped_topics=[], dropped_counts=np.array([], dtype=np.uint64), authenticated=False,
        refused_topics=[], refused_unauthenticated=np.array([], dtype=np.uint64),
        refused_replayed=np.array([], dtype=np.uint64), auth_sequence=0, auth_tag=np.zeros(32, np.uint8)),
        'rlt_msgs/msg/PublicationCount')


def clock(ts, k):
    return ts.serialize_cdr(ts.types['rosgraph_msgs/msg/Clock'](
        clock=ts.types['builtin_interfaces/msg/Time'](sec=k, nanosec=0)), 'rosgraph_msgs/msg/Clock')


def write_bag(path, ts, *, n_meas=4, announced=4, clocks=(3, 5), storage='mcap'):
    rec = Recording(path, storage, find_msg)
    assert rec.add_topic('/rlt/measurements', 'rlt_msgs/msg/MeasurementBlock', [RELIABLE])
    assert rec.add_topic('/rlt/publication_counts', 'rlt_msgs/msg/PublicationCount', [RELIABLE])
    assert rec.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [BEST_EFFORT])
    for k in range(n_meas):
        rec.write('/rlt/measurements', 1_000 + k, measurement(ts, k))
    for k in range(clocks[0]):
        rec.write('/clock', 2_000 + k, clock(ts, k))
    rec.write('/rlt/publication_counts', 3_000, counts(ts, '/actuator_node', ['/rlt/measurements'], [announced]))
    rec.write('/rlt/publication_counts', 3_001, counts(ts, '/restart_node', ['/clock'], [clocks[1]]))
    rec.set_custom('rlt.run_config', json.dumps({'method': 'rlt'}))
    return rec, rec.close('test ended')


def test_lossless_bag_is_self_describing_and_decodes_everywhere(tmp_path, ts):
    bag = tmp_path / 'b'
    rec, acc = write_bag(bag, ts)
    # /clock is best effort by design: its 2 missing ticks are reported but are not a loss of the record.
    assert acc['lossless'] and acc['lost_messages'] == 0 and acc['messages'] == 9
    assert acc['topics']['/rlt/measurements'] == {'type': 'rlt_msgs/msg/MeasurementBlock', 'recorded': 4,
                                                  'published': 4, 'lost': 0, 'publishers': ['/actuator_node'],
                                                  'best_effort': False}
    assert acc['topics']['/clock']['lost'] == 2 and acc['topics']['/clock']['best_effort']
    assert 'no loss' in summary_line(acc) and '/clock 3/5' in summary_line(acc)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap' and meta['message_count'] == 9
    assert json.loads(meta['custom_data']['rlt.recording'])['lossless'] is True
    assert json.loads(meta['custom_data']['rlt.run_config']) == {'method': 'rlt'}
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles'] for t in
           meta['topics_with_message_count']}
    assert qos['/clock'][0]['reliability'] == 'best_effort' and qos['/rlt/measurements'][0]['durability'] == 'transient_local'

    # rosbags' AnyReader, with the definitions embedded in the bag only.
    from rosbags.highlevel import AnyReader
    with AnyReader([bag]) as r:
        got = [(c.topic, r.deserialize(raw, c.msgtype)) for c, _, raw in r.messages()]
    meas = [m for t, m in got if t == '/rlt/measurements']
    assert [m.cycle for m in meas] == [0, 1, 2, 3]
    np.testing.assert_array_equal(meas[2].force, 2 * (np.arange(5) * 1e-3 + 2))

    # The independent mcap library with its ROS 2 decoder, from the schemas in the file.
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with (bag / 'b.mcap').open('rb') as f:
        decoded = list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert len(decoded) == 9
    m2 = [m for _, ch, _, m in decoded if ch.topic == '/rlt/measurements'][3]
    assert m2.cycle == 3 and list(m2.velocity) == pytest.approx(list(-(np.arange(5) * 1e-3 + 3)))
    assert [m.node for _, ch, _, m in decoded if ch.topic == '/rlt/publication_counts'] == [
        '/actuator_node', '/restart_node']


def test_missing_message_is_reported_as_loss(tmp_path, ts):
    _, acc = write_bag(tmp_path / 'b', ts, n_meas=3, announced=4)
    assert not acc['lossless'] and acc['lost_messages'] == 1
    assert acc['topics']['/rlt/measurements']['lost'] == 1
    assert 'LOSS: 1 messages (/rlt/measurements 3/4)' in summary_line(acc)


def test_a_topic_announced_but_never_subscribed_is_all_lost_and_named(tmp_path, ts):
    rec = Recording(tmp_path / 'b', 'mcap', find_msg)
    assert rec.add_topic('/rlt/publication_counts', 'rlt_msgs/msg/PublicationCount', [RELIABLE])
    rec.write('/rlt/publication_counts', 1, counts(ts, '/restart_node', ['/rlt/setpoints'], [7]))
    acc = rec.close('SIGINT')
    # its QoS was never seen, so it cannot be excused as best effort
    assert acc['never_subscribed'] == ['/rlt/setpoints'] and acc['lost_messages'] == 7 and not acc['lossless']
    assert 'LOSS: 7 messages (/rlt/setpoints 0/7)' in summary_line(acc)
    _, ok = write_bag(tmp_path / 'c', ts)
    assert ok['never_subscribed'] == []


def test_sqlite3_storage(tmp_path, ts):
    bag = tmp_path / 's'
    _, acc = write_bag(bag, ts, storage='sqlite3')
    assert acc['lossless'] and (bag / 's.db3').is_file()
    src = BagSource(bag)
    assert src.storage == 'sqlite3' and src.recording_account()['messages'] == 9
    assert [m.cycle for _, _, m in src.messages({'/rlt/measurements'})] == [0, 1, 2, 3]


def test_writer_refuses_existing_path_unknown_storage_and_skips_unknown_types(tmp_path, ts):
    (tmp_path / 'exists').mkdir()
    with pytest.raises(BagError, match=r'exists.*: exists already; a bag is never overwritten'):
        Recording(tmp_path / 'exists', 'mcap', find_msg)
    with pytest.raises(BagError, match=r"unknown storage 'hdf5'"):
        Recording(tmp_path / 'x', 'hdf5', find_msg)
    rec = Recording(tmp_path / 'y', 'mcap', find_msg)
    assert not rec.add_topic('/foreign', 'foreign_msgs/msg/Thing', [RELIABLE])
    assert 'foreign_msgs/msg/Thing: unknown message type' in rec.skipped['/foreign']
    assert rec.close('SIGINT')['skipped_topics'] == {'/foreign': rec.skipped['/foreign']}


def test_reader_errors_name_the_path(tmp_path, ts):
    with pytest.raises(BagError, match=r'nowhere: does not exist'):
        BagSource(tmp_path / 'nowhere')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match=r'empty: not a rosbag2 bag \(no metadata.yaml and no .mcap file\)'):
        BagSource(tmp_path / 'empty')
    (tmp_path / 'f.txt').write_text('x')
    with pytest.raises(BagError, match=r'f.txt: not a rosbag2 bag'):
        BagSource(tmp_path / 'f.txt')
    rec = Recording(tmp_path / 'chatter', 'mcap', find_msg)
    rec.add_topic('/chatter', 'std_msgs/msg/String', [RELIABLE])
    rec.write('/chatter', 1, ts.serialize_cdr(ts.types['std_msgs/msg/String'](data='hi'), 'std_msgs/msg/String'))
    rec.close('SIGINT')
    with pytest.raises(BagError, match=r'chatter: no /rlt/ topics: not a bag of the RTHT-RLT graph \(topics: /chatter\)'):
        BagSource(tmp_path / 'chatter')


def test_damaged_bag_is_read_up_to_the_damage(tmp_path, ts):
    bag = tmp_path / 'cut'
    rec = Recording(bag, 'mcap', find_msg)
    rec.add_topic('/rlt/measurements', 'rlt_msgs/msg/MeasurementBlock', [RELIABLE])
    for k in range(600):  # ~260 kB per 100 blocks of 40 samples: several 1-MiB chunks
        rec.write('/rlt/measurements', 1_000 + k, measurement(ts, k, n=1000))
    rec.close('SIGINT')
    (bag / 'metadata.yaml').unlink()
    data = (bag / 'cut.mcap').read_bytes()
    (bag / 'cut.mcap').write_bytes(data[:int(len(data) * 0.6)])
    src = BagSource(bag)
    assert src.topics == {'/rlt/measurements': ('rlt_msgs/msg/MeasurementBlock', None)}
    cycles = [m.cycle for _, _, m in src.messages({'/rlt/measurements'})]
    # Whole chunks before the cut are read, in order; the damaged chunk and everything after is not.
    assert 200 < len(cycles) < 360 and cycles == list(range(len(cycles)))
    assert src.truncated.startswith('metadata.yaml missing: the recorder did not close the bag; '
                                    'the mcap file ends in the middle of a record at byte')
    from rlt_analysis.record import read_run
    run = read_run(bag)
    assert run.ended == 'truncated' and 'the recorder did not close the bag' in run.stop


def test_owed_topics_are_the_reliable_ones_short_of_their_announced_counts(tmp_path, ts):
    """What the recorder's drain waits for (behind a stranger's refused flood): the topics whose announced
    counts the bag does not hold yet; best-effort ones (/clock) never, and none once the bag holds them."""
    rec = Recording(tmp_path / 'b', 'mcap', find_msg)
    assert rec.add_topic('/rlt/measurements', 'rlt_msgs/msg/MeasurementBlock', [RELIABLE])
    assert rec.add_topic('/rlt/publication_counts', 'rlt_msgs/msg/PublicationCount', [RELIABLE])
    assert rec.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [BEST_EFFORT])
    assert rec.owed_topics() == set()  # nothing announced yet
    rec.write('/rlt/measurements', 1, measurement(ts, 0))
    rec.write('/rlt/publication_counts', 2, counts(ts, '/actuator_node', ['/rlt/measurements'], [3]))
    rec.write('/rlt/publication_counts', 3, counts(ts, '/restart_node', ['/clock'], [9]))
    assert rec.owed_topics() == {'/rlt/measurements'}
    for k in (1, 2):
        rec.write('/rlt/measurements', 10 + k, measurement(ts, k))
    assert rec.owed_topics() == set()
    rec.close('test ended')
