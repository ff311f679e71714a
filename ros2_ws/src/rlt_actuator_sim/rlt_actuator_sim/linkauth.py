"""Authentication of the controller link (protocol version 2): the lab's key file, the session key, the
HMAC-SHA256 tag of every datagram, the replay window, and the per-direction sequence statistics.

Version 2 appends a 32-byte HMAC-SHA256 tag to every datagram (``docs/controller_protocol.md`` section 4). The
handshake (HELLO, WELCOME and a refusal of a HELLO, flag ``HANDSHAKE``) is tagged with the **lab key** K from
the key file; everything else with the **session key** ``HMAC(K, b'RLTB session' + bridge nonce + controller
nonce)``, so that a datagram recorded in one session is refused in every other. Within a session a replayed
datagram is refused by its sequence number (:class:`ReplayWindow`). Nothing here is hand-made cryptography:
the tags are :func:`hmac.digest` and compared with :func:`hmac.compare_digest`.
"""

from __future__ import annotations

import argparse
import hashlib
import hmac
import secrets
import sys
from pathlib import Path

from rlt_common.errors import ConfigError
from rlt_common.keys import KEY_BYTES, ReplayWindow, generate_key_file, read_key_file

__all__ = ['KEY_BYTES', 'LinkKey', 'ReplayWindow', 'SequenceMonitor', 'generate_key_file', 'new_nonce',
           'read_key_file']
TAG_SIZE = 32    #: HMAC-SHA256
NONCE_SIZE = 16  #: per session and side
_SESSION_LABEL = b'RLTB session'


class LinkKey:
    """The lab key and, once a session is open, its session key.

    Args:
        key: The lab key (:data:`KEY_BYTES` bytes).
    """

    def __init__(self, key: bytes) -> None:
        if len(key) != KEY_BYTES:
            raise ConfigError('key', '', f'{len(key)} bytes; {KEY_BYTES} expected')
        self._key = key
        # keyed once: a tag then copies the keyed state (half the cost of keying HMAC for every datagram)
        self._lab = hmac.new(key, digestmod=hashlib.sha256)
        self._session: hmac.HMAC | None = None

    @property
    def in_session(self) -> bool:
        return self._session is not None

    def start_session(self, bridge_nonce: bytes, controller_nonce: bytes) -> None:
        """Derive the session key from both sides' nonces (section 4.2)."""
        session = hmac.digest(self._key, _SESSION_LABEL + bridge_nonce + controller_nonce, 'sha256')
        self._session = hmac.new(session, digestmod=hashlib.sha256)

    def end_session(self) -> None:
        self._session = None

    def tag(self, data: bytes, handshake: bool) -> bytes:
        """The tag of ``data`` (header and payload) with the lab key (handshake) or the session key.

        Raises:
            ConfigError: For a session datagram when no session is open (a programming error).
        """
        base = self._lab if handshake else self._session
        if base is None:
            raise ConfigError('link', 'session', 'no session key: a session datagram before the handshake')
        h = base.copy()
        h.update(data)
        return h.digest()

    def verify(self, data: bytes, tag: bytes, handshake: bool) -> bool:
        """Whether ``tag`` authenticates ``data`` (False for a session datagram outside a session)."""
        base = self._lab if handshake else self._session
        if base is None:
            return False
        h = base.copy()
        h.update(data)
        return hmac.compare_digest(h.digest(), tag)


def new_nonce() -> bytes:
    """A session nonce (:data:`NONCE_SIZE` random bytes)."""
    return secrets.token_bytes(NONCE_SIZE)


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


def main(argv: list[str] | None = None, prog: str = 'keygen') -> int:
    """``rlt keygen FILE [--force]`` / ``ros2 run rlt_actuator_sim keygen FILE``: a new run key, mode 0600."""
    ap = argparse.ArgumentParser(prog=prog, description='Write a new run key: 256 random bits as 64 hex digits, '
                                 'readable by its owner only. The graph authenticates its setpoints, measurements, '
                                 'targets and forces with it (every node: key_file; rlt run --key-file), and the '
                                 'controller link (protocol version 2) too: give the same file to the bridge '
                                 '(actuator_node.controller_key_file) and to the controller.')
    ap.add_argument('file', type=Path, help='where to write it (never overwritten without --force)')
    ap.add_argument('--force', action='store_true', help='replace an existing file')
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        generate_key_file(args.file, args.force)
    except ConfigError as exc:
        print(f'{prog}: error: {exc}', file=sys.stderr)
        return 2
    print(f'{prog}: wrote a new key to {args.file} (mode 0600)', file=sys.stderr)
    return 0
