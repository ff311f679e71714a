"""Benchmark of the UDP bridge against the controller emulator on loopback (not a test).

    .venv/bin/python bench/udp_bridge.py [--samples 200000] [--ticks 5000] [--faults 0.05]

In one process (the emulator serves from a thread, so both sides share the GIL: a lab controller on its
own target is faster), measures, for protocol version 1 (unauthenticated) and version 2 (HMAC-SHA256 on every
datagram) side by side:

* the cost of authentication per datagram: encode + decode of a one-sample COMMAND, a full FEEDBACK and a
  HEARTBEAT, in microseconds, version 2 against version 1; and the feedback-timing check per 1000 samples;

* throughput of accelerated blocks (4096 samples, as restart_node sends them) for the simulated backend
  and the bridge in stream and upload mode, clean and with ``--faults`` of the datagrams lost, duplicated
  and reordered in both directions: samples per second, and the ratio to the simulated backend;
* the real-time streaming round trip (``UdpStreamHardware.step``: one setpoint out, its feedback back) over
  ``--ticks`` setpoints: p50, p99 and maximum, against the 1-ms tick.

Every run checks that the bridge's forces equal the simulated backend's (to 1e-9 of the peak).
"""

from __future__ import annotations

import argparse
import threading
import time

import numpy as np

from rlt_actuator_sim import protocol as pr
from rlt_actuator_sim.actuator import SecondOrderActuator
from rlt_actuator_sim.channel import Channel, Faults
from rlt_actuator_sim.controller_link import ControllerLink
from rlt_actuator_sim.emulator import ControllerCore, serve
from rlt_actuator_sim.hardware import play_block
from rlt_actuator_sim.link_account import LinkOptions
from rlt_actuator_sim.linkauth import LinkKey, new_nonce
from rlt_actuator_sim.protocol import Datagram, MessageType
from rlt_actuator_sim.simulated import SimulatedHardware
from rlt_actuator_sim.specimen import ViscousDamper
from rlt_actuator_sim.udp_bridge import open_bridge
from rlt_common.stream import Phase, Setpoints

TS = 0.001
KEY = bytes(range(32))


def _sim() -> SimulatedHardware:
    return SimulatedHardware(SecondOrderActuator(100.0, 0.8, TS), ViscousDamper(4000.0, 0.5), 0.25)


def _blocks(n: int, size: int = 4096) -> list[Setpoints]:
    cmd = 0.02 * np.sin(2 * np.pi * 0.7 * np.arange(n) * TS)
    return [Setpoints(cycle=1, attempt=1, phase=Phase.LOAD, sample_index=k, cycle_sample=k, count=min(size, n - k),
                      held=False, end_of_cycle=False, end_of_test=False, command=cmd[k:k + size])
            for k in range(0, n, size)]


def _serve(faults: Faults | None, version: int):
    core = ControllerCore(_sim(), 'accelerated', heartbeat_timeout=5.0)
    ch = Channel(('127.0.0.1', 0), faults=faults)
    stop = threading.Event()
    link = ControllerLink(core, LinkKey(KEY) if version == 2 else None)
    th = threading.Thread(target=serve, args=(core, ch, stop.is_set), kwargs={'link': link}, daemon=True)
    th.start()
    return core, ch, stop, th


def _options(version: int) -> LinkOptions:
    return LinkOptions(key=LinkKey(KEY) if version == 2 else None)


