"""Authentication of the graph's messages (pure Python: :mod:`hmac`, :mod:`hashlib`; no hand-made cryptography).

**Data and state topics.** Every setpoint block, measurement block, loading target and restoring force, and every
status, heartbeat, publication count and recorder progress report, carries two last fields, ``auth_sequence``
and ``auth_tag`` (32 bytes) (:attr:`Layout.FIELDS`). The tag is HMAC-SHA256 of the message's CDR serialization
up to the tag (the encapsulation header, every field, the sequence) under the **topic key**
``HMAC(K, b'RLTG topic ' + topic)``, K the run key (:mod:`rlt_common.keys`), so a message cannot be moved from one
topic to another, and one of another run key never verifies. The session id is the first field, so it is covered
too: a message recorded in one run is another session's in every other (dropped by the session fence). Within a
run a replayed message is refused by its sequence number (read only once the tag has verified: a forger cannot
move it).

``/diagnostics`` is a ROS type (``diagnostic_msgs/DiagnosticArray``) that cannot take fields of ours: the last
``KeyValue`` of its last status is ``rlt.auth`` (:data:`AUTH_KEY`), whose value is the session, the sequence
(16 hex digits each) and the tag (64 hex digits), in that order (:attr:`Layout.KEYVALUE`). The tag covers the
serialization up to its own hex digits, so the same rules hold; readers strip the pair (:func:`strip_auth`).

**Publishers.** Several nodes publish on one topic (every node's status, heartbeat and counts), so each
publisher's sequence numbers carry its own id in their top 24 bits (:func:`publisher_id`, from the node's name:
``id << 40 | n``, n = 1, 2, ...), and a receiver keeps each publisher's order apart. The id is inside the tag:
a forger can neither make one up nor move a message from one publisher to another.

**Order.** A node takes each data topic's messages **in order** (:attr:`Order.IN_ORDER`), each the next of its
publisher's: DDS delivers one reliable writer's samples in order, so a copy of an authentic message that an
intruder on a faster path replays before the original arrives is either that very next message, byte for byte,
or refused. A window of unseen sequence numbers (:class:`rlt_common.keys.ReplayWindow`) let such an early copy
move a node's stream ahead of the samples still in flight: in the multi-host intruder test the actuator's
stream-gap interlock then stopped the test. State topics (statuses, heartbeats, counts, progress, diagnostics)
are state, the latest wins, and a reader may lose older samples (heartbeats are volatile, progress reports best
effort): a message is taken when it is newer than its publisher's last (:attr:`Order.INCREASING`). The recorder
keeps the window (:attr:`Order.WINDOW`): it stores bytes, and one lost sample must not stop it recording the rest.

A sealed message ends with the tag (``uint8[32]`` has alignment 1), and the 8 bytes before it are the sequence,
aligned: a receiver checks the raw bytes before deserializing anything. The sender cannot take the end of rclpy's
serialization for the end of the message: a message with an empty 8-byte sequence (a ``PublicationCount`` that
refused nothing) serializes into a buffer 4 bytes per such sequence longer than its data (Fast CDR's size
estimate pads the empty sequence; the rest is uninitialized memory). So the tag's place is stamped with
:data:`PLACEHOLDER` and found again (:meth:`Sealer.seal`): what is sent ends with the tag.

**Commands.** The start and stop services (``rlt_msgs/srv/Command``) carry a proof instead, under the service's
key ``HMAC(K, b'RLTG service ' + service)``: :mod:`rlt_common.commandauth`.
"""

from __future__ import annotations

import enum
import hashlib
import hmac
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from rlt_common.keys import KEY_BYTES, ReplayWindow, read_key_file

TAG_SIZE = 32
#: Bytes of the CDR encapsulation header before the first field.
_HEADER = 4
#: Bits of a sequence number below the publisher's id.
PUBLISHER_SHIFT = 40
_COUNT_MASK = (1 << PUBLISHER_SHIFT) - 1


class Layout(enum.Enum):
    """Where a type's sequence and tag are."""

    FIELDS = 'fields'      # the last two fields, ``uint64 auth_sequence`` and ``uint8[32] auth_tag``
    KEYVALUE = 'keyvalue'  # the last KeyValue (``rlt.auth``) of a DiagnosticArray's last status


class Order(enum.Enum):
    """Which sequence numbers of one publisher a receiver takes."""

    IN_ORDER = 'in_order'      # each the next of its publisher's (the first: any)
    INCREASING = 'increasing'  # newer than its publisher's last
    WINDOW = 'window'          # any unseen one within a window behind its publisher's newest


