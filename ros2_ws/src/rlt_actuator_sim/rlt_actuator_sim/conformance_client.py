"""The conformance kit's side of the link: a raw client of the protocol that sends exactly what the kit chooses
(also what a bridge never sends: gaps, overlaps, forgeries, garbage) and records everything the controller
answers, with the time and size of each datagram. It feeds the controller's watchdog with heartbeats while it
waits, unless the kit is testing that watchdog (:attr:`KitClient.silent`). Also the kit's results (:class:`Check`),
its motion (:func:`ramp`) and how it names an answer (:func:`said`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rlt_actuator_sim import protocol as pr
from rlt_actuator_sim.channel import Channel
from rlt_actuator_sim.linkauth import LinkKey, new_nonce
from rlt_actuator_sim.protocol import Datagram, DatagramError, Flag, MessageType, NackReason
from rlt_actuator_sim.udp_link import is_loopback


@dataclass
class Got:
    """One datagram received: when (monotonic s), its size (bytes) and what it says (None: refused, ``error``)."""

    when: float
    size: int
    d: Datagram | None
    error: str = ''


class KitClient:
    """A raw protocol client of one controller.

    Args:
        host, port: The controller.
        sample_period: Ts announced in HELLO (s).
        key: The lab key (version 2), or None (version 1).
        heartbeat_period: The kit's heartbeat period, announced in HELLO (s).
        heartbeat_timeout: Announced in HELLO (s).
    """

    def __init__(self, host: str, port: int, sample_period: float, key: LinkKey | None,
                 heartbeat_period: float = 0.1, heartbeat_timeout: float = 1.0) -> None:
        self.address = (host, port)
        self.Ts = sample_period
        self.key = key
        self.version = 1 if key is None else 2
        self.heartbeat_period = heartbeat_period
        self.heartbeat_timeout = heartbeat_timeout
        self.ch = Channel(('127.0.0.1' if is_loopback(host) else '0.0.0.0', 0), (host, port))
        self.seq = 0
        self.next_sample = 0
        self.silent = False
        self.log: list[Got] = []
        self.welcome: Datagram | None = None
        self._last_sent = 0.0

    def close(self) -> None:
        self.ch.close()

    # -- out ------------------------------------------------------------------------------------------
    def encode(self, d: Datagram) -> bytes:
        self.seq += 1
        d.sequence = self.seq
        return pr.encode(d, self.key)

    def send(self, d: Datagram) -> bytes:
        """Send ``d`` (numbered, tagged in version 2); return the bytes sent."""
        data = self.encode(d)
        self.send_raw(data)
        return data

    def send_raw(self, data: bytes) -> None:
        self.ch.send(data)
        self._last_sent = time.monotonic()

    # -- in -------------------------------------------------------------------------------------------
    def _decode(self, data: bytes) -> Got:
        now = time.monotonic()
        try:
            if self.version == 2 and pr.peek_version(data) == 1:
                return Got(now, len(data), pr.decode(data))  # an unauthenticated refusal (NACK AUTH)
            return Got(now, len(data), pr.decode(data, self.key))
        except DatagramError as exc:
            return Got(now, len(data), None, f'{exc.reason}: {exc}')

    def poll(self, duration: float, until: Callable[[Datagram], bool] | None = None) -> list[Got]:
        """Receive for ``duration`` s (or until a datagram satisfies ``until``), heartbeating unless silent."""
        out: list[Got] = []
        deadline = time.monotonic() + duration
        while (now := time.monotonic()) < deadline:
            if not self.silent and now - self._last_sent >= self.heartbeat_period:
                self.send(Datagram(MessageType.HEARTBEAT, sample_index=self.next_sample))
            got = self.ch.receive(min(deadline - now, self.heartbeat_period / 2))
            if got is None:
                continue
            if got[1][1] != self.address[1]:
                continue
            g = self._decode(got[0])
            self.log.append(g)
            out.append(g)
            if until is not None and g.d is not None and until(g.d):
                break
        return out

    def expect(self, duration: float, until: Callable[[Datagram], bool]) -> Datagram | None:
        """The first datagram within ``duration`` s that satisfies ``until``, or None."""
        for g in self.poll(duration, until):
            if g.d is not None and until(g.d):
                return g.d
        return None

    # -- exchanges -----------------------------------------------------------------------------------
    def hello(self, sample_period: float | None = None, timeout: float = 1.0) -> Datagram | None:
        """HELLO (retried every 0.1 s) and its answer: WELCOME (the session opens) or NACK; None if silent."""
        nonce = new_nonce()
        period = self.Ts if sample_period is None else sample_period
        if self.version == 1:
            d = Datagram(MessageType.HELLO, values=np.array([period]))
        else:
            d = Datagram(MessageType.HELLO, flags=int(Flag.HANDSHAKE), nonce=nonce,
                         values=np.array([period, self.heartbeat_period, self.heartbeat_timeout]))
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.send(d)
            got = self.expect(0.1, lambda x: x.type in (MessageType.WELCOME, MessageType.NACK))
            if got is None:
                continue
            if got.type is MessageType.WELCOME and self.version == 2:
                if got.nonce != nonce:
                    continue
                assert self.key is not None
                self.key.start_session(nonce, got.peer_nonce)
            if got.type is MessageType.WELCOME:
                self.welcome, self.next_sample = got, 0
            return got
        return None

    def ask(self, d: Datagram, until: Callable[[Datagram], bool], timeout: float = 0.3,
            tries: int = 4) -> Datagram | None:
        """Send ``d`` (anew, as a lost request is) until an answer satisfies ``until``, ``tries`` times at most."""
        for _ in range(tries):
            self.send(d)
            if (got := self.expect(timeout, until)) is not None:
                return got
        return None

    def feedback(self, first: int, count: int, timeout: float) -> tuple[np.ndarray, list[Datagram]]:
        """Collect FEEDBACK for samples ``first .. first + count - 1`` (shape ``(count, 3)``, NaN where none came)
        and the datagrams that carried it, for up to ``timeout`` s (less once all have come); what is still
        missing then is asked for with RESEND (three times at most), as a bridge does."""
        vals = np.full((count, 3), np.nan)
        seen: list[Datagram] = []

        def take(d: Datagram) -> bool:
            if d.type is MessageType.FEEDBACK:
                idx = d.sample_index + np.arange(d.count) - first
                ok = (idx >= 0) & (idx < count)
                vals[idx[ok]] = d.values[ok]
                seen.append(d)
            return bool(np.all(np.isfinite(vals)))

        self.poll(timeout, take)
        for _ in range(3):
            pos = np.flatnonzero(np.isnan(vals[:, 0]))
            if not len(pos):
                break
            for run in np.split(pos, np.flatnonzero(np.diff(pos) != 1) + 1):
                self.send(Datagram(MessageType.RESEND, sample_index=first + int(run[0]), count=len(run)))
            self.poll(0.3 + len(pos) * 1e-5, take)
        return vals, seen

    def probe(self, value: float, timeout: float = 0.5) -> Datagram | None:
        """A COMMAND of ``value`` (the position held) far beyond any sample, which a controller must refuse naming
        the next sample it expects (and its status): its answer, or None."""
        self.send(Datagram(MessageType.COMMAND, sample_index=1 << 40, count=1, values=np.array([value])))
        return self.expect(timeout, lambda d: d.type in (MessageType.NACK, MessageType.FEEDBACK))

    def controller_next(self, value: float, timeout: float = 0.3) -> int:
        """The next sample the controller will play: from its next HEARTBEAT, or else from a :meth:`probe`
        (-1 if neither says)."""
        hb = self.expect(timeout, lambda d: d.type is MessageType.HEARTBEAT)
        if hb is not None:
            return hb.sample_index
        nk = self.probe(value)
        return nk.sample_index if nk is not None and nk.type is MessageType.NACK else -1

    def status_within(self, timeout: float, bits: int) -> Datagram | None:
        """The first controller datagram within ``timeout`` s whose status has any of ``bits``."""
        return self.expect(timeout, lambda d: bool(d.flags & bits) and d.type is not MessageType.NACK)

    def heartbeat_gaps(self, since: float) -> list[float]:
        """Seconds between the controller's HEARTBEATs logged since ``since`` (monotonic s)."""
        t = [g.when for g in self.log if g.when >= since and g.d is not None and g.d.type is MessageType.HEARTBEAT]
        return [b - a for a, b in zip(t, t[1:])] if len(t) > 1 else [math.inf]


@dataclass
class Check:
    """One requirement's result: ``status`` is ``pass``, ``FAIL`` or ``undecided``."""

    rid: str
    section: str
    title: str
    status: str
    detail: str = ''


def ramp(a: float, b: float, n: int) -> np.ndarray:
    """``n`` samples from ``a`` (excluded) to ``b`` (included), smooth (half a cosine): shape ``(n,)`` (m)."""
    k = np.arange(1, n + 1)
    return a + (b - a) * (1.0 - np.cos(np.pi * k / n)) / 2.0


def said(d: Datagram | None) -> str:
    """What an answer was, in words."""
    if d is None:
        return 'no answer'
    what = d.type.name
    if d.type is MessageType.NACK:
        what += ' ' + (NackReason(d.reason).name if d.reason in NackReason._value2member_map_ else str(d.reason))
    return f'{what} (sample_index {d.sample_index}, count {d.count}, flags 0x{d.flags:04x})'
