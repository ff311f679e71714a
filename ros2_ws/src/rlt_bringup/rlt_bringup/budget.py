"""How much disk a run's bag needs, from its configuration alone (pure Python).

``rlt run`` refuses, before anything starts, a command whose bags do not fit where they are to be written: a
test that stops half-way because the disk is full costs a specimen's test, and the record's end is then the
disk's, not the test's. The estimate counts what the bag will hold:

* the streamed samples: a restart cycle of step i loads ``m i + 1`` samples (``m = dt / sample_period``), or
  with a restart window W the run-up and ``m W / dt + 1`` samples (and every K-th windowed cycle a check of
  2 W), and resets over ``reset_duration``; the conventional RTHT ramps ``m`` samples per step; each sample costs a
  command (8 bytes) and a measurement (displacement, velocity, force: 24 bytes);
* the blocks that carry them (accelerated: ``block_size`` samples per block; real time: one block per
  ``stream_period``, waits included), each a setpoint and a measurement message of about
  :data:`MESSAGE_OVERHEAD` bytes besides their samples;
* a few small messages per step (target, force, numerical state) and, in real time, the heartbeats and
  ``/diagnostics`` of every second.

Repeated loadings (a failed repeatability check) are not foreseeable and not counted: the recorder's own
write-error handling covers a disk that fills anyway.
"""

from __future__ import annotations

import math

import numpy as np

from rlt_bringup.case import RunConfig
from rlt_common.timebase import samples_per_step, seconds_to_samples

#: Bytes per streamed sample in the bag: its command (8) and its measured d, v, f (24).
BYTES_PER_SAMPLE = 32
#: Bytes of one stream message besides its samples: CDR header and fields (the graph's authentication among them:
#: auth_sequence and auth_tag, 40), the mcap record and its index.
MESSAGE_OVERHEAD = 240
#: Small messages per step (target, restoring force, numerical state), of about this many bytes each (the target
#: and the force carry 40 of authentication).
STEP_MESSAGES, STEP_MESSAGE_BYTES = 3, 250
#: Real time: heartbeats of four nodes at 10 Hz and two /diagnostics statuses a second, each with its
#: authentication (40 bytes a heartbeat, about 120 a diagnostics status) (bytes per second).
REALTIME_BYTES_PER_S = 14_000
#: Fixed part: run configuration (with the excitation), statuses, metadata (bytes).
FIXED_BYTES = 4 << 20


def estimate_bag_bytes(rc: RunConfig, storage: str = 'mcap') -> int:
    """Bytes the bag of one run is expected to take.

    Args:
        rc: The validated run configuration.
        storage: ``mcap`` or ``sqlite3`` (sqlite3 pages and indexes take about a quarter more).
    """
    n_steps = len(rc.ground_motion().acceleration)
    rst = rc.restart
    Ts = rst['sample_period']
    m = samples_per_step(rst['dt'], Ts)
    reset = seconds_to_samples(rst['reset_duration'], Ts)
    realtime = rc.clock == 'realtime'
    if rc.method == 'rlt':
        lengths = m * np.arange(1, n_steps + 1) + 1  # each cycle's load: d_0 .. d_i
        if rst['restart_window'] > 0:
            # a windowed cycle loads the run-up and the last W; every K-th windowed one also a 2 W check
            w, runup = round(rst['restart_window'] / rst['dt']), seconds_to_samples(rst['runup_duration'], Ts)
            windowed = m * np.arange(1, n_steps + 1) >= m * w + runup
            lengths = np.where(windowed, runup + m * w + 1, lengths)
            checks = math.ceil(int(windowed.sum()) / rst['window_check_every'])
            lengths = np.append(lengths, [min(runup + 2 * m * w + 1, m * n_steps + 1)] * checks)
        loads = int(lengths.sum())
        samples = loads + len(lengths) * reset
        if realtime:
            period = rst['cycle_period']
            duration = n_steps * period if period > 0 else samples * Ts
        else:
            block = rst['block_size']
            blocks = int(np.ceil(lengths / block).sum())
            blocks += len(lengths) * (math.ceil(reset / block) + 1)  # resets and waits
            duration = 0.0
    else:
        samples = m * n_steps + 1
        duration = samples * Ts
        blocks = n_steps + 1 if not realtime else 0
    if realtime:
        blocks = math.ceil(duration / rst['stream_period'])
    size = (BYTES_PER_SAMPLE * samples + 2 * MESSAGE_OVERHEAD * blocks + STEP_MESSAGES * STEP_MESSAGE_BYTES * n_steps
            + REALTIME_BYTES_PER_S * duration + FIXED_BYTES)
    return int(size * (1.25 if storage == 'sqlite3' else 1.0))


def human_bytes(n: float) -> str:
    """``2.31 GB`` (decimal units, as ``df -H``)."""
    for unit, scale in (('TB', 1e12), ('GB', 1e9), ('MB', 1e6), ('kB', 1e3)):
        if abs(n) >= scale:
            return f'{n / scale:.3g} {unit}'
    return f'{int(n)} B'