#: The message types the graph authenticates (ROS type names), and where their tags are: what moves the specimen
#: or enters the results, and what the nodes judge each other's health and the test's end by.
AUTHENTICATED_TYPES: Mapping[str, Layout] = {
    **dict.fromkeys(('rlt_msgs/msg/SetpointBlock', 'rlt_msgs/msg/MeasurementBlock', 'rlt_msgs/msg/LoadingTarget',
                     'rlt_msgs/msg/RestoringForce', 'rlt_msgs/msg/TestStatus', 'rlt_msgs/msg/Heartbeat',
                     'rlt_msgs/msg/PublicationCount', 'rlt_msgs/msg/RecordProgress'), Layout.FIELDS),
    'diagnostic_msgs/msg/DiagnosticArray': Layout.KEYVALUE}
#: The data topics' types: a node takes them in order (the others are state: :attr:`Order.INCREASING`).
STREAM_TYPES = frozenset({'rlt_msgs/msg/SetpointBlock', 'rlt_msgs/msg/MeasurementBlock',
                          'rlt_msgs/msg/LoadingTarget', 'rlt_msgs/msg/RestoringForce'})
#: The key of the ``KeyValue`` that carries a DiagnosticArray's authentication.
AUTH_KEY = 'rlt.auth'
#: Its value's hex digits: session and sequence (16 each), then the tag (64); the CDR string adds a NUL.
_KV_HEAD, _KV_TAG = 32, 2 * TAG_SIZE


def _kv_core(data: bytes | memoryview) -> bytes | None:
    """A :attr:`Layout.KEYVALUE` message up to the last hex digit of its tag, or ``None`` if it cannot hold one.

    The string ends with its NUL, and DDS pads a serialized payload to 4 bytes (a FIELDS message is a multiple of
    8 already): what arrives ends with 1 to 4 zero bytes, never a hex digit."""
    raw = bytes(data[-8:])
    core_end = len(data) - (len(raw) - len(raw.rstrip(b'\0')))
    if not 1 <= len(data) - core_end <= 4 or core_end < _HEADER + _KV_HEAD + _KV_TAG:
        return None
    return bytes(data[:core_end])
_TOPIC_LABEL = b'RLTG topic '
_SERVICE_LABEL = b'RLTG service '
_PUBLISHER_LABEL = b'RLTG publisher '
#: What :meth:`Sealer.stamp` writes in the tag's place, found again by :meth:`Sealer.seal` (32 bytes that no
#: message of the graph holds: a hash).
PLACEHOLDER = hashlib.sha256(b'RLTG tag placeholder').digest()
_PLACEHOLDER_HEX = PLACEHOLDER.hex().encode() + b'\0'
_PLACEHOLDER_LIST = list(PLACEHOLDER)
#: Sequence numbers behind the newest still accepted once each (reordering on a lossy link).
REPLAY_WINDOW = 4096


def publisher_id(name: str) -> int:
    """The 24-bit id of a publisher (its node's name) in the top bits of its sequence numbers; ``''``: 0."""
    if not name:
        return 0
    return int.from_bytes(hashlib.sha256(_PUBLISHER_LABEL + name.lstrip('/').encode()).digest()[:3], 'big')


class Verdict(enum.Enum):
    """What a receiver makes of one message."""

    OK = 'ok'
    UNAUTHENTICATED = 'unauthenticated'  # no tag, a wrong tag, or too short to hold one
    REPLAYED = 'replayed'                # a valid tag on a sequence number seen before (or older than the window)


