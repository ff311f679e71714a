"""Bag integrity without ROS: the recorder's mcap storage writes CRCs that independent readers check, and the
reader verifies every chunk: corruption is reported per chunk, never read as data; a cut bag is read to its
last intact chunk with or without metadata.yaml, and what was lost is said."""

import json
import random
import zlib
from pathlib import Path

import numpy as np
import pytest
from test_recording import RELIABLE, _typestore, counts, find_msg, measurement

from rlt_analysis.bag import BagSource
from rlt_analysis.mcap_read import McapScan
from rlt_analysis.record import read_run
from rlt_common.errors import BagError
from rlt_recorder.mcap_storage import MAGIC
from rlt_recorder.recording import Recording
from rlt_restart_module.restart_compensator import force_fields

N_BLOCKS = 400      # 400 measurement blocks of 1000 samples (24 kB each): about 10 chunks of 1 MiB
SAMPLES = 1000
#: A restoring force's compensation fields for an uncompensated load (they came with compensation, issue 12)
COMPENSATION_NONE = {**force_fields(None, None, 0), 'tracking_rms': 0.0, 'desired_rms': 0.0}


@pytest.fixture(scope='module')
def ts():
    return _typestore()


def write(path: Path, ts, n=N_BLOCKS, close=True) -> Recording:
    rec = Recording(path, 'mcap', find_msg)
    assert rec.add_topic('/rlt/measurements', 'rlt_msgs/msg/MeasurementBlock', [RELIABLE])
    assert rec.add_topic('/rlt/publication_counts', 'rlt_msgs/msg/PublicationCount', [RELIABLE])
    for k in range(n):
        rec.write('/rlt/measurements', 1_000_000 + k, measurement(ts, k, n=SAMPLES))
    rec.write('/rlt/publication_counts', 2_000_000, counts(ts, '/actuator_node', ['/rlt/measurements'], [n]))
    if close:
        rec.close('test ended')
    return rec


def cycles(bag: Path) -> list[int]:
    return [int(m.cycle) for _, _, m in BagSource(bag).messages({'/rlt/measurements'})]


def test_every_chunk_summary_and_data_section_carries_a_crc_that_independent_readers_verify(tmp_path, ts):
    bag = tmp_path / 'b'
    write(bag, ts)
    f = bag / 'b.mcap'
    # The mcap library checks every chunk's CRC, the data section's and the summary's.
    from mcap.reader import make_reader
    with f.open('rb') as fh:
        r = make_reader(fh, validate_crcs=True)
        assert sum(1 for _ in r.iter_messages()) == N_BLOCKS + 1
        summary = r.get_summary()
        assert len(summary.chunk_indexes) >= 8
    with f.open('rb') as fh:
        from mcap.records import Chunk, DataEnd
        from mcap.stream_reader import StreamReader
        recs = list(StreamReader(fh, validate_crcs=True).records)
        assert all(c.uncompressed_crc != 0 for c in recs if isinstance(c, Chunk))
        data_end = next(r for r in recs if isinstance(r, DataEnd))
    raw = f.read_bytes()
    summary_start = int.from_bytes(raw[-37 + 9:-37 + 17], 'little')  # the footer's first field
    end_at = summary_start - 13  # the DataEnd record: opcode, length, crc
    assert raw[end_at] == 0x0F
    assert data_end.data_section_crc == zlib.crc32(raw[:end_at]) != 0
    # rosbags' reader (the metadata.yaml path) reads the same messages.
    from rosbags.highlevel import AnyReader
    with AnyReader([bag]) as rr:
        assert sum(1 for _ in rr.messages()) == N_BLOCKS + 1
    scan = McapScan(f)
    assert scan.summary_ok and not scan.damage and not scan.truncated and scan.unverified == 0
    assert scan.intact_chunks == scan.chunks_total == len(summary.chunk_indexes)
    src = BagSource(bag)
    assert src.integrity['verified'] and src.integrity_line() == f'{scan.chunks_total} of {scan.chunks_total} chunks intact'
    assert cycles(bag) == list(range(N_BLOCKS))


def test_each_chunk_decodes_alone(tmp_path, ts):
    """Every chunk starts with the definitions of its channels: a damaged first chunk does not take the
    schemas of the others with it."""
    bag = tmp_path / 'b'
    write(bag, ts)
    f = bag / 'b.mcap'
    scan = McapScan(f)
    first = scan._chunks[0].offset
    (bag / 'metadata.yaml').unlink()
    data = bytearray(f.read_bytes())
    data = data[:len(data) - 200]  # and no summary
    data[first + 200] ^= 0xFF
    f.write_bytes(bytes(data))
    got = cycles(bag)
    assert got and got[0] > 0 and got == list(range(got[0], got[0] + len(got)))


def _flip(f: Path, offsets: list[int]) -> None:
    data = bytearray(f.read_bytes())
    for o in offsets:
        data[o] ^= 0x5A
    f.write_bytes(bytes(data))


