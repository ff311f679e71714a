"""CPU cost of the graph's authentication (rlt_common.graphauth) per message, side by side with what an
unauthenticated publisher and subscriber already pay (rclpy's serialization and deserialization), and the
share of one core it takes at 1 kHz.

    source scripts/env.sh && python bench/graph_auth.py [--repeat N]

Sender: set auth_sequence, serialize, HMAC-SHA256, publish the bytes (rclpy then serializes nothing).
Receiver: the session bytes, HMAC check, replay window, deserialize. Baselines: serialize, deserialize.
"""

from __future__ import annotations

import argparse
import os
import time

from rclpy.serialization import deserialize_message, serialize_message

from rlt_common.graphauth import GraphKey
from rlt_msgs.msg import LoadingTarget, MeasurementBlock, RestoringForce, SetpointBlock


def _per_call(fn, n: int) -> float:
    t0 = time.process_time()
    for _ in range(n):
        fn()
    return (time.process_time() - t0) / n


def _row(name: str, msg, key: GraphKey, n: int) -> None:
    """One message type's line."""
    sealer = key.sealer('/t')
    sealer.stamp(msg)
    data = sealer.seal(serialize_message(msg))
    ser = _per_call(lambda: serialize_message(msg), n)

    def seal() -> None:
        sealer.stamp(msg)
        sealer.seal(serialize_message(msg))
    sealed = _per_call(seal, n)
    deser = _per_call(lambda: deserialize_message(data, type(msg)), n)
    verifier = key.verifier('/t')
    msgs = []
    s2 = key.sealer('/t')
    for _ in range(n):
        s2.stamp(msg)
        msgs.append(s2.seal(serialize_message(msg)))
    it = iter(msgs)

    def check() -> None:
        d = next(it)
        assert d[4:12] == b'\x01\x00\x00\x00\x00\x00\x00\x00'
        assert verifier.check(d).value == 'ok'
        deserialize_message(d, type(msg))
    checked = _per_call(check, n)
    extra = (sealed - ser) + (checked - deser)
    print(f'{name:42s} {len(data):6d} {1e6 * ser:8.2f} {1e6 * sealed:8.2f} {sealed / ser:6.2f} {1e6 * deser:9.2f} '
          f'{1e6 * checked:14.2f} {checked / deser:6.2f} {100 * 1000 * extra:17.2f} extra')


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--repeat', type=int, default=20000)
    n = ap.parse_args().repeat
    key = GraphKey(os.urandom(32))
    cases = {
        'setpoints, 1 sample (held)': SetpointBlock(session=1, sample_count=1, held=True, command=[0.01]),
        'setpoints, 10 samples (real-time block)': SetpointBlock(session=1, sample_count=10, command=[0.01] * 10),
        'setpoints, 1000 samples': SetpointBlock(session=1, sample_count=1000, command=[0.01] * 1000),
        'measurements, 10 samples': MeasurementBlock(session=1, sample_count=10, displacement=[0.0] * 10,
                                                     velocity=[0.0] * 10, force=[0.0] * 10),
        'target': LoadingTarget(session=1, step=1, displacement=0.01),
        'force': RestoringForce(session=1, step=1, force=1.0),
    }
    print(f'{"message":42s} {"bytes":>6s} {"ser. us":>8s} {"seal us":>8s} {"ratio":>6s} {"deser. us":>9s} '
          f'{"check+deser us":>14s} {"ratio":>6s} {"1 kHz both sides, % core":>24s}')
    for name, msg in cases.items():
        _row(name, msg, key, n)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