class GraphKey:
    """The run key, and the topic keys derived from it.

    Args:
        key: The run key (:data:`rlt_common.keys.KEY_BYTES` bytes).
        source: Where it came from (a file's path), for messages.

    Raises:
        ValueError: If ``key`` has the wrong length.
    """

    def __init__(self, key: bytes, source: str = 'key') -> None:
        if len(key) != KEY_BYTES:
            raise ValueError(f'{source}: {len(key)} bytes; {KEY_BYTES} expected')
        self._key = key
        self.source = source
        # the key's identity, safe to log and to compare across hosts (not the key: a one-way function of it)
        self.fingerprint = hmac.digest(key, b'RLTG fingerprint', 'sha256')[:8].hex()

    @classmethod
    def from_file(cls, path: Path) -> GraphKey:
        """The key in ``path`` (mode 0600, 64 hex digits).

        Raises:
            ConfigError: One line naming the file (:func:`rlt_common.keys.read_key_file`).
        """
        return cls(read_key_file(path), str(path))

    @staticmethod
    def checked_file(path: Path) -> Path:
        """``path`` made absolute (other processes read it), once it has proved to hold a usable key.

        Raises:
            ConfigError: As :meth:`from_file`.
        """
        path = path.expanduser().resolve()
        read_key_file(path)
        return path

    def _derived(self, label: bytes, name: str) -> hmac.HMAC:
        return hmac.new(hmac.digest(self._key, label + name.encode(), 'sha256'), digestmod=hashlib.sha256)

    def sealer(self, topic: str, publisher: str = '', layout: Layout = Layout.FIELDS, session: int = 0) -> Sealer:
        """The sealer of one publisher on ``topic`` (its fully qualified name).

        Args:
            publisher: The publishing node's name (its id numbers the sequence: :func:`publisher_id`).
            layout: Where the type's sequence and tag are.
            session: The run's session (:attr:`Layout.KEYVALUE` writes it; a FIELDS type has it as its first field).
        """
        return Sealer(self._derived(_TOPIC_LABEL, topic), publisher_id(publisher), layout, session)

    def verifier(self, topic: str, window: int = REPLAY_WINDOW, in_order: bool = False,
                 order: Order | None = None, layout: Layout = Layout.FIELDS) -> Verifier:
        """The verifier of one subscription on ``topic`` (its fully qualified name).

        Args:
            window: Sequence numbers behind a publisher's newest still accepted once each (:attr:`Order.WINDOW`).
            in_order: Shorthand for ``order=Order.IN_ORDER``.
            order: Which sequence numbers are taken (default: :attr:`Order.WINDOW`).
            layout: Where the type's sequence and tag are.
        """
        chosen = order or (Order.IN_ORDER if in_order else Order.WINDOW)
        return Verifier(self._derived(_TOPIC_LABEL, topic), chosen, window, layout)

    def service_key(self, service: str) -> hmac.HMAC:
        """The key of the command service ``service`` (its fully qualified name): :mod:`rlt_common.commandauth`."""
        return self._derived(_SERVICE_LABEL, service)


class Sealer:
    """Numbers and tags what one publisher sends on one topic.

    Use: :meth:`stamp` the message (its sequence), serialize it, send :meth:`seal` of that.
    """

    def __init__(self, keyed: hmac.HMAC, publisher: int = 0, layout: Layout = Layout.FIELDS,
                 session: int = 0) -> None:
        self._keyed = keyed  # keyed once; each tag copies its state (half the cost of keying per message)
        self._base = publisher << PUBLISHER_SHIFT
        self.layout = layout
        self.session = session
        self.sequence = 0

    def next_sequence(self) -> int:
        """The next sequence number (this publisher's id in its top bits)."""
        self.sequence += 1
        return self._base | self.sequence

    def stamp(self, msg: object) -> None:
        """Give ``msg`` its next sequence number, and :data:`PLACEHOLDER` in its tag's place.

        Raises:
            ValueError: A DiagnosticArray without a status (nothing to carry the tag).
        """
        seq = self.next_sequence()
        if self.layout is Layout.FIELDS:
            msg.auth_sequence = seq  # type: ignore[attr-defined]
            msg.auth_tag = _PLACEHOLDER_LIST  # type: ignore[attr-defined]
            return
        from diagnostic_msgs.msg import KeyValue
        statuses = getattr(msg, 'status', None)
        if not statuses:
            raise ValueError('a DiagnosticArray without a status cannot carry its authentication')
        value = f'{self.session:016x}{seq:016x}{PLACEHOLDER.hex()}'
        statuses[-1].values.append(KeyValue(key=AUTH_KEY, value=value))

    def seal(self, data: bytes) -> bytes:
        """``data`` (the serialization of a :meth:`stamp`-ed message) up to its tag's place, and the tag.

        Raises:
            ValueError: If ``data`` holds no tag's place (not stamped).
        """
        h = self._keyed.copy()
        if self.layout is Layout.FIELDS:
            end = data.rfind(PLACEHOLDER)
            if end < _HEADER + 8:
                raise ValueError(f'{len(data)} bytes hold no stamped tag (Sealer.stamp the message first)')
            body = data[:end]
            h.update(body)
            return body + h.digest()
        end = data.rfind(_PLACEHOLDER_HEX)
        if end < _HEADER + _KV_HEAD:
            raise ValueError(f'{len(data)} bytes hold no stamped tag (Sealer.stamp the message first)')
        body = data[:end]
        h.update(body)
        return body + h.hexdigest().encode() + b'\0'


def sequence_of(data: bytes | memoryview, layout: Layout = Layout.FIELDS) -> int:
    """The ``auth_sequence`` of a serialized message (the 8 bytes before its tag, in the CDR's byte order); of a
    :attr:`Layout.KEYVALUE` message, the sequence in its ``rlt.auth`` value (-1: none readable)."""
    if layout is Layout.KEYVALUE:
        try:
            core = _kv_core(data)
            return int(core[-_KV_TAG - 16:-_KV_TAG], 16) if core is not None else -1
        except ValueError:
            return -1
    little = len(data) > 1 and data[1] & 1
    return int.from_bytes(bytes(data[-TAG_SIZE - 8:-TAG_SIZE]), 'little' if little else 'big')


