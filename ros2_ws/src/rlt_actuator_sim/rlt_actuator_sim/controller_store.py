"""What the emulated controller keeps: its counters, the trajectories uploaded to it, and the feedback of the samples
it played (to answer a repeated command or a RESEND from its store)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from rlt_actuator_sim.protocol import Datagram
from rlt_common.stream import Measurements

#: Trajectories the emulator keeps uploaded and not yet started (a whole second of 10-ms blocks, and more).
MAX_TRAJECTORIES = 4096
#: Blocks a trajectory may have (the bridge's largest, a 65 536-sample load, has 375).
MAX_BLOCKS = 4096


class Defect(Enum):
    """Deliberate violations of the protocol an emulator can be started with (``--defect``), each one a mistake a
    controller's implementer can make: the conformance kit and the bridge's checks must catch them."""

    NONE = 'none'
    FEEDBACK_AFTER_COMMAND = 'feedback-after-command'  # sample k measured after command k acted (section 3)
    HOLD_FIRST_SAMPLE = 'hold-first-sample'            # a HOLD's feedback at its first sample, HOLD set (7.3)
    NO_HEARTBEAT = 'no-heartbeat'                      # no HEARTBEAT from the controller (section 5.2)


@dataclass
class ControllerStats:
    """Counters of the emulator (per process, over all sessions)."""

    sessions: int = 0
    commands: int = 0
    samples_played: int = 0
    trajectories: int = 0
    duplicates: int = 0
    nacks: int = 0
    resends: int = 0
    malformed: int = 0
    aborts: int = 0
    underruns: int = 0
    nack_reasons: dict = field(default_factory=dict)
    refused: dict = field(default_factory=dict)  # datagrams refused by reason (ControllerLink)


class Trajectory:
    """A trajectory being uploaded: its numbered blocks as they came."""

    def __init__(self, blocks: int) -> None:
        self.blocks = blocks
        self.parts: dict[int, Datagram] = {}
        self.started = False

    @property
    def missing(self) -> list[int]:
        return [b for b in range(self.blocks) if b not in self.parts]


class FeedbackHistory:
    """The feedback of the last ``size`` samples played, by stream index (a ring buffer).

    Attributes:
        values: Shape ``(size, 3)``: d, v, f per slot. held: Shape ``(size,)``: the controller held before
            this sample (an underrun). index: Shape ``(size,)``: the stream index in each slot (-1: none).
    """

    def __init__(self, size: int) -> None:
        self.size = size
        self.index = np.full(size, -1, dtype=np.int64)
        self.values = np.zeros((size, 3))
        self.held = np.zeros(size, dtype=bool)

    def clear(self) -> None:
        self.index[:] = -1

    def store(self, m: Measurements) -> None:
        """Keep one block's measurements (its last sample only if held)."""
        sp = m.setpoints
        idx = (np.array([sp.sample_index + sp.count - 1]) if sp.held
               else sp.sample_index + np.arange(sp.count, dtype=np.int64))
        slot = idx % self.size
        self.index[slot] = idx
        self.values[slot, 0], self.values[slot, 1], self.values[slot, 2] = m.displacement, m.velocity, m.force
        self.held[slot] = False
        if m.underruns:
            self.held[slot[0]] = True

    def runs(self, first: int, count: int, cap: int) -> list[tuple[int, np.ndarray, bool]]:
        """The stored samples among ``first .. first + count - 1``, as ``(first index, values (n, 3), held)``
        parts of consecutive samples, each at most ``cap`` long."""
        idx = first + np.arange(count, dtype=np.int64)
        slot = idx % self.size
        pos = np.flatnonzero(self.index[slot] == idx)
        if not len(pos):
            return []
        out = []
        for run in np.split(pos, np.flatnonzero(np.diff(pos) != 1) + 1):
            for j in range(0, len(run), cap):
                part = slot[run[j:j + cap]]
                out.append((int(idx[run[j]]), self.values[part].copy(), bool(self.held[part].any())))
        return out
