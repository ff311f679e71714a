"""The controller's side of the link, between the socket and :class:`~rlt_actuator_sim.controller.ControllerCore`:
what a conforming controller must check before it acts on a datagram (``docs/controller_protocol.md`` sections
4 and 8), and the version 2 handshake.

* Version 1 (unauthenticated) is accepted only from loopback, or with ``allow_v1``.
* Version 2: every datagram's tag is checked; HELLO and WELCOME carry the two nonces the session key is derived
  from; a session datagram seen before (or older than the replay window) is refused; a HELLO whose nonce was
  seen before is a replay unless it repeats the HELLO of the open session (its WELCOME was lost): that one is
  answered with the same WELCOME.
* During a session only its bridge is answered: a datagram from another address is refused.
* A HELLO that cannot be authenticated (no key here, another key, version 1 where it is not allowed) is
  answered with an unauthenticated version 1 NACK AUTH, so the bridge can say why.

Every refusal is counted by reason (``core.stats.refused``) and logged at most once per second per reason.
"""

from __future__ import annotations

import math
import sys
import time
from collections import OrderedDict, deque

import numpy as np

from rlt_actuator_sim import protocol as pr
from rlt_actuator_sim.controller import ControllerCore
from rlt_actuator_sim.controller_store import MAX_BLOCKS
from rlt_actuator_sim.linkauth import TAG_SIZE, LinkKey, ReplayWindow, new_nonce
from rlt_actuator_sim.protocol import Datagram, DatagramError, FeedbackTiming, Flag, MessageType, NackReason
from rlt_actuator_sim.udp_link import is_loopback

Address = tuple[str, int]
_NONCES_KEPT = 4096  # nonces of the HELLOs that opened a session, remembered to refuse a replayed one
#: Controller-to-bridge types: a controller never acts on them (section 2.3).
_TO_BRIDGE = frozenset({MessageType.WELCOME, MessageType.FEEDBACK, MessageType.UPLOAD_ACK, MessageType.NACK})