def _per_datagram(n: int = 20000) -> None:
    """Encode + decode per datagram, both versions, measured side by side."""
    key = LinkKey(KEY)
    key.start_session(new_nonce(), new_nonce())
    kinds = {'COMMAND, 1 sample': Datagram(MessageType.COMMAND, 1, 5, 1, values=np.array([1e-3])),
             'FEEDBACK, full': Datagram(MessageType.FEEDBACK, 2, 5, 59, values=np.full((59, 3), 1e-3)),
             'HEARTBEAT': Datagram(MessageType.HEARTBEAT, 3, 5)}
    print(f'{"datagram":20} {"v1 us":>8} {"v2 us":>8} {"v2/v1":>7} {"HMAC us":>8}')
    for name, d in kinds.items():
        cost = {}
        for version, k in ((1, None), (2, key)):
            best = np.inf
            for _ in range(5):
                t0 = time.perf_counter()
                for _ in range(n // 5):
                    pr.decode(pr.encode(d, k), k)
                best = min(best, (time.perf_counter() - t0) / (n // 5))
            cost[version] = best * 1e6
        print(f'{name:20} {cost[1]:8.2f} {cost[2]:8.2f} {cost[2] / cost[1]:7.2f} {cost[2] - cost[1]:8.2f}')
    from rlt_actuator_sim.timing_check import timing_statistic
    u = 0.01 * np.sin(2 * np.pi * 0.7 * np.arange(1000) * TS) + 1e-3 * np.sin(2 * np.pi * 7 * np.arange(1000) * TS)
    d, _ = SecondOrderActuator(100.0, 0.8, TS).respond(u)
    t0 = time.perf_counter()
    for _ in range(50):
        timing_statistic(u, d)
    print(f'feedback-timing check: {(time.perf_counter() - t0) / 50 * 1e3:.2f} ms per 1000-sample window '
          f'(on the bridge\'s housekeeping thread, never the 1 kHz loop)')


def _run(hw, blocks) -> tuple[float, np.ndarray]:
    hw.activate()
    t0 = time.perf_counter()
    f = np.concatenate([play_block(hw, sp).force for sp in blocks])
    return time.perf_counter() - t0, f


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--samples', type=int, default=200_000)
    ap.add_argument('--ticks', type=int, default=5000)
    ap.add_argument('--faults', type=float, default=0.05)
    a = ap.parse_args()
    _per_datagram()
    blocks = _blocks(a.samples)
    t_sim, f_ref = _run(_sim(), blocks)
    peak = np.abs(f_ref).max()
    print(f'{a.samples} samples in blocks of 4096; simulated backend: {a.samples / t_sim:,.0f} samples/s')
    print(f'{"mode":8} {"v":>2} {"faults":>7} {"samples/s":>12} {"vs simulated":>13} {"resent":>7} {"timeouts":>9} '
          f'{"dup. fb":>8} {"max block s":>12}')
    for mode, p, version in [(m, p, v) for m in ('stream', 'upload') for p in (0.0, a.faults) for v in (1, 2)]:
        fb = Faults(p, p, p, seed=11) if p else None
        core, ch, stop, th = _serve(Faults(p, p, p, seed=12) if p else None, version)
        br = open_bridge('127.0.0.1', ch.address[1], mode, TS, 0.25, faults=fb, options=_options(version))
        try:
            t, f = _run(br, blocks)
        finally:
            br.deactivate()
            stop.set()
            th.join(timeout=5)
            ch.close()
        assert np.abs(f - f_ref).max() <= 1e-9 * peak, 'the bridge disagrees with the simulated backend'
        s = br.stats
        print(f'{mode:8} {version:2d} {p:7.2f} {a.samples / t:12,.0f} {t_sim / t:13.3f} {s.resent:7d} '
              f'{s.timeouts:9d} {s.duplicates:8d} {s.round_trip_max_s:12.4f}')
    for version in (1, 2):
        core, ch, stop, th = _serve(None, version)
        br = open_bridge('127.0.0.1', ch.address[1], 'stream', TS, 0.25, options=_options(version))
        ref = _sim()
        ref.activate()
        rtt = np.empty(a.ticks)
        try:
            br.activate()
            for k, u in enumerate(0.01 * np.sin(np.arange(a.ticks) * 0.01)):
                t0 = time.perf_counter()
                got = br.step(float(u))
                rtt[k] = time.perf_counter() - t0
                assert abs(got[2] - ref.step(float(u))[2]) <= 1e-9 * 1000
        finally:
            br.deactivate()
            stop.set()
            th.join(timeout=5)
            ch.close()
        p50, p99 = np.percentile(rtt, [50, 99]) * 1e6
        print(f'version {version}: real-time streaming round trip over {a.ticks} setpoints: p50 {p50:.0f} us, p99 '
              f'{p99:.0f} us, max {rtt.max() * 1e6:.0f} us; {np.mean(rtt > 1e-3) * 100:.2f} % above the 1-ms tick')


if __name__ == '__main__':
    main()
