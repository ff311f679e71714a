"""The RLT controller-bridge datagram protocol, version 1 (pure Python; see ``docs/controller_protocol.md``).

Every datagram is one UDP payload: a 24-byte header, little-endian, then a payload whose length the header
fixes exactly::

    offset size field
    0      4    magic        b'RLTB'
    4      1    version      1
    5      1    type         MessageType
    6      2    flags        Flag bits (command: HOLD; feedback/heartbeat: controller status)
    8      4    sequence     per-sender datagram counter, +1 for each datagram sent (wraps at 2**32)
    12     8    sample_index first sample the datagram is about (stream index since the test started)
    20     4    count        number of samples (or entries) the payload carries

A datagram that is short, has another magic or version, an unknown type, a length that does not match its
type and count, or a non-finite number is refused with :class:`~rlt_common.errors.ProtocolError` naming
what is wrong; a receiver drops it and counts it, it never acts on part of one.

Commands are keyed by ``sample_index``, so every exchange is idempotent: the controller plays each sample
exactly once and in order, answers a repeated command with the stored feedback, and asks for what is
missing (``NACK``) when a command skips ahead. That makes loss, duplication and reordering recoverable by
resending, with no state beyond the sample index.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from enum import IntEnum, IntFlag

import numpy as np

from rlt_common.errors import ProtocolError

MAGIC = b'RLTB'
VERSION = 1
HEADER = struct.Struct('<4sBBHIQI')
HEADER_SIZE = HEADER.size  # 24
#: Largest datagram sent by default: an Ethernet MTU (1500) less the IPv4 and UDP headers, so that no
#: datagram is fragmented on a lab network (loopback would allow 65 507 bytes).
DEFAULT_MAX_DATAGRAM = 1472


class MessageType(IntEnum):
    """Datagram types (the ``type`` byte)."""

    HELLO = 1         # bridge -> controller: open a session at rest; payload: sample_period f64
    WELCOME = 2       # controller -> bridge: session open; payload: sample_period f64, initial_position f64
    COMMAND = 3       # bridge -> controller: `count` commands f64 from sample_index, played on arrival
    FEEDBACK = 4      # controller -> bridge: `count` x (d, v, f) f64 measured at samples sample_index..
    UPLOAD = 5        # bridge -> controller: one numbered block of a trajectory; u32 trajectory, block, blocks,
    #                   then `count` commands f64 (one if HOLD)
    UPLOAD_ACK = 6    # controller -> bridge: u32 trajectory, blocks received, then `count` missing block numbers
    START = 7         # bridge -> controller: u32 trajectory: play it once every block is in
    RESEND = 8        # bridge -> controller: send the feedback of samples sample_index .. +count again
    HEARTBEAT = 9     # both ways, no payload: sample_index = next sample to play, flags = status
    ABORT = 10        # bridge -> controller: drop what is queued, return to the initial state, stop at rest
    NACK = 11         # controller -> bridge: refused; sample_index = next sample expected; payload u32 reason
    BYE = 12          # bridge -> controller: the test ended at rest, close the session; echoed back


class Flag(IntFlag):
    """``flags`` bits. ``HOLD`` on commands; the rest is controller status on feedback and heartbeats."""

    NONE = 0
    HOLD = 0x0001        # command/upload: one value held for `count` samples (feedback: last sample only)
    END = 0x0002         # upload: the last block of the test (the controller stops at rest after it)
    ACTIVE = 0x0100      # a session is open; the controller follows commands
    PLAYING = 0x0200     # a trajectory is being played on the controller's clock
    UNDERRUN = 0x0400    # the controller held its last command because the next one was not there in time;
    #                      on feedback: at least once before the first sample of a block in this datagram
    ABORTING = 0x0800    # returning to the initial state after an abort
    ABORTED = 0x1000     # stopped at rest after an abort (a new HELLO is needed)
    LIMIT = 0x2000       # a controller-side limit tripped (the reason of the abort)


class NackReason(IntEnum):
    """Why the controller refused a datagram (``NACK`` payload)."""

    GAP = 1              # a command or start skipped ahead of the next sample expected
    NOT_ACTIVE = 2       # no session (send HELLO)
    ABORTED = 3          # the controller has aborted
    UNKNOWN_TRAJECTORY = 4
    BUSY = 5             # a trajectory is playing; commands must wait for its end
    STALE = 6            # the feedback asked for is no longer kept
    NOT_AT_REST = 7      # HELLO refused: the actuator is not at rest at its initial state


_TRAJ = struct.Struct('<III')
_U32 = struct.Struct('<I')
_HELLO = struct.Struct('<d')
_WELCOME = struct.Struct('<dd')


@dataclass
class Datagram:
    """One decoded datagram.

    Attributes:
        type: :class:`MessageType`.
        sequence: Sender's datagram counter.
        sample_index: First sample concerned.
        count: Samples (COMMAND, FEEDBACK, UPLOAD, RESEND) or entries (UPLOAD_ACK: missing blocks).
        flags: :class:`Flag` bits.
        values: COMMAND/UPLOAD: commands, shape ``(count,)`` (``(1,)`` if HOLD; m). FEEDBACK: shape
            ``(count, 3)``: d (m), v (m/s), f (N) per sample. UPLOAD_ACK: missing block numbers ``(count,)``.
            HELLO: ``[sample_period]``; WELCOME: ``[sample_period, initial_position]``. Else empty.
        trajectory: UPLOAD, UPLOAD_ACK, START: trajectory number.
        block: UPLOAD: block number (0-based); UPLOAD_ACK: blocks received.
        blocks: UPLOAD: blocks in the trajectory.
        reason: NACK: :class:`NackReason` value.
    """

    type: MessageType
    sequence: int = 0
    sample_index: int = 0
    count: int = 0
    flags: int = 0
    values: np.ndarray = field(default_factory=lambda: np.empty(0))
    trajectory: int = 0
    block: int = 0
    blocks: int = 0
    reason: int = 0

    @property
    def held(self) -> bool:
        return bool(self.flags & Flag.HOLD)


def _header(t: MessageType, seq: int, index: int, count: int, flags: int) -> bytes:
    return HEADER.pack(MAGIC, VERSION, int(t), int(flags), seq & 0xFFFFFFFF, index, count)


def _finite_f64(values: np.ndarray, what: str) -> bytes:
    v = np.ascontiguousarray(values, dtype='<f8')
    if not np.all(np.isfinite(v)):
        raise ProtocolError(f'{what}: non-finite value, not sent')
    return v.tobytes()


def encode(d: Datagram) -> bytes:
    """Serialise ``d``.

    Raises:
        ProtocolError: If a value is not finite or the count does not match the values.
    """
    t = MessageType(d.type)
    if t in (MessageType.COMMAND, MessageType.UPLOAD):
        n = 1 if d.held else d.count
        vals = np.asarray(d.values, dtype=float).reshape(-1)
        if len(vals) != n or d.count < 1:
            raise ProtocolError(f'{t.name}: {len(vals)} values for count {d.count}{" (held)" if d.held else ""}')
        body = _finite_f64(vals, f'{t.name} at sample {d.sample_index}')
        if t is MessageType.UPLOAD:
            body = _TRAJ.pack(d.trajectory, d.block, d.blocks) + body
        return _header(t, d.sequence, d.sample_index, d.count, d.flags) + body
    if t is MessageType.FEEDBACK:
        vals = np.asarray(d.values, dtype=float)
        if vals.shape != (d.count, 3):
            raise ProtocolError(f'FEEDBACK: values of shape {vals.shape} for count {d.count}')
        return _header(t, d.sequence, d.sample_index, d.count, d.flags) + _finite_f64(
            vals, f'FEEDBACK at sample {d.sample_index}')
    if t is MessageType.UPLOAD_ACK:
        missing = np.asarray(d.values, dtype='<u4').reshape(-1)
        return (_header(t, d.sequence, d.sample_index, len(missing), d.flags) + _TRAJ.pack(d.trajectory, d.block, 0)
                + missing.tobytes())
    if t is MessageType.HELLO:
        return _header(t, d.sequence, 0, 0, d.flags) + _HELLO.pack(*_floats(d.values, 1, 'HELLO'))
    if t is MessageType.WELCOME:
        return _header(t, d.sequence, 0, 0, d.flags) + _WELCOME.pack(*_floats(d.values, 2, 'WELCOME'))
    if t is MessageType.START:
        return _header(t, d.sequence, d.sample_index, 0, d.flags) + _U32.pack(d.trajectory)
    if t is MessageType.NACK:
        return _header(t, d.sequence, d.sample_index, 0, d.flags) + _U32.pack(d.reason)
    # RESEND, HEARTBEAT, ABORT, BYE: the header says it all
    return _header(t, d.sequence, d.sample_index, d.count, d.flags)


def _floats(values: np.ndarray, n: int, what: str) -> list[float]:
    v = [float(x) for x in np.asarray(values, dtype=float).reshape(-1)]
    if len(v) != n or not all(math.isfinite(x) for x in v):
        raise ProtocolError(f'{what}: needs {n} finite values, got {v}')
    return v


def expected_length(t: MessageType, count: int, flags: int) -> int:
    """Exact datagram length (bytes) for a type, count and flags."""
    if t is MessageType.COMMAND:
        return HEADER_SIZE + 8 * (1 if flags & Flag.HOLD else count)
    if t is MessageType.UPLOAD:
        return HEADER_SIZE + _TRAJ.size + 8 * (1 if flags & Flag.HOLD else count)
    if t is MessageType.FEEDBACK:
        return HEADER_SIZE + 24 * count
    if t is MessageType.UPLOAD_ACK:
        return HEADER_SIZE + _TRAJ.size + 4 * count
    if t is MessageType.HELLO:
        return HEADER_SIZE + _HELLO.size
    if t is MessageType.WELCOME:
        return HEADER_SIZE + _WELCOME.size
    if t in (MessageType.START, MessageType.NACK):
        return HEADER_SIZE + _U32.size
    return HEADER_SIZE


def decode(data: bytes) -> Datagram:
    """Parse one datagram.

    Raises:
        ProtocolError: On a short datagram, wrong magic or version, unknown type, a length that does not
            match the header, a command without samples, or a non-finite number.
    """
    if len(data) < HEADER_SIZE:
        raise ProtocolError(f'datagram of {len(data)} bytes is shorter than the {HEADER_SIZE}-byte header')
    magic, version, t_raw, flags, seq, index, count = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ProtocolError(f'datagram magic {magic!r} is not {MAGIC!r}')
    if version != VERSION:
        raise ProtocolError(f'protocol version {version} is not supported (this side speaks version {VERSION})')
    try:
        t = MessageType(t_raw)
    except ValueError:
        raise ProtocolError(f'unknown message type {t_raw}') from None
    want = expected_length(t, count, flags)
    if len(data) != want:
        raise ProtocolError(f'{t.name} datagram of {len(data)} bytes; count {count} needs {want}')
    d = Datagram(t, seq, index, count, flags)
    body = memoryview(data)[HEADER_SIZE:]
    if t in (MessageType.COMMAND, MessageType.UPLOAD):
        if count < 1:
            raise ProtocolError(f'{t.name} at sample {index} carries no samples')
        if t is MessageType.UPLOAD:
            d.trajectory, d.block, d.blocks = _TRAJ.unpack_from(body)
            body = body[_TRAJ.size:]
            if d.block >= d.blocks:
                raise ProtocolError(f'UPLOAD block {d.block} of a {d.blocks}-block trajectory {d.trajectory}')
        d.values = np.frombuffer(body, dtype='<f8').astype(float)
        if not np.all(np.isfinite(d.values)):
            raise ProtocolError(f'{t.name} at sample {index}: non-finite command')
    elif t is MessageType.FEEDBACK:
        d.values = np.frombuffer(body, dtype='<f8').astype(float).reshape(count, 3)
        if not np.all(np.isfinite(d.values)):
            raise ProtocolError(f'FEEDBACK at sample {index}: non-finite measurement')
    elif t is MessageType.UPLOAD_ACK:
        d.trajectory, d.block, _ = _TRAJ.unpack_from(body)
        d.values = np.frombuffer(body[_TRAJ.size:], dtype='<u4').astype(np.int64)
    elif t is MessageType.HELLO:
        d.values = np.array(_HELLO.unpack_from(body))
        if not (math.isfinite(d.values[0]) and d.values[0] > 0):
            raise ProtocolError(f'HELLO: sample period {float(d.values[0])!r} must be a finite number > 0')
    elif t is MessageType.WELCOME:
        d.values = np.array(_WELCOME.unpack_from(body))
        if not np.all(np.isfinite(d.values)):
            raise ProtocolError('WELCOME: non-finite sample period or initial position')
    elif t is MessageType.START:
        (d.trajectory,) = _U32.unpack_from(body)
    elif t is MessageType.NACK:
        (d.reason,) = _U32.unpack_from(body)
    return d


def command_capacity(max_datagram: int, upload: bool = False) -> int:
    """Commands that fit one COMMAND (or UPLOAD) datagram of at most ``max_datagram`` bytes."""
    n = (max_datagram - HEADER_SIZE - (_TRAJ.size if upload else 0)) // 8
    if n < 1:
        raise ProtocolError(f'max_datagram {max_datagram} bytes holds no command')
    return n


def feedback_capacity(max_datagram: int) -> int:
    """Samples that fit one FEEDBACK datagram of at most ``max_datagram`` bytes."""
    n = (max_datagram - HEADER_SIZE) // 24
    if n < 1:
        raise ProtocolError(f'max_datagram {max_datagram} bytes holds no feedback sample')
    return n


class SequenceMonitor:
    """Classifies the datagrams of one direction by their sequence number: in order, duplicate, reordered
    (older than one already seen), and the gaps left by missing ones (some may be filled later by reordered
    arrivals).

    Attributes:
        received: Datagrams seen. duplicates: repeated sequence numbers. reordered: arrived after a later
        one. gaps: sequence numbers skipped when a later one arrived (lost or reordered).
    """

    def __init__(self, window: int = 4096) -> None:
        self.window = window
        self.highest = -1
        self._seen: set[int] = set()
        self.received = 0
        self.duplicates = 0
        self.reordered = 0
        self.gaps = 0

    def observe(self, seq: int) -> str:
        """Record ``seq``; return ``'new'``, ``'duplicate'`` or ``'reordered'``."""
        self.received += 1
        if seq in self._seen:
            self.duplicates += 1
            return 'duplicate'
        self._seen.add(seq)
        if len(self._seen) > 2 * self.window:
            floor = self.highest - self.window
            self._seen = {s for s in self._seen if s > floor}
        if seq > self.highest:
            if self.highest >= 0:
                self.gaps += seq - self.highest - 1
            self.highest = seq
            return 'new'
        self.reordered += 1
        return 'reordered'