class ControllerLink:
    """Checks and the handshake around one :class:`ControllerCore`.

    Args:
        core: The protocol logic.
        key: The lab key, or None (version 1 only).
        allow_v1: Accept version 1 from any address (else from loopback only).
        prog: The program's name, for the refusal lines.
    """

    def __init__(self, core: ControllerCore, key: LinkKey | None = None, allow_v1: bool = False,
                 prog: str = 'controller_emulator') -> None:
        self.core = core
        self.key = key
        self.allow_v1 = allow_v1
        self.prog = prog
        self.version = 0                   # of the open session
        self.peer: Address | None = None   # the bridge of the open session
        self.replay = ReplayWindow()
        self._nonces: OrderedDict[bytes, None] = OrderedDict()
        self._session_nonce = b''
        self._welcome = b''                # the open session's WELCOME, for a repeated HELLO
        self._own_period = core.heartbeat_period
        self._logged: dict[str, float] = {}

    # -- out ------------------------------------------------------------------------------------------
    def encode(self, d: Datagram) -> bytes:
        """``d`` in the open session's version."""
        return pr.encode(d, self.key if self.version == 2 else None)

    def outgoing(self, ds: list[Datagram]) -> list[tuple[bytes, Address]]:
        """The core's own datagrams (ticks, heartbeats) for the session's bridge."""
        if self.peer is None:
            return []
        return [(self.encode(d), self.peer) for d in ds]

    # -- in -------------------------------------------------------------------------------------------
    def _refuse(self, reason: str, message: str) -> list[tuple[bytes, Address]]:
        refused = self.core.stats.refused
        refused[reason] = refused.get(reason, 0) + 1
        now = time.monotonic()
        if reason != 'repeated' and now - self._logged.get(reason, -math.inf) >= 1.0:  # a duplicate is no news
            self._logged[reason] = now
            print(f'{self.prog}: refused a datagram ({reason}): {message}; {refused[reason]} so far', file=sys.stderr,
                  flush=True)
        return []

    def _auth_nack(self, sender: Address, why: str, reason: str) -> list[tuple[bytes, Address]]:
        self._refuse(reason, why)
        nack = Datagram(MessageType.NACK, reason=int(NackReason.AUTH), flags=self.core.status)
        return [(pr.encode(nack), sender)]

    def receive(self, data: bytes, sender: Address, now: float) -> list[tuple[bytes, Address]]:
        """Act on one datagram from ``sender``; return ``(datagram, address)`` to send."""
        ver = pr.peek_version(data)
        is_hello = len(data) > 5 and data[5] == MessageType.HELLO
        v1_ok = self.allow_v1 or (self.key is None and is_loopback(sender[0]))  # a keyed controller: version 2
        if ver == 1 and not v1_ok:
            if is_hello:
                return self._auth_nack(sender, f'version 1 HELLO from {sender[0]}: this controller links '
                                               'unauthenticated only on loopback without a key, or with --allow-v1',
                                       'unauthenticated')
            return self._refuse('unauthenticated', f'version 1 datagram from {sender[0]}')
        if ver == 2 and self.key is None and is_hello:
            return self._auth_nack(sender, 'version 2 HELLO, and this controller has no key (--key-file)', 'no_key')
        try:
            d = pr.decode(data, self.key)
        except DatagramError as exc:
            if is_hello and exc.reason == 'bad_tag':
                return self._auth_nack(sender, str(exc), 'bad_tag')
            self.core.stats.malformed += exc.reason not in ('bad_tag', 'no_key')
            return self._refuse(exc.reason, str(exc))
        if d.type is MessageType.HELLO:
            if d.version == 1 and self.key is not None and self.core.active and self.version == 2:
                return self._auth_nack(sender, 'a version 1 HELLO while a version 2 session is open (no downgrade)',
                                       'unauthenticated')
            return self._hello(d, sender, now)
        if d.type in _TO_BRIDGE:
            return self._refuse('direction', f'{d.type.name} is a controller-to-bridge message')
        if d.type is MessageType.UPLOAD and d.blocks > MAX_BLOCKS:
            return self._refuse('block', f'UPLOAD of a {d.blocks}-block trajectory (at most {MAX_BLOCKS})')
        if self.core.active and sender != self.peer:
            return self._refuse('stranger', f'{d.type.name} from {sender[0]}:{sender[1]}, not the session\'s bridge')
        if self.core.active and d.version != self.version:
            return self._refuse('unauthenticated' if d.version == 1 else 'version',
                                f'a version {d.version} {d.type.name} in a version {self.version} session')
        if d.version == 2 and (kind := self.replay.accept(d.sequence)) != 'new':
            return self._refuse(kind, f'{d.type.name} datagram {d.sequence} seen before, or too old')
        if self.core.active:
            return [(self.encode(r), self.peer or sender) for r in self.core.dispatch(d, now)]
        # outside a session: answered to its sender, in its version
        key = self.key if d.version == 2 else None
        return [(pr.encode(r, key), sender) for r in self.core.dispatch(d, now)]

    def _hello(self, d: Datagram, sender: Address, now: float) -> list[tuple[bytes, Address]]:
        if d.version == 2:
            if d.nonce == self._session_nonce and sender == self.peer:
                return [(self._welcome, sender)]  # its WELCOME was lost: the same answer again
            if d.nonce in self._nonces:  # a HELLO that opened a session before: a replay
                return self._refuse('replayed', f'a HELLO seen before (from {sender[0]}:{sender[1]})')
        core = self.core
        if (core.active and sender != self.peer and now - core._last_heard <= core.heartbeat_timeout
                and core.hello_refusal(d) is None):
            # the session's bridge is alive: no one takes its session over (after its watchdog, anyone at rest)
            nack = Datagram(MessageType.NACK, sample_index=core.next_sample, reason=int(NackReason.BUSY),
                            flags=core.status | (int(Flag.HANDSHAKE) if d.version == 2 else 0), nonce=d.nonce)
            core.stats.nacks += 1
            self._refuse('in_use', f'a HELLO from {sender[0]}:{sender[1]} while the session of {self.peer} is alive')
            return [(pr.encode(nack, self.key if d.version == 2 else None), sender)]
        heard, period = core._last_heard, core.heartbeat_period  # a refused HELLO changes neither
        replies = core.dispatch(d, now)
        out: list[tuple[bytes, Address]] = []
        if not any(r.type is MessageType.WELCOME for r in replies):
            core._last_heard, core.heartbeat_period = heard, period
        for r in replies:
            if r.type is MessageType.WELCOME:
                core.heartbeat_period = min(self._own_period, float(d.values[1])) if d.version == 2 \
                    else self._own_period
                self._open(d, r, sender)
                out.append((self._welcome, sender))
            elif d.version == 2:  # a refusal of this HELLO, under the lab key
                r.flags |= int(Flag.HANDSHAKE)
                r.nonce = d.nonce
                out.append((pr.encode(r, self.key), sender))
            else:
                out.append((pr.encode(r), sender))
        return out

    def _open(self, hello: Datagram, welcome: Datagram, sender: Address) -> None:
        """A session opens with ``sender``: the version, the session key, the feedback capacity."""
        core = self.core
        self.version, self.peer = hello.version, sender
        core.fb_cap = pr.feedback_capacity(core.max_datagram, self.version)
        if self.version == 1:
            if self.key is not None:
                self.key.end_session()
            self._session_nonce = b''
            self._welcome = pr.encode(welcome)
            return
        assert self.key is not None  # a version 2 HELLO was authenticated with it
        mine = new_nonce()
        welcome.values = np.array([core.hw.actuator.sample_period, core.hw.initial_position, core.heartbeat_timeout])
        welcome.flags |= int(Flag.HANDSHAKE)
        welcome.timing, welcome.capacity = int(FeedbackTiming.BEFORE_COMMAND), core.fb_cap
        welcome.nonce, welcome.peer_nonce = hello.nonce, mine
        self._welcome = pr.encode(welcome, self.key)
        self.key.start_session(hello.nonce, mine)
        self._session_nonce = hello.nonce
        self._nonces[hello.nonce] = None
        if len(self._nonces) > _NONCES_KEPT:
            self._nonces.popitem(last=False)
        self.replay.reset()


