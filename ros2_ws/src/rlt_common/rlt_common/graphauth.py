"""Authentication of the graph's messages (pure Python: :mod:`hmac`, :mod:`hashlib`; no hand-made cryptography).

Every setpoint block, measurement block, loading target and restoring force carries two last fields,
``auth_sequence`` (1, 2, ... per publisher and topic) and ``auth_tag`` (32 bytes). The tag is
HMAC-SHA256 of the message's CDR serialization up to the tag (the encapsulation header, every field, the
sequence) under the **topic key** ``HMAC(K, b'RLTG topic ' + topic)``, K the run key (:mod:`rlt_common.keys`),
so a message cannot be moved from one topic to another, and one of another run key never verifies. The session
id is the first field, so it is covered too: a message recorded in one run is another session's in every other
(dropped by the session fence). Within a run a replayed message is refused by its sequence number
(read only once the tag has verified: a forger cannot move it).

A node takes each topic's messages **in order**, each the next of its publisher's (``in_order``): DDS delivers one
reliable writer's samples in order, so a copy of an authentic message that an intruder on a faster path replays
before the original arrives is either that very next message, byte for byte, or refused. A window of unseen
sequence numbers (:class:`rlt_common.keys.ReplayWindow`) let such an early copy move a node's stream ahead of the
samples still in flight: in the multi-host intruder test the actuator's stream-gap interlock then stopped the
test. The recorder keeps the window: it stores bytes, and one lost sample must not stop it recording the rest.

A serialized message ends with the tag (``uint8[32]`` has alignment 1 and the CDR adds no trailing padding), and
the 8 bytes before it are the sequence, aligned: a receiver checks the raw bytes before deserializing anything.
"""

from __future__ import annotations

import enum
import hashlib
import hmac
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from rlt_common.keys import KEY_BYTES, ReplayWindow, read_key_file

TAG_SIZE = 32
#: Bytes of the CDR encapsulation header before the first field.
_HEADER = 4
#: The message types the graph authenticates (ROS type names): what moves the specimen or enters the results.
AUTHENTICATED_TYPES = frozenset({'rlt_msgs/msg/SetpointBlock', 'rlt_msgs/msg/MeasurementBlock',
                                 'rlt_msgs/msg/LoadingTarget', 'rlt_msgs/msg/RestoringForce'})
_TOPIC_LABEL = b'RLTG topic '
#: Sequence numbers behind the newest still accepted once each (reordering on a lossy link).
REPLAY_WINDOW = 4096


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

    def _topic_key(self, topic: str) -> hmac.HMAC:
        return hmac.new(hmac.digest(self._key, _TOPIC_LABEL + topic.encode(), 'sha256'), digestmod=hashlib.sha256)

    def sealer(self, topic: str) -> Sealer:
        """The sealer of one publisher on ``topic`` (its fully qualified name)."""
        return Sealer(self._topic_key(topic))

    def verifier(self, topic: str, window: int = REPLAY_WINDOW, in_order: bool = False) -> Verifier:
        """The verifier of one subscription on ``topic`` (its fully qualified name).

        Args:
            window: Sequence numbers behind the newest still accepted once each.
            in_order: Accept each message only as the next of its publisher's (the first: any); ``window`` unused.
        """
        return Verifier(self._topic_key(topic), None if in_order else ReplayWindow(window))


class Sealer:
    """Numbers and tags what one publisher sends on one topic.

    Use: set the message's ``auth_sequence`` to :meth:`next_sequence`, serialize it, send :meth:`seal` of that.
    """

    def __init__(self, keyed: hmac.HMAC) -> None:
        self._keyed = keyed  # keyed once; each tag copies its state (half the cost of keying per message)
        self.sequence = 0

    def next_sequence(self) -> int:
        self.sequence += 1
        return self.sequence

    def seal(self, data: bytes) -> bytes:
        """``data`` (a serialized message ending with its tag field) with the tag filled in.

        Raises:
            ValueError: If ``data`` is too short to end with a sequence and a tag.
        """
        if len(data) < _HEADER + 8 + TAG_SIZE:
            raise ValueError(f'{len(data)} bytes cannot hold a sequence and a tag')
        body = data[:-TAG_SIZE]
        h = self._keyed.copy()
        h.update(body)
        return body + h.digest()


def sequence_of(data: bytes | memoryview) -> int:
    """The ``auth_sequence`` of a serialized message (the 8 bytes before its tag, in the CDR's byte order)."""
    little = len(data) > 1 and data[1] & 1
    return int.from_bytes(bytes(data[-TAG_SIZE - 8:-TAG_SIZE]), 'little' if little else 'big')


@dataclass
class Verifier:
    """Checks what one subscription receives on one topic, and counts what it refuses.

    Attributes:
        window: Unseen sequence numbers accepted in any order within it; ``None``: in order only.
        counts: Messages by verdict.
        last: The sequence number of the last message accepted (0: none yet).
    """

    keyed: hmac.HMAC
    window: ReplayWindow | None
    counts: dict[Verdict, int] = field(default_factory=lambda: dict.fromkeys(Verdict, 0))
    last: int = 0

    def check(self, data: bytes | memoryview) -> Verdict:
        """The verdict on one serialized message (counted)."""
        verdict = self._verdict(data)
        self.counts[verdict] += 1
        return verdict

    def _verdict(self, data: bytes | memoryview) -> Verdict:
        if len(data) < _HEADER + 8 + TAG_SIZE:
            return Verdict.UNAUTHENTICATED
        h = self.keyed.copy()
        h.update(data[:-TAG_SIZE])
        if not hmac.compare_digest(h.digest(), bytes(data[-TAG_SIZE:])):
            return Verdict.UNAUTHENTICATED
        seq = sequence_of(data)
        if seq < 1:
            return Verdict.REPLAYED
        if self.window is None:
            if self.last and seq != self.last + 1:
                return Verdict.REPLAYED  # seen before, or a copy that came before the samples ahead of it
        elif self.window.accept(seq) != 'new':
            return Verdict.REPLAYED
        self.last = seq
        return Verdict.OK

    @property
    def refused(self) -> int:
        return self.counts[Verdict.UNAUTHENTICATED] + self.counts[Verdict.REPLAYED]

    def refusals(self) -> dict[str, int]:
        """What it refused, by verdict name (``unauthenticated``, ``replayed``)."""
        return {v.value: self.counts[v] for v in (Verdict.UNAUTHENTICATED, Verdict.REPLAYED)}


def refusals(verifiers: Mapping[str, Verifier]) -> dict[str, dict[str, int]]:
    """Per topic, what the verifiers of a node refused (topics with none left out)."""
    return {t: v.refusals() for t, v in sorted(verifiers.items()) if v.refused}
