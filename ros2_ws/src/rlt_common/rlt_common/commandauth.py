"""Proofs of the graph's commands (pure Python: :mod:`hmac`): the start and stop services (``rlt_msgs/srv/Command``).

A request carries an HMAC, under the service's key ``HMAC(K, b'RLTG service ' + service)`` (K the run key,
:meth:`rlt_common.graphauth.GraphKey.command_guard`), of the session, a random 64-bit nonce, the requester's
wall-clock time and its name. A server takes a request once: a stale time (more than :data:`COMMAND_FRESHNESS`
from its clock) or a nonce seen before is refused as replayed, a wrong or missing proof as unauthenticated; the
refusals are counted like a topic's. The answer is tagged over the request's nonce (:func:`answer_tag`), so a
requester knows it came from the run's graph, not a stranger's server of the same name.
"""

from __future__ import annotations

import hmac
import secrets
import struct
from dataclasses import dataclass, field

from rlt_common.graphauth import TAG_SIZE, GraphKey, Verdict

__all__ = ['COMMAND_FRESHNESS', 'CommandGuard', 'CommandSigner', 'answer_tag', 'command_guard', 'command_signer']

#: How far a command's time may be from the server's clock (s): a request older than this is refused as a replay
#: (its nonce is no longer remembered). The hosts of a run across hosts need clocks this close (NTP, PTP).
COMMAND_FRESHNESS = 30.0
_U64 = 2**64 - 1


def _command_bytes(session: int, nonce: int, stamp: float, requester: str) -> bytes:
    return struct.pack('<QQd', session, nonce, stamp) + requester.encode()


class CommandSigner:
    """A requester's proofs of its commands on one service (see the module's *Commands*)."""

    def __init__(self, keyed: hmac.HMAC, session: int, requester: str) -> None:
        self._keyed = keyed
        self.session = session
        self.requester = requester

    def sign(self, now: float) -> tuple[int, float, bytes]:
        """A fresh ``(nonce, stamp, tag)`` for a request sent at wall-clock time ``now`` (s)."""
        nonce = secrets.randbits(64)
        h = self._keyed.copy()
        h.update(_command_bytes(self.session, nonce, now, self.requester))
        return nonce, now, h.digest()

    def answer_ok(self, nonce: int, success: bool, message: str, tag: bytes) -> bool:
        """Whether an answer to the request of ``nonce`` came from the run's graph (:func:`answer_tag`)."""
        return hmac.compare_digest(answer_tag(self._keyed, nonce, success, message), bytes(tag))


def answer_tag(keyed: hmac.HMAC, nonce: int, success: bool, message: str) -> bytes:
    """The tag of a service's answer to the request of ``nonce``."""
    h = keyed.copy()
    h.update(b'answer' + struct.pack('<Q?', nonce, success) + message.encode())
    return h.digest()


@dataclass
class CommandGuard:
    """A server's check of the commands on one service: each request proved with the run key, fresh, and taken
    once; refusals counted like a topic's (:meth:`refusals`).

    Attributes:
        session: The run's session.
        freshness: How far a request's time may be from the server's clock (s).
        counts: Requests by verdict.
    """

    keyed: hmac.HMAC
    session: int
    freshness: float = COMMAND_FRESHNESS
    counts: dict[Verdict, int] = field(default_factory=lambda: dict.fromkeys(Verdict, 0))
    _nonces: dict[int, float] = field(default_factory=dict)

    def check(self, session: int, nonce: int, stamp: float, requester: str, tag: bytes, now: float) -> Verdict:
        """The verdict on one request (counted), the server's wall-clock time ``now`` (s)."""
        verdict = self._verdict(int(session), int(nonce), float(stamp), str(requester), bytes(tag), now)
        self.counts[verdict] += 1
        return verdict

    def _verdict(self, session: int, nonce: int, stamp: float, requester: str, tag: bytes, now: float) -> Verdict:
        h = self.keyed.copy()
        h.update(_command_bytes(session & _U64, nonce & _U64, stamp, requester))
        if session != self.session or len(tag) != TAG_SIZE or not hmac.compare_digest(h.digest(), tag):
            return Verdict.UNAUTHENTICATED
        for n, t in list(self._nonces.items()):  # forget what is too old to be taken anyway
            if now - t > 2.0 * self.freshness:
                del self._nonces[n]
        if not abs(now - stamp) <= self.freshness or nonce in self._nonces:
            return Verdict.REPLAYED
        self._nonces[nonce] = now
        return Verdict.OK

    def answer(self, nonce: int, success: bool, message: str) -> bytes:
        """The tag of this server's answer (:func:`answer_tag`)."""
        return answer_tag(self.keyed, int(nonce) & _U64, success, message)

    @property
    def refused(self) -> int:
        return self.counts[Verdict.UNAUTHENTICATED] + self.counts[Verdict.REPLAYED]

    def refusals(self) -> dict[str, int]:
        """What it refused, by verdict name (``unauthenticated``, ``replayed``)."""
        return {v.value: self.counts[v] for v in (Verdict.UNAUTHENTICATED, Verdict.REPLAYED)}


def command_guard(key: GraphKey, service: str, session: int, freshness: float = COMMAND_FRESHNESS) -> CommandGuard:
    """A server's check of the commands on ``service`` (its fully qualified name) for ``session``."""
    return CommandGuard(key.service_key(service), int(session), freshness)


def command_signer(key: GraphKey, service: str, session: int, requester: str) -> CommandSigner:
    """A requester's proofs of its commands on ``service`` (its fully qualified name) for ``session``."""
    return CommandSigner(key.service_key(service), int(session), requester)