class Hostile:
    """What a broken or hostile network adds to the controller's datagrams (``rlt emulator --hostile P``), to show
    that the bridge refuses and counts it and that the results stay those of a clean run: with probability ``p``
    per datagram sent, also a truncated copy, for FEEDBACK an authentic copy whose values are NaN, and in version
    2 a forged copy (its tag altered) and a replay of the datagram sent 1100 earlier (beyond the replay window).

    Args:
        p: Probability per datagram, in [0, 1).
        key: The lab key of the link's sessions (None: version 1).
        seed: Seed of the pattern.
    """

    REPLAY_AGE = 1100

    def __init__(self, p: float, link: ControllerLink, seed: int = 0) -> None:
        self.p = p
        self.link = link
        self._rng = np.random.default_rng(seed)
        self._sent: deque[bytes] = deque(maxlen=self.REPLAY_AGE)
        self.injected = 0

    def extra(self, data: bytes) -> list[bytes]:
        """The extra datagrams to send after ``data``."""
        self._sent.append(data)
        if not self.p or self._rng.random() >= self.p:
            return []
        out = [data[:-5]]
        v2 = self.link.version == 2 and self.link.key is not None and self.link.key.in_session
        body = data[:-TAG_SIZE] if v2 else data
        if data[5] == MessageType.FEEDBACK and len(body) > pr.HEADER_SIZE:
            nan = body[:pr.HEADER_SIZE] + np.full((len(body) - pr.HEADER_SIZE) // 8, np.nan).tobytes()
            out.append(nan + self.link.key.tag(nan, False) if v2 and self.link.key is not None else nan)
        if v2:
            out.append(data[:-1] + bytes([data[-1] ^ 0x5A]))
            if len(self._sent) == self.REPLAY_AGE and not self._sent[0][6] & int(Flag.HANDSHAKE):
                out.append(self._sent[0])
        self.injected += len(out)
        return out
