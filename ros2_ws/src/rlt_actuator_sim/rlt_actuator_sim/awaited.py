"""The feedback the bridge awaits for one block, as it comes: duplicates and samples outside the block counted and
ignored, the controller's holds before the block kept as underruns."""

from __future__ import annotations

import time

import numpy as np

from rlt_actuator_sim.link_account import BridgeStats
from rlt_actuator_sim.protocol import Datagram, Flag
from rlt_common.stream import Measurements, Setpoints


class Awaited:
    """The feedback awaited for one block (its last sample only if held): what has come so far.

    Attributes:
        first: Stream index of the first sample awaited.
        vals: Shape ``(n, 3)``: d, v, f per sample awaited (NaN until it comes).
        have: Shape ``(n,)``: which have come.
        held: Feedback datagrams for it that report a controller hold before its samples (an underrun).
        since: When the block was written (monotonic s), for the round trip.
    """

    def __init__(self, block: Setpoints) -> None:
        self.block = block
        self.first, n = ((block.sample_index + block.count - 1, 1) if block.held else (block.sample_index, block.count))
        self.vals = np.full((n, 3), np.nan)
        self.have = np.zeros(n, dtype=bool)
        self.held = 0
        self.since = time.monotonic()

    @property
    def complete(self) -> bool:
        return bool(self.have.all())

    def overlaps(self, d: Datagram) -> bool:
        return self.first <= d.sample_index + d.count - 1 and d.sample_index < self.first + len(self.have)

    def take(self, d: Datagram, stats: BridgeStats) -> int:
        """Enter one FEEDBACK datagram's samples that belong here; return how many were new."""
        idx = d.sample_index + np.arange(d.count) - self.first
        inside = (idx >= 0) & (idx < len(self.have))
        if d.flags & Flag.UNDERRUN and inside.any():
            self.held += 1  # the controller held before this block's samples: it was disturbed
        stats.stale += int(np.count_nonzero(~inside))
        j = idx[inside]
        dup = self.have[j]
        stats.duplicates += int(np.count_nonzero(dup))
        j_new = j[~dup]
        self.vals[j_new] = d.values[inside][~dup]
        self.have[j_new] = True
        if len(j_new) and self.complete:
            stats.round_trip_max_s = max(stats.round_trip_max_s, time.monotonic() - self.since)
        return len(j_new)

    def missing(self) -> list[tuple[int, int]]:
        """``(first sample, count)`` of each run of samples still awaited."""
        pos = np.flatnonzero(~self.have)
        if not len(pos):
            return []
        breaks = np.flatnonzero(np.diff(pos) != 1) + 1
        return [(self.first + int(r[0]), len(r)) for r in np.split(pos, breaks)]

    def measurements(self) -> Measurements:
        """The block's measurements, with the controller's holds before it reported as underruns (the restart
        core repeats a load disturbed this way)."""
        v = self.vals
        return Measurements(setpoints=self.block, displacement=v[:, 0].copy(), velocity=v[:, 1].copy(),
                            force=v[:, 2].copy(), underruns=self.held)
