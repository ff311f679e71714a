"""The RLT controller-bridge datagram protocol, versions 1 and 2 (pure Python; the normative text is
``docs/controller_protocol.md``, whose section numbers the comments cite).

Every datagram is one UDP payload: a 24-byte header, little-endian, then a payload whose length the header
fixes exactly, then (version 2 only) a 32-byte HMAC-SHA256 tag over header and payload::

    offset size field
    0      4    magic        b'RLTB'
    4      1    version      1 (unauthenticated) or 2 (authenticated)
    5      1    type         MessageType
    6      2    flags        Flag bits (command: HOLD, END; version 2: HANDSHAKE; controller status)
    8      4    sequence     per-sender datagram counter, +1 for each datagram sent
    12     8    sample_index first sample the datagram is about (stream index since the session opened)
    20     4    count        number of samples (or entries) the payload carries

A datagram that is short, has another magic or version, an unknown type, a length that does not match its
type and count, a non-finite number, or (version 2) a wrong tag is refused with :class:`DatagramError`, whose
``reason`` names the class of fault for the refusal counts; a receiver drops it, it never acts on part of one.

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

from rlt_actuator_sim.linkauth import NONCE_SIZE, TAG_SIZE, LinkKey, SequenceMonitor
from rlt_common.errors import ProtocolError

__all__ = ['DEFAULT_MAX_DATAGRAM', 'HEADER_SIZE', 'MAGIC', 'VERSION', 'VERSIONS', 'Datagram', 'DatagramError',
           'FeedbackTiming', 'Flag', 'MessageType', 'NackReason', 'SequenceMonitor', 'command_capacity', 'decode',
           'encode', 'expected_length', 'feedback_capacity', 'peek_version']

MAGIC = b'RLTB'
VERSION = 2          #: the newest version (authenticated)
VERSIONS = (1, 2)    #: the versions this side speaks
HEADER = struct.Struct('<4sBBHIQI')
HEADER_SIZE = HEADER.size  # 24
#: Largest datagram sent by default: an Ethernet MTU (1500) less the IPv4 and UDP headers, so that no
#: datagram is fragmented on a lab network (loopback would allow 65 507 bytes).
DEFAULT_MAX_DATAGRAM = 1472


class MessageType(IntEnum):
    """Datagram types (the ``type`` byte)."""

    HELLO = 1         # bridge -> controller: open a session at rest
    WELCOME = 2       # controller -> bridge: session open (what the controller declares)
    COMMAND = 3       # bridge -> controller: `count` commands f64 from sample_index, played on arrival
    FEEDBACK = 4      # controller -> bridge: `count` x (d, v, f) f64 measured at samples sample_index..
    UPLOAD = 5        # bridge -> controller: one numbered block of a trajectory
    UPLOAD_ACK = 6    # controller -> bridge: u32 trajectory, blocks held, then `count` missing block numbers
    START = 7         # both: u32 trajectory: play it once every block is in (echoed when it starts)
    RESEND = 8        # bridge -> controller: send the feedback of samples sample_index .. +count again
    HEARTBEAT = 9     # both ways, no payload: sample_index = next sample to play, flags = status
    ABORT = 10        # bridge -> controller: drop what is queued, return to the initial state, stop at rest
    NACK = 11         # controller -> bridge: refused; sample_index = next sample expected
    BYE = 12          # both: the test ended at rest, close the session; echoed back


class Flag(IntFlag):
    """``flags`` bits: HOLD, END and HANDSHAKE on what the bridge sends; the rest is controller status."""

    NONE = 0
    HOLD = 0x0001        # command/upload: one value held for `count` samples (feedback: last sample only)
    END = 0x0002         # upload: the last block of the test
    HANDSHAKE = 0x0004   # version 2: tagged with the lab key (HELLO, WELCOME, a HELLO's NACK), not the session's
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
    BUSY = 5             # a trajectory is playing or the controller still moves
    STALE = 6            # the feedback asked for is no longer kept
    NOT_AT_REST = 7      # HELLO refused: the actuator is not at rest at its initial state
    WRONG_PERIOD = 8     # HELLO refused: the controller runs at another sample period (detail: its period, s)
    AUTH = 9             # HELLO refused: no common version, or the keys differ (sent unauthenticated, version 1)


class FeedbackTiming(IntEnum):
    """When feedback sample k is measured (WELCOME version 2 declares it; section 3)."""

    BEFORE_COMMAND = 1   # at t_k = k Ts, before command k is applied: command k shows from sample k + 1 on
    AFTER_COMMAND = 2    # at t_{k+1}, after command k acted for one period (not accepted by this bridge)


class DatagramError(ProtocolError):
    """A refused datagram; ``reason`` is its class for the counts (``short``, ``magic``, ``version``, ``type``,
    ``length``, ``empty``, ``block``, ``non_finite``, ``flags``, ``no_key``, ``bad_tag``, ``unauthenticated``)."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