def test_flipped_bytes_in_the_chunks_are_reported_per_chunk_and_never_read(tmp_path, ts):
    """2000 bytes flipped inside the data of two chunks: those chunks are reported with their byte range,
    time range and the messages they held; every message read is an original, in order."""
    bag = tmp_path / 'b'
    write(bag, ts)
    f = bag / 'b.mcap'
    scan = McapScan(f)
    chunks = scan._chunks
    bad = [chunks[2], chunks[5]]
    rng = random.Random(7)
    offs = []
    for ch in bad:
        start = ch.offset + 100  # inside its records, past the header
        offs += rng.sample(range(start, start + len(ch.records) - 200), 1000)
    _flip(f, offs)
    src = BagSource(bag)
    assert len(src.damage) == 2 and all('fails its CRC' in d and '/rlt/measurements' in d for d in src.damage)
    lost = src.integrity['lost_messages']['/rlt/measurements']
    got = cycles(bag)
    assert len(got) + lost == N_BLOCKS and lost > 0
    assert got == sorted(got) and len(set(got)) == len(got)  # originals, once each, in order
    # A damaged record stops being 'finished': the report says so, with what was lost.
    assert 'chunks intact' in src.integrity_line() and f'lost: /rlt/measurements {lost}' in src.integrity_line()


def test_damage_anywhere_never_raises_a_foreign_exception_and_only_originals_are_read(tmp_path, ts):
    """Random damage over the whole file (headers, indexes, summary, footer included): the reader gives
    intact originals, or the project's own BagError, never garbage and never another exception."""
    bag0 = tmp_path / 'orig'
    write(bag0, ts, n=120)
    orig = (bag0 / 'orig.mcap').read_bytes()
    rng = random.Random(11)
    for trial in range(40):
        bag = tmp_path / f't{trial}'
        bag.mkdir()
        data = bytearray(orig)
        for _ in range(rng.choice([1, 5, 50, 2000])):
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        if rng.random() < 0.3:
            data = data[:rng.randrange(len(data))]
        (bag / 't.mcap').write_bytes(bytes(data))
        try:
            got = [m for _, _, m in BagSource(bag).messages({'/rlt/measurements'})]
        except BagError:
            continue
        ks = [int(m.cycle) for m in got]
        assert ks == sorted(ks) and len(set(ks)) == len(ks)
        for m in got:
            k = int(m.cycle)
            np.testing.assert_array_equal(np.asarray(m.force), 2 * (np.arange(SAMPLES) * 1e-3 + k))


def test_a_cut_bag_is_read_to_its_last_intact_chunk_with_or_without_its_metadata(tmp_path, ts):
    for keep_meta in (True, False):
        bag = tmp_path / f'cut{keep_meta}'
        write(bag, ts)
        f = bag / f'{bag.name}.mcap'
        if not keep_meta:
            (bag / 'metadata.yaml').unlink()
        data = f.read_bytes()
        f.write_bytes(data[:int(len(data) * 0.6)])
        src = BagSource(bag)
        got = cycles(bag)
        assert 150 < len(got) < 260 and got == list(range(len(got)))
        assert 'the mcap file ends in the middle of a record' in src.truncated
        if keep_meta:
            # the metadata says what the bag held: the loss is counted exactly
            assert src.integrity['lost_messages'] == {'/rlt/measurements': N_BLOCKS - len(got),
                                                      '/rlt/publication_counts': 1}
        else:
            assert src.truncated.startswith('metadata.yaml missing: the recorder did not close the bag; ')


def test_a_recorder_killed_mid_run_leaves_every_flushed_chunk_readable(tmp_path, ts):
    bag = tmp_path / 'killed'
    rec = write(bag, ts, close=False)  # no close: what a SIGKILL leaves (the storage flushes each chunk)
    del rec
    src = BagSource(bag)
    got = cycles(bag)
    assert len(got) >= N_BLOCKS - 60 and got == list(range(len(got)))  # at most the chunk being filled
    assert 'without its data-end record and summary' in src.truncated


def test_a_damaged_summary_is_not_used_and_the_data_is_still_read(tmp_path, ts):
    bag = tmp_path / 'sum'
    write(bag, ts)
    f = bag / 'sum.mcap'
    data = bytearray(f.read_bytes())
    data[len(data) - 100] ^= 0xFF  # inside the summary
    f.write_bytes(bytes(data))
    scan = McapScan(f)
    assert not scan.summary_ok and any('summary fails its CRC' in d.problem for d in scan.damage)
    assert cycles(bag) == list(range(N_BLOCKS))


