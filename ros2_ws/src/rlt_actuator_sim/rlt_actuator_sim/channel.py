"""A UDP endpoint for the controller protocol, with optional fault injection on what it sends.

Both sides of the bridge (``udp_bridge`` and the controller emulator) send through :class:`Channel`, so
tests and demonstrations can make the link lose, duplicate, reorder or delay datagrams with a seeded,
repeatable pattern (:class:`Faults`), in either direction, on loopback.
"""

from __future__ import annotations

import heapq
import random
import select
import socket
import time
from dataclasses import dataclass

from rlt_common.errors import ConfigError


@dataclass(frozen=True)
class Faults:
    """Faults injected on sending (probabilities per datagram, 0..1).

    Attributes:
        drop: Probability that a datagram is not sent.
        duplicate: Probability that it is sent twice.
        reorder: Probability that it is held back and sent after the next one.
        delay: Extra latency added to every datagram (s); sent by :meth:`Channel.flush`.
        seed: Seed of the fault pattern.
    """

    drop: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ('drop', 'duplicate', 'reorder'):
            v = getattr(self, name)
            if not 0.0 <= v < 1.0:
                raise ConfigError('faults', name, f'must be in [0, 1), got {v!r}')
        if not 0.0 <= self.delay <= 10.0:
            raise ConfigError('faults', 'delay', f'must be in [0, 10] s, got {self.delay!r}')

    @property
    def any(self) -> bool:
        return bool(self.drop or self.duplicate or self.reorder or self.delay)


class Channel:
    """A bound UDP socket that sends to one peer (or answers whoever wrote last).

    Args:
        bind: ``(host, port)`` to bind; port 0 picks a free one (see :attr:`address`).
        peer: ``(host, port)`` to send to; ``None`` until a datagram arrives (a server).
        faults: Faults to inject on sending.
    """

    def __init__(self, bind: tuple[str, int], peer: tuple[str, int] | None = None,
                 faults: Faults | None = None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            # Deep kernel buffers: a burst of a whole restart cycle must not overflow them.
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
            self.sock.bind(bind)
        except OSError as exc:
            self.sock.close()
            raise ConfigError('udp', 'bind', f'cannot bind {bind[0]}:{bind[1]}: {exc.strerror}') from None
        self.sock.setblocking(False)
        self.peer = peer
        self.faults = faults or Faults()
        self._rng = random.Random(self.faults.seed)
        # datagrams held back (reordered) or delayed keep the address they were sent to
        self._held: tuple[bytes, tuple[str, int]] | None = None
        self._delayed: list[tuple[float, int, bytes, tuple[str, int]]] = []
        self._n = 0
        self.sent = 0
        self.dropped = 0
        self.duplicated = 0
        self.reordered = 0

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def close(self) -> None:
        self.sock.close()

    def send(self, data: bytes) -> None:
        """Send one datagram to the peer, through the fault injector."""
        if self.peer is None:
            return
        f = self.faults
        to = self.peer
        if not f.any:
            self._raw(data, to)
            return
        r = self._rng
        if f.drop and r.random() < f.drop:
            self.dropped += 1
            return
        copies = 2 if f.duplicate and r.random() < f.duplicate else 1
        self.duplicated += copies - 1
        for _ in range(copies):
            if self._held is None and f.reorder and r.random() < f.reorder:
                self._held = (data, to)
                self.reordered += 1
                continue
            self._out(data, to)
            if self._held is not None:
                held, self._held = self._held, None
                self._out(*held)

    def _out(self, data: bytes, to: tuple[str, int]) -> None:
        if self.faults.delay:
            self._n += 1
            heapq.heappush(self._delayed, (time.monotonic() + self.faults.delay, self._n, data, to))
            self.flush()
        else:
            self._raw(data, to)

    def flush(self) -> None:
        """Send the delayed datagrams that are due, and a held-back one that waited long enough."""
        now = time.monotonic()
        while self._delayed and self._delayed[0][0] <= now:
            _, _, data, to = heapq.heappop(self._delayed)
            self._raw(data, to)

    def release_held(self) -> None:
        """Send a datagram held back for reordering now (nothing followed it)."""
        if self._held is not None:
            held, self._held = self._held, None
            self._out(*held)

    def _raw(self, data: bytes, to: tuple[str, int] | None) -> None:
        if to is None:  # send() refuses before a peer is known
            return
        try:
            self.sock.sendto(data, to)
            self.sent += 1
        except (BlockingIOError, InterruptedError):
            # The kernel buffer is full: the datagram is lost, as it would be on the wire; the protocol
            # recovers it by resending.
            self.dropped += 1
        except OSError:
            self.dropped += 1  # e.g. ECONNREFUSED from an earlier datagram to a port nobody listens on

    def receive(self, timeout: float) -> tuple[bytes, tuple[str, int]] | None:
        """Wait up to ``timeout`` s for one datagram (sending delayed ones as they fall due meanwhile).

        Returns:
            ``(data, sender)``, or ``None`` on timeout.
        """
        deadline = time.monotonic() + max(0.0, timeout)
        while True:
            if self._delayed:
                self.flush()
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                now = time.monotonic()
                if now >= deadline:
                    return None
                wait = deadline - now
                if self._delayed:
                    wait = min(wait, max(0.0, self._delayed[0][0] - now))
                select.select([self.sock], [], [], wait)
                continue
            except ConnectionRefusedError:
                continue  # an ICMP port-unreachable for an earlier send, not a datagram
            return data, addr