_TRAJ = struct.Struct('<III')
_U32 = struct.Struct('<I')
_HELLO = {1: struct.Struct('<d'), 2: struct.Struct(f'<ddd{NONCE_SIZE}s')}
_WELCOME = {1: struct.Struct('<dd'), 2: struct.Struct(f'<dddII{NONCE_SIZE}s{NONCE_SIZE}s')}
_NACK = {1: struct.Struct('<I'), 2: struct.Struct(f'<IId{NONCE_SIZE}s')}
_ZERO_NONCE = bytes(NONCE_SIZE)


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
            HELLO: ``[sample_period]`` (version 2: and heartbeat_period, heartbeat_timeout; s). WELCOME:
            ``[sample_period, initial_position]`` (version 2: and the controller's watchdog_timeout; s, m, s).
        trajectory: UPLOAD, UPLOAD_ACK, START: trajectory number.
        block: UPLOAD: block number (0-based); UPLOAD_ACK: blocks held.
        blocks: UPLOAD: blocks in the trajectory.
        reason: NACK: :class:`NackReason` value.
        version: 1 or 2 (set by :func:`decode`; :func:`encode` writes 2 when given a key).
        nonce: Version 2: HELLO: the bridge's nonce; WELCOME and a HELLO's NACK: its echo.
        peer_nonce: Version 2 WELCOME: the controller's nonce.
        timing: Version 2 WELCOME: :class:`FeedbackTiming` declared.
        capacity: Version 2 WELCOME: most samples per FEEDBACK datagram the controller sends.
        detail: Version 2 NACK: a number the reason names (WRONG_PERIOD: the controller's period, s).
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
    version: int = 1
    nonce: bytes = _ZERO_NONCE
    peer_nonce: bytes = _ZERO_NONCE
    timing: int = 0
    capacity: int = 0
    detail: float = 0.0

    @property
    def held(self) -> bool:
        return bool(self.flags & Flag.HOLD)


def _finite_f64(values: np.ndarray, what: str) -> bytes:
    v = np.ascontiguousarray(values, dtype='<f8')
    if not np.all(np.isfinite(v)):
        raise ProtocolError(f'{what}: non-finite value, not sent')
    return v.tobytes()


def _floats(values: np.ndarray, n: int, what: str) -> list[float]:
    v = [float(x) for x in np.asarray(values, dtype=float).reshape(-1)]
    if len(v) != n or not all(math.isfinite(x) for x in v):
        raise ProtocolError(f'{what}: needs {n} finite values, got {v}')
    return v


def _body(d: Datagram, t: MessageType, ver: int) -> tuple[int, int, bytes]:
    """``(sample_index, count, payload)`` of ``d`` in version ``ver``."""
    if t in (MessageType.COMMAND, MessageType.UPLOAD):
        n = 1 if d.held else d.count
        vals = np.asarray(d.values, dtype=float).reshape(-1)
        if len(vals) != n or d.count < 1:
            raise ProtocolError(f'{t.name}: {len(vals)} values for count {d.count}{" (held)" if d.held else ""}')
        body = _finite_f64(vals, f'{t.name} at sample {d.sample_index}')
        if t is MessageType.UPLOAD:
            body = _TRAJ.pack(d.trajectory, d.block, d.blocks) + body
        return d.sample_index, d.count, body
    if t is MessageType.FEEDBACK:
        vals = np.asarray(d.values, dtype=float)
        if vals.shape != (d.count, 3):
            raise ProtocolError(f'FEEDBACK: values of shape {vals.shape} for count {d.count}')
        return d.sample_index, d.count, _finite_f64(vals, f'FEEDBACK at sample {d.sample_index}')
    if t is MessageType.UPLOAD_ACK:
        missing = np.asarray(d.values, dtype='<u4').reshape(-1)
        return d.sample_index, len(missing), _TRAJ.pack(d.trajectory, d.block, 0) + missing.tobytes()
    if t is MessageType.HELLO:
        f = _floats(d.values, 1 if ver == 1 else 3, 'HELLO')
        return 0, 0, _HELLO[ver].pack(*f) if ver == 1 else _HELLO[2].pack(*f, d.nonce)
    if t is MessageType.WELCOME:
        f = _floats(d.values, 2 if ver == 1 else 3, 'WELCOME')
        return 0, 0, (_WELCOME[1].pack(*f) if ver == 1
                      else _WELCOME[2].pack(*f, d.timing, d.capacity, d.nonce, d.peer_nonce))
    if t is MessageType.START:
        return d.sample_index, 0, _U32.pack(d.trajectory)
    if t is MessageType.NACK:
        detail = _floats(np.array([d.detail]), 1, 'NACK')[0]
        return d.sample_index, 0, _NACK[1].pack(d.reason) if ver == 1 else _NACK[2].pack(d.reason, 0, detail, d.nonce)
    return d.sample_index, d.count, b''  # RESEND, HEARTBEAT, ABORT, BYE: the header says it all


def encode(d: Datagram, key: LinkKey | None = None) -> bytes:
    """Serialise ``d``: version 1 without a key, version 2 (tagged) with one.

    Raises:
        ProtocolError: If a value is not finite or the count does not match the values.
    """
    t = MessageType(d.type)
    ver = 1 if key is None else 2
    index, count, body = _body(d, t, ver)
    flags = int(d.flags) if ver == 2 else int(d.flags) & ~Flag.HANDSHAKE
    data = HEADER.pack(MAGIC, ver, int(t), flags, d.sequence & 0xFFFFFFFF, index, count) + body
    if key is None:
        return data
    return data + key.tag(data, bool(flags & Flag.HANDSHAKE))


def expected_length(t: MessageType, count: int, flags: int, version: int = 1) -> int:
    """Exact datagram length (bytes) for a type, count, flags and version (with the version 2 tag)."""
    tag = TAG_SIZE if version == 2 else 0
    if t is MessageType.COMMAND:
        n = HEADER_SIZE + 8 * (1 if flags & Flag.HOLD else count)
    elif t is MessageType.UPLOAD:
        n = HEADER_SIZE + _TRAJ.size + 8 * (1 if flags & Flag.HOLD else count)
    elif t is MessageType.FEEDBACK:
        n = HEADER_SIZE + 24 * count
    elif t is MessageType.UPLOAD_ACK:
        n = HEADER_SIZE + _TRAJ.size + 4 * count
    elif t is MessageType.HELLO:
        n = HEADER_SIZE + _HELLO[version].size
    elif t is MessageType.WELCOME:
        n = HEADER_SIZE + _WELCOME[version].size
    elif t is MessageType.NACK:
        n = HEADER_SIZE + _NACK[version].size
    elif t is MessageType.START:
        n = HEADER_SIZE + _U32.size
    else:
        n = HEADER_SIZE
    return n + tag


def peek_version(data: bytes) -> int:
    """The version byte of a datagram (0 if it is too short to have one)."""
    return data[4] if len(data) > 4 else 0


def decode(data: bytes, key: LinkKey | None = None) -> Datagram:
    """Parse one datagram; a version 2 one is authenticated with ``key`` first.

    Raises:
        DatagramError: On a short datagram, wrong magic or version, unknown type, a length that does not match
            the header, a command without samples, a non-finite number, or (version 2) a wrong tag or no key.
    """
    if len(data) < HEADER_SIZE:
        raise DatagramError('short', f'datagram of {len(data)} bytes is shorter than the {HEADER_SIZE}-byte header')
    magic, version, t_raw, flags, seq, index, count = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise DatagramError('magic', f'datagram magic {magic!r} is not {MAGIC!r}')
    if version not in VERSIONS:
        raise DatagramError('version', f'protocol version {version} is not supported (this side speaks '
                                       f'versions {", ".join(map(str, VERSIONS))})')
    try:
        t = MessageType(t_raw)
    except ValueError:
        raise DatagramError('type', f'unknown message type {t_raw}') from None
    want = expected_length(t, count, flags, version)
    if len(data) != want:
        raise DatagramError('length', f'{t.name} datagram of {len(data)} bytes; count {count} needs {want}')
    if version == 2:
        if key is None:
            raise DatagramError('no_key', f'{t.name}: an authenticated (version 2) datagram, and this side has no key')
        shake = bool(flags & Flag.HANDSHAKE)
        if shake != (t in (MessageType.HELLO, MessageType.WELCOME)) and t is not MessageType.NACK:
            raise DatagramError('flags', f'{t.name}: HANDSHAKE must be set on HELLO and WELCOME (and a HELLO\'s '
                                         'NACK) and on nothing else (section 2.1)')
        if not key.verify(data[:-TAG_SIZE], data[-TAG_SIZE:], bool(flags & Flag.HANDSHAKE)):
            raise DatagramError('bad_tag', f'{t.name} datagram {seq}: its tag does not authenticate it (another key, '
                                           'another session, or altered)')
        data = data[:-TAG_SIZE]
    d = Datagram(t, seq, index, count, flags, version=version)
    body = memoryview(data)[HEADER_SIZE:]
    if t in (MessageType.COMMAND, MessageType.UPLOAD):
        if count < 1:
            raise DatagramError('empty', f'{t.name} at sample {index} carries no samples')
        if t is MessageType.UPLOAD:
            d.trajectory, d.block, d.blocks = _TRAJ.unpack_from(body)
            body = body[_TRAJ.size:]
            if d.block >= d.blocks:
                raise DatagramError('block', f'UPLOAD block {d.block} of a {d.blocks}-block trajectory {d.trajectory}')
        d.values = np.frombuffer(body, dtype='<f8').astype(float)
        if not np.all(np.isfinite(d.values)):
            raise DatagramError('non_finite', f'{t.name} at sample {index}: non-finite command')
    elif t is MessageType.FEEDBACK:
        d.values = np.frombuffer(body, dtype='<f8').astype(float).reshape(count, 3)
        if not np.all(np.isfinite(d.values)):
            raise DatagramError('non_finite', f'FEEDBACK at sample {index}: non-finite measurement')
    elif t is MessageType.UPLOAD_ACK:
        d.trajectory, d.block, _ = _TRAJ.unpack_from(body)
        d.values = np.frombuffer(body[_TRAJ.size:], dtype='<u4').astype(np.int64)
    elif t is MessageType.HELLO:
        got = _HELLO[version].unpack_from(body)
        d.values = np.array(got[:-1] if version == 2 else got, dtype=float)
        d.nonce = got[-1] if version == 2 else _ZERO_NONCE
        if not (np.all(np.isfinite(d.values)) and np.all(d.values > 0)):
            raise DatagramError('non_finite', f'HELLO: periods {d.values.tolist()} must be finite numbers > 0')
    elif t is MessageType.WELCOME:
        got = _WELCOME[version].unpack_from(body)
        if version == 2:
            d.values = np.array(got[:3], dtype=float)
            d.timing, d.capacity, d.nonce, d.peer_nonce = got[3:]
        else:
            d.values = np.array(got, dtype=float)
        if not np.all(np.isfinite(d.values)):
            raise DatagramError('non_finite', 'WELCOME: non-finite sample period, initial position or watchdog')
    elif t is MessageType.START:
        (d.trajectory,) = _U32.unpack_from(body)
    elif t is MessageType.NACK:
        got = _NACK[version].unpack_from(body)
        d.reason = got[0]
        if version == 2:
            d.detail, d.nonce = float(got[2]), got[3]
            if not math.isfinite(d.detail):
                raise DatagramError('non_finite', 'NACK: non-finite detail')
    return d


def split(first: int, count: int, commands: np.ndarray, held: bool, cap: int) -> list[tuple[int, int, np.ndarray]]:
    """``(first sample, count, commands)`` of the COMMAND or UPLOAD datagrams that carry ``count`` samples from
    ``first``: one datagram of one value if ``held``, else datagrams of at most ``cap`` commands."""
    cmd = np.asarray(commands, dtype=float)
    if held:
        return [(first, count, cmd[:1])]
    return [(first + j, min(cap, count - j), cmd[j:j + cap]) for j in range(0, count, cap)]


def command_capacity(max_datagram: int, upload: bool = False, version: int = 1) -> int:
    """Commands that fit one COMMAND (or UPLOAD) datagram of at most ``max_datagram`` bytes."""
    n = (max_datagram - HEADER_SIZE - (_TRAJ.size if upload else 0) - (TAG_SIZE if version == 2 else 0)) // 8
    if n < 1:
        raise ProtocolError(f'max_datagram {max_datagram} bytes holds no command')
    return n


def feedback_capacity(max_datagram: int, version: int = 1) -> int:
    """Samples that fit one FEEDBACK datagram of at most ``max_datagram`` bytes."""
    n = (max_datagram - HEADER_SIZE - (TAG_SIZE if version == 2 else 0)) // 24
    if n < 1:
        raise ProtocolError(f'max_datagram {max_datagram} bytes holds no feedback sample')
    return n
