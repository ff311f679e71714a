"""Benchmark: what the checked bag storage costs, writing and reading, against rosbags' own mcap storage.

    source scripts/env.sh && python bench/bag_integrity.py [--blocks 10000] [--repeats 3]

Writes the same stream (BLOCKS setpoint blocks of 1000 samples and their measurement blocks, 32 kB per pair,
as an accelerated run records them) with rosbags' rosbag2 writer (chunks without CRCs) and with the recorder's
(:class:`rlt_recorder.mcap_storage.CheckedWriter`: a CRC per chunk, for the data section and the summary,
definitions in every chunk), then reads every message back: rosbags' AnyReader (no CRC checked) against
:class:`rlt_analysis.bag.BagSource` (every chunk verified). Prints the CPU seconds per GB of each, side by
side, and their ratios (median of the repeats).
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'tests' / 'unit'))


def main() -> int:
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer
    from test_recording import _typestore, header

    from rlt_analysis.bag import BagSource
    from rlt_recorder.mcap_storage import CheckedWriter

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--blocks', type=int, default=10000)
    ap.add_argument('--repeats', type=int, default=3)
    args = ap.parse_args()
    ts = _typestore()
    u = np.linspace(0.0, 0.01, 1000)
    sp = ts.serialize_cdr(ts.types['rlt_msgs/msg/SetpointBlock'](
        session=1, header=header(ts), cycle=1, attempt=1, phase=0, sample_index=0, cycle_sample=0, sample_count=1000,
        held=False, end_of_cycle=False, end_of_test=False, aborted=False, sample_period=0.001, command=u,
        auth_sequence=0, auth_tag=np.zeros(32, np.uint8)),
        'rlt_msgs/msg/SetpointBlock')
    me = ts.serialize_cdr(ts.types['rlt_msgs/msg/MeasurementBlock'](
        session=1, header=header(ts), cycle=1, attempt=1, phase=0, sample_index=0, cycle_sample=0, sample_count=1000,
        held=False, end_of_cycle=False, end_of_test=False, aborted=False, underruns=0, displacement=u, velocity=u,
        force=u, auth_sequence=0, auth_tag=np.zeros(32, np.uint8)),
        'rlt_msgs/msg/MeasurementBlock')
    gb = args.blocks * (len(sp) + len(me)) / 1e9
    results: dict[str, list[float]] = {k: [] for k in ('write rosbags', 'write checked', 'read rosbags',
                                                       'read checked')}
    with tempfile.TemporaryDirectory(prefix='rlt-bench-bag-') as tmp:
        for _ in range(args.repeats):
            for name, cls in (('rosbags', Writer), ('checked', CheckedWriter)):
                bag = Path(tmp) / name
                shutil.rmtree(bag, ignore_errors=True)
                t = time.process_time()
                with cls(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
                    c_sp = w.add_connection('/rlt/setpoints', 'rlt_msgs/msg/SetpointBlock', typestore=ts)
                    c_me = w.add_connection('/rlt/measurements', 'rlt_msgs/msg/MeasurementBlock', typestore=ts)
                    for k in range(args.blocks):
                        w.write(c_sp, 1000 + 2 * k, sp)
                        w.write(c_me, 1001 + 2 * k, me)
                results[f'write {name}'].append((time.process_time() - t) / gb)
            t = time.process_time()
            with AnyReader([Path(tmp) / 'rosbags'], default_typestore=ts) as r:
                n = sum(1 for c, _t, raw in r.messages() if r.deserialize(raw, c.msgtype) is not None)
            results['read rosbags'].append((time.process_time() - t) / gb)
            t = time.process_time()
            src = BagSource(Path(tmp) / 'checked')
            m = sum(1 for _ in src.messages({'/rlt/setpoints', '/rlt/measurements'}))
            results['read checked'].append((time.process_time() - t) / gb)
            assert n == m == 2 * args.blocks and not src.damage and src.integrity['verified']
    med = {k: statistics.median(v) for k, v in results.items()}
    print(f'{2 * args.blocks} messages, {gb:.3f} GB, CPU seconds per GB (median of {args.repeats})')
    print(f'{"":8s} {"rosbags (no CRC)":>18s} {"checked (CRC)":>15s} {"ratio":>7s}')
    for op in ('write', 'read'):
        a, b = med[f'{op} rosbags'], med[f'{op} checked']
        print(f'{op:8s} {a:18.3f} {b:15.3f} {b / a:7.2f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