def test_a_damaged_chunk_header_is_skipped_to_the_next_chunk(tmp_path, ts):
    for keep_summary in (True, False):
        bag = tmp_path / f'h{keep_summary}'
        write(bag, ts)
        f = bag / f'{bag.name}.mcap'
        scan = McapScan(f)
        at = scan._chunks[3].offset
        data = bytearray(f.read_bytes())
        data[at + 1:at + 9] = (2**62).to_bytes(8, 'little')  # an absurd record length
        if not keep_summary:
            (bag / 'metadata.yaml').unlink()
            data = data[:len(data) - 300]
        f.write_bytes(bytes(data))
        src = BagSource(bag)
        got = cycles(bag)
        assert len(src.damage) == 1 and 'damaged record header' in src.damage[0]
        assert got[:len(got)] == sorted(got) and N_BLOCKS - 60 < len(got) < N_BLOCKS
        missing = sorted(set(range(N_BLOCKS)) - set(got))
        assert missing == list(range(missing[0], missing[0] + len(missing)))  # one chunk's worth, contiguous
        if keep_summary:
            assert src.integrity['lost_messages'] == {'/rlt/measurements': len(missing)}


def test_a_bag_of_the_older_writer_is_read_and_said_unverified(tmp_path, ts):
    """Bags written before the recorder wrote CRCs (rosbags' writer: CRC 0) stay readable."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    bag = tmp_path / 'old'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        ts2 = _typestore()
        c = w.add_connection('/rlt/measurements', 'rlt_msgs/msg/MeasurementBlock', typestore=ts2)
        for k in range(50):
            w.write(c, 1000 + k, measurement(ts, k, n=SAMPLES))
    src = BagSource(bag)
    assert src.integrity['unverified_chunks'] == src.integrity['chunks'] > 0 and not src.integrity['verified']
    assert 'written without a CRC (not verified)' in src.integrity_line()
    assert cycles(bag) == list(range(50))


def test_the_report_never_calls_a_damaged_record_finished(tmp_path, ts):
    """A bag whose run finished, with one chunk flipped: ended 'damaged', and rlt report exits 1."""
    from rlt_analysis.report import main as report_main
    bag = tmp_path / 'fin'
    rec = Recording(bag, 'mcap', find_msg)
    for topic, t in (('/rlt/measurements', 'MeasurementBlock'), ('/rlt/status', 'TestStatus'),
                     ('/rlt/restoring_force', 'RestoringForce')):
        assert rec.add_topic(topic, f'rlt_msgs/msg/{t}', [RELIABLE])
    for k in range(N_BLOCKS):
        rec.write('/rlt/measurements', 1000 + k, measurement(ts, k, n=SAMPLES))
    stamp = ts.types['std_msgs/msg/Header'](stamp=ts.types['builtin_interfaces/msg/Time'](sec=1, nanosec=0),
                                            frame_id='')
    force = ts.types['rlt_msgs/msg/RestoringForce'](session=0, header=stamp, step=1, force=1.0, displacement=0.0,
                                                    velocity=0.0, command=0.0, attempts=1,
                                                    repeatability_error=float('nan'), flagged=False, window=0.0,
                                                    window_check_error=float('nan'), window_checks_failed=0, repeats=0,
                                                    **COMPENSATION_NONE, auth_sequence=0, auth_tag=np.zeros(32, np.uint8))
    rec.write('/rlt/restoring_force', 10**6, ts.serialize_cdr(force, 'rlt_msgs/msg/RestoringForce'))
    for node in ('numerical_node', 'restart_node', 'actuator_node'):
        st = ts.types['rlt_msgs/msg/TestStatus'](
            session=0, header=ts.types['std_msgs/msg/Header'](stamp=ts.types['builtin_interfaces/msg/Time'](
                sec=0, nanosec=0), frame_id=''), source=node, state=3, method='rlt', clock='accelerated', step=0,
            total_steps=0, cycle=0, attempt=0, samples=0, test_time=0.0, message='done', config_hash='',
            auth_sequence=0, auth_tag=np.zeros(32, np.uint8))
        rec.write('/rlt/status', 10**7, ts.serialize_cdr(st, 'rlt_msgs/msg/TestStatus'))
    from rlt_bringup.case import load_case
    from rlt_bringup.provenance import run_config_document
    doc = run_config_document(load_case('paper-simulation').run_config('rlt', duration=0.01))
    rec.set_custom('rlt.run_config', json.dumps(doc))
    rec.close('test ended')
    assert read_run(bag).ended == 'finished'
    f = bag / 'fin.mcap'
    chunk = McapScan(f)._chunks[4]
    _flip(f, [chunk.offset + 5000])
    run = read_run(bag)
    assert run.ended == 'damaged' and 'fails its CRC' not in run.stop and 'chunks intact' in run.stop
    assert report_main([str(bag), '--out', str(tmp_path / 'rep')]) == 1


def test_not_an_mcap_file_is_one_line(tmp_path):
    bag = tmp_path / 'x'
    bag.mkdir()
    (bag / 'x.mcap').write_bytes(b'definitely not' * 10)
    with pytest.raises(BagError, match=r'x.mcap: no mcap magic at the start: not an mcap file'):
        BagSource(bag)
    (bag / 'x.mcap').write_bytes(MAGIC)
    with pytest.raises(BagError, match=r'no /rlt/ topics'):
        BagSource(bag)