_U64_LE, _U64_BE = struct.Struct('<Q'), struct.Struct('>Q')


def session_of(data: bytes | memoryview, layout: Layout = Layout.FIELDS) -> int | None:
    """The session id of a serialized message: an ``rlt_msgs`` message's first field (bytes 4..12), a
    :attr:`Layout.KEYVALUE` message's in its ``rlt.auth`` value; ``None`` if too short or unreadable."""
    if layout is Layout.KEYVALUE:
        core = _kv_core(data)
        if core is None:
            return None
        try:
            return int(core[-_KV_TAG - 32:-_KV_TAG - 16], 16)
        except ValueError:
            return None
    if len(data) < 12:
        return None
    # The CDR encapsulation header's second byte is 1 for little endian, 0 for big endian.
    return int((_U64_LE if data[1] == 1 else _U64_BE).unpack_from(data, 4)[0])


def strip_auth(msg: object) -> object:
    """``msg`` without the ``rlt.auth`` pair of a DiagnosticArray (other types unchanged): what a reader shows."""
    for st in getattr(msg, 'status', ()) or ():
        if st.values and st.values[-1].key == AUTH_KEY:
            st.values = list(st.values)[:-1]
    return msg


@dataclass
class Verifier:
    """Checks what one subscription receives on one topic, and counts what it refuses.

    Attributes:
        order: Which sequence numbers of each publisher are taken.
        window: The size of each publisher's replay window (:attr:`Order.WINDOW`).
        layout: Where the type's sequence and tag are.
        counts: Messages by verdict.
        last: The sequence count (without the publisher's id) of the last message accepted, per publisher id.
    """

    keyed: hmac.HMAC
    order: Order = Order.WINDOW
    window: int = REPLAY_WINDOW
    layout: Layout = Layout.FIELDS
    counts: dict[Verdict, int] = field(default_factory=lambda: dict.fromkeys(Verdict, 0))
    last: dict[int, int] = field(default_factory=dict)
    _windows: dict[int, ReplayWindow] = field(default_factory=dict)

    def check(self, data: bytes | memoryview) -> Verdict:
        """The verdict on one serialized message (counted)."""
        verdict = self._verdict(data)
        self.counts[verdict] += 1
        return verdict

    def _authentic(self, data: bytes | memoryview) -> bool:
        h = self.keyed.copy()
        if self.layout is Layout.FIELDS:
            if len(data) < _HEADER + 8 + TAG_SIZE:
                return False
            h.update(data[:-TAG_SIZE])
            return hmac.compare_digest(h.digest(), bytes(data[-TAG_SIZE:]))
        core = _kv_core(data)
        if core is None:
            return False
        h.update(core[:-_KV_TAG])
        return hmac.compare_digest(h.hexdigest().encode(), core[-_KV_TAG:])

    def _verdict(self, data: bytes | memoryview) -> Verdict:
        if not self._authentic(data):
            return Verdict.UNAUTHENTICATED
        seq = sequence_of(data, self.layout)
        who, n = seq >> PUBLISHER_SHIFT, seq & _COUNT_MASK
        if n < 1:
            return Verdict.REPLAYED
        last = self.last.get(who, 0)
        if self.order is Order.IN_ORDER:
            if last and n != last + 1:
                return Verdict.REPLAYED  # seen before, or a copy that came before the samples ahead of it
        elif self.order is Order.INCREASING:
            if n <= last:
                return Verdict.REPLAYED
        elif self._windows.setdefault(who, ReplayWindow(self.window)).accept(n) != 'new':
            return Verdict.REPLAYED
        self.last[who] = max(last, n)
        return Verdict.OK

    @property
    def refused(self) -> int:
        return self.counts[Verdict.UNAUTHENTICATED] + self.counts[Verdict.REPLAYED]

    def refusals(self) -> dict[str, int]:
        """What it refused, by verdict name (``unauthenticated``, ``replayed``)."""
        return {v.value: self.counts[v] for v in (Verdict.UNAUTHENTICATED, Verdict.REPLAYED)}


class Refusing(Protocol):
    """What counts refusals: a topic's :class:`Verifier`, a service's :class:`CommandGuard`."""

    @property
    def refused(self) -> int: ...
    def refusals(self) -> dict[str, int]: ...


def refusals(verifiers: Mapping[str, Refusing]) -> dict[str, dict[str, int]]:
    """Per topic (or service), what the verifiers of a node refused (those with none left out)."""
    return {t: v.refusals() for t, v in sorted(verifiers.items()) if v.refused}
