"""Benchmark of the UDP bridge against the controller emulator on loopback (not a test).

    .venv/bin/python bench/udp_bridge.py [--samples 200000] [--ticks 5000] [--faults 0.05]

In one process (the emulator serves from a thread, so both sides share the GIL: a lab controller on its
own target is faster), measures:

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

from rlt_actuator_sim.actuator import SecondOrderActuator
from rlt_actuator_sim.channel import Channel, Faults
from rlt_actuator_sim.emulator import ControllerCore, serve
from rlt_actuator_sim.hardware import play_block
from rlt_actuator_sim.simulated import SimulatedHardware
from rlt_actuator_sim.specimen import ViscousDamper
from rlt_actuator_sim.udp_bridge import open_bridge
from rlt_common.stream import Phase, Setpoints

TS = 0.001


def _sim() -> SimulatedHardware:
    return SimulatedHardware(SecondOrderActuator(100.0, 0.8, TS), ViscousDamper(4000.0, 0.5), 0.25)


def _blocks(n: int, size: int = 4096) -> list[Setpoints]:
    cmd = 0.02 * np.sin(2 * np.pi * 0.7 * np.arange(n) * TS)
    return [Setpoints(cycle=1, attempt=1, phase=Phase.LOAD, sample_index=k, cycle_sample=k, count=min(size, n - k),
                      held=False, end_of_cycle=False, end_of_test=False, command=cmd[k:k + size])
            for k in range(0, n, size)]


def _serve(faults: Faults | None):
    core = ControllerCore(_sim(), 'accelerated', heartbeat_timeout=5.0)
    ch = Channel(('127.0.0.1', 0), faults=faults)
    stop = threading.Event()
    th = threading.Thread(target=serve, args=(core, ch, stop.is_set), daemon=True)
    th.start()
    return core, ch, stop, th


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
    blocks = _blocks(a.samples)
    t_sim, f_ref = _run(_sim(), blocks)
    peak = np.abs(f_ref).max()
    print(f'{a.samples} samples in blocks of 4096; simulated backend: {a.samples / t_sim:,.0f} samples/s')
    print(f'{"mode":8} {"faults":>7} {"samples/s":>12} {"vs simulated":>13} {"resent":>7} {"timeouts":>9} '
          f'{"dup. fb":>8} {"max block s":>12}')
    for mode in ('stream', 'upload'):
        for p in (0.0, a.faults):
            fb = Faults(p, p, p, seed=11) if p else None
            core, ch, stop, th = _serve(Faults(p, p, p, seed=12) if p else None)
            br = open_bridge('127.0.0.1', ch.address[1], mode, TS, 0.25, faults=fb)
            try:
                t, f = _run(br, blocks)
            finally:
                br.deactivate()
                stop.set()
                th.join(timeout=5)
                ch.close()
            assert np.abs(f - f_ref).max() <= 1e-9 * peak, 'the bridge disagrees with the simulated backend'
            s = br.stats
            print(f'{mode:8} {p:7.2f} {a.samples / t:12,.0f} {t_sim / t:13.3f} {s.resent:7d} {s.timeouts:9d} '
                  f'{s.duplicates:8d} {s.round_trip_max_s:12.4f}')
    core, ch, stop, th = _serve(None)
    br = open_bridge('127.0.0.1', ch.address[1], 'stream', TS, 0.25)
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
    print(f'real-time streaming round trip over {a.ticks} setpoints: p50 {p50:.0f} us, p99 {p99:.0f} us, '
          f'max {rtt.max() * 1e6:.0f} us; {np.mean(rtt > 1e-3) * 100:.2f} % above the 1-ms tick')


if __name__ == '__main__':
    main()
