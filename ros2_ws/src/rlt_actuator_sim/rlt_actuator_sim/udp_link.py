"""The session with an external controller that both bridge modes share: datagrams out and in, HELLO/WELCOME,
heartbeats both ways, BYE or ABORT at the end, the link's counters, and the feedback awaited for a block.

The exchanges on top of it are :mod:`rlt_actuator_sim.udp_stream` (COMMAND datagrams, played on arrival) and
:mod:`rlt_actuator_sim.udp_upload` (numbered trajectories, played on the controller's clock); the protocol is
:mod:`rlt_actuator_sim.protocol` (``docs/controller_protocol.md``).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numpy as np

from rlt_actuator_sim import protocol as pr
from rlt_actuator_sim.channel import Channel, Faults
from rlt_actuator_sim.protocol import Datagram, Flag, MessageType, NackReason
from rlt_common.errors import ProtocolError, SafetyError
from rlt_common.stream import Measurements, Setpoints


@dataclass
class BridgeStats:
    """Link counters of one bridge (both directions).

    Attributes:
        sent: Datagrams sent. received: datagrams received (well-formed). malformed: refused on decode.
        resent: Commands, upload blocks or feedback requests sent again. duplicates: feedback samples
        received twice. stale: feedback for samples outside the block awaited. reordered / seq_gaps: from
        the controller's sequence numbers. nacks: refusals received. timeouts: waits that ran out.
        trajectories: uploads started. round_trip_max_s: longest time from a block's write to its last
        feedback (s).
    """

    sent: int = 0
    received: int = 0
    malformed: int = 0
    resent: int = 0
    duplicates: int = 0
    stale: int = 0
    reordered: int = 0
    seq_gaps: int = 0
    nacks: int = 0
    timeouts: int = 0
    trajectories: int = 0
    round_trip_max_s: float = 0.0


class UdpLink:
    """One session with the controller at ``host:port`` (the lifecycle part of a bridge backend).

    Args:
        host, port: The controller's address.
        sample_period: Ts (s), announced in HELLO; the controller refuses another.
        stroke_limit: Largest |command| sent (m).
        timeout: Wait for an answer before resending (s).
        max_retries: Resends of one request before giving up.
        heartbeat_period: Heartbeat when idle (s).
        heartbeat_timeout: Silence of the controller that aborts (s).
        max_datagram: Largest datagram sent (bytes).
        faults: Faults injected on what the bridge sends (tests, demonstrations).
        bind_host: Local address to bind (port chosen by the system).
    """

    def __init__(self, host: str, port: int, sample_period: float, stroke_limit: float,
                 timeout: float = 0.02, max_retries: int = 50, heartbeat_period: float = 0.1,
                 heartbeat_timeout: float = 1.0, max_datagram: int = pr.DEFAULT_MAX_DATAGRAM,
                 faults: Faults | None = None, bind_host: str = '0.0.0.0') -> None:
        self.Ts = sample_period
        self.stroke_limit = stroke_limit
        self.timeout = timeout
        self.max_retries = max_retries
        self.heartbeat_period = heartbeat_period
        self.heartbeat_timeout = heartbeat_timeout
        self.max_datagram = max_datagram
        self.address = (host, port)
        self.ch = Channel((bind_host if host not in ('127.0.0.1', 'localhost') else '127.0.0.1', 0),
                          (host, port), faults)
        self.stats = BridgeStats()
        self.seq = pr.SequenceMonitor()
        self._lock = threading.RLock()  # the executor (heartbeats) and the playback thread share the socket
        self._seq = 0
        self._next_sample = 0
        self._initial = math.nan
        self._active = False
        self._last_sent = 0.0
        self._last_heard = 0.0
        self.controller_status = 0

    # -- datagrams ----------------------------------------------------------------------------------
    def _send(self, d: Datagram) -> None:
        self._seq += 1
        d.sequence = self._seq
        self.ch.send(pr.encode(d))
        self.stats.sent += 1
        self._last_sent = time.monotonic()

    def _receive(self, timeout: float) -> Datagram | None:
        """One well-formed datagram from the controller, or None after ``timeout`` s.

        Raises:
            SafetyError: If the controller reports an abort while the session is active.
        """
        deadline = time.monotonic() + timeout
        while True:
            got = self.ch.receive(max(0.0, deadline - time.monotonic()))
            if got is None:
                self.ch.release_held()
                return None
            data, sender = got
            if sender[1] != self.address[1]:
                continue  # not from the controller's port
            try:
                d = pr.decode(data)
            except ProtocolError:
                self.stats.malformed += 1
                continue
            self.stats.received += 1
            self._last_heard = time.monotonic()
            kind = self.seq.observe(d.sequence)
            self.stats.reordered, self.stats.seq_gaps = self.seq.reordered, self.seq.gaps
            if kind == 'duplicate':
                continue
            if d.type in (MessageType.HEARTBEAT, MessageType.FEEDBACK, MessageType.NACK, MessageType.START,
                          MessageType.UPLOAD_ACK, MessageType.WELCOME, MessageType.BYE):
                self.controller_status = d.flags
            if self._active and d.flags & (Flag.ABORTED | Flag.ABORTING) and d.type is not MessageType.WELCOME:
                raise SafetyError(f'controller {self.where} reports an abort (status 0x{d.flags:04x}); it returns '
                                  'the specimen to the initial state itself')
            return d

    def _beat_if_idle(self) -> None:
        """A heartbeat when nothing else was sent for ``heartbeat_period`` (the controller's watchdog)."""
        if time.monotonic() - self._last_sent >= self.heartbeat_period:
            self._send(Datagram(MessageType.HEARTBEAT, sample_index=self._next_sample))

    def _wait(self) -> Datagram | None:
        """One datagram within ``timeout``, keeping the controller's watchdog fed meanwhile."""
        self._beat_if_idle()
        d = self._receive(self.timeout)
        if d is None:
            self.stats.timeouts += 1
        return d

    @property
    def where(self) -> str:
        """The controller's address, as messages name it."""
        return f'{self.address[0]}:{self.address[1]}'

    def _lost(self, what: str) -> SafetyError:
        return SafetyError(f'controller {self.where} did not answer {what} after {self.max_retries} resends '
                           f'({self.timeout * 1e3:.0f} ms each)')

    def _check_alive(self) -> None:
        """Raise SafetyError when the controller has been silent for longer than ``heartbeat_timeout``."""
        silent = time.monotonic() - self._last_heard
        if silent > self.heartbeat_timeout:
            raise SafetyError(f'controller {self.where} silent for {silent:.3f} s (heartbeat_timeout '
                              f'{self.heartbeat_timeout} s)')

    # -- lifecycle ----------------------------------------------------------------------------------
    @property
    def initial_position(self) -> float:
        return self._initial

    @property
    def samples_played(self) -> int:
        return self._next_sample

    def activate(self) -> None:
        """Open a session (HELLO -> WELCOME): the controller is at rest at its initial position.

        Raises:
            SafetyError: If the controller does not answer or refuses (another sample period, still moving).
        """
        with self._lock:
            for _ in range(self.max_retries + 1):
                self._send(Datagram(MessageType.HELLO, values=np.array([self.Ts])))
                t_end = time.monotonic() + max(self.timeout, 0.05)
                while time.monotonic() < t_end:
                    d = self._receive(t_end - time.monotonic())
                    if d is None:
                        break
                    if d.type is MessageType.WELCOME:
                        Ts, d0 = float(d.values[0]), float(d.values[1])
                        if abs(Ts - self.Ts) > 1e-12:
                            raise SafetyError(f'controller {self.where} runs at {Ts} s, not sample_period {self.Ts} s')
                        self._initial, self._next_sample, self._active = d0, 0, True
                        self._last_heard = time.monotonic()
                        return
                    if d.type is MessageType.NACK:
                        raise SafetyError(f'controller {self.where} refused the session '
                                          f'({nack_reason(d.reason)}; status 0x{d.flags:04x})')
            raise SafetyError(f'no controller answers at {self.where} (HELLO sent {self.max_retries + 1} times); '
                              'start it first (rlt emulator, or the lab controller)')

    def deactivate(self) -> None:
        """End the session with BYE (the test ended at rest); an aborted one was ended by :meth:`abort`."""
        with self._lock:
            if not self._active:
                self.ch.close()
                return
            self._active = False
            for _ in range(5):
                self._send(Datagram(MessageType.BYE, sample_index=self._next_sample))
                try:
                    d = self._receive(0.05)
                except SafetyError:
                    break
                if d is not None and d.type is MessageType.BYE:
                    break
            self.ch.close()

    def abort(self) -> None:
        """Tell the controller to drop what it holds and return to rest on its own (sent a few times)."""
        with self._lock:
            if self._active:
                for _ in range(3):
                    self._send(Datagram(MessageType.ABORT, sample_index=self._next_sample))
                self._active = False

    def service(self) -> None:
        """Heartbeat when idle, read what the controller sent, and check it is alive.

        Raises:
            SafetyError: On the controller's silence for ``heartbeat_timeout`` or its abort.
        """
        with self._lock:
            if not self._active:
                return
            self._beat_if_idle()
            while (d := self._receive(0.0)) is not None:
                self._route(d)
            try:
                self._check_alive()
            except SafetyError:
                self._active = False
                raise

    def _route(self, d: Datagram) -> None:
        """A datagram that came between exchanges (a mode with an asynchronous exchange acts on it)."""

    @staticmethod
    def _chunks(block: Setpoints, cap: int) -> list[tuple[int, int, np.ndarray]]:
        """``(first sample, count, commands)`` of the datagrams carrying ``block`` (one if held)."""
        cmd = np.asarray(block.command, dtype=float)
        if block.held:
            return [(block.sample_index, block.count, cmd[:1])]
        return [(block.sample_index + j, min(cap, block.count - j), cmd[j:j + cap]) for j in range(0, block.count, cap)]


class Awaited:
    """The feedback awaited for one block (its last sample only if held): what has come so far.

    Attributes:
        first: Stream index of the first sample awaited.
        vals: Shape ``(n, 3)``: d, v, f per sample awaited (NaN until it comes).
        have: Shape ``(n,)``: which have come.
        held: Feedback datagrams for it that report a controller hold before its samples (an underrun).
        since: When the block was written (monotonic s), for the round trip.
    """

    def __init__(self, block: Setpoints) -> None:
        self.block = block
        self.first, n = ((block.sample_index + block.count - 1, 1) if block.held else (block.sample_index, block.count))
        self.vals = np.full((n, 3), np.nan)
        self.have = np.zeros(n, dtype=bool)
        self.held = 0
        self.since = time.monotonic()

    @property
    def complete(self) -> bool:
        return bool(self.have.all())

    def overlaps(self, d: Datagram) -> bool:
        return self.first <= d.sample_index + d.count - 1 and d.sample_index < self.first + len(self.have)

    def take(self, d: Datagram, stats: BridgeStats) -> int:
        """Enter one FEEDBACK datagram's samples that belong here; return how many were new."""
        idx = d.sample_index + np.arange(d.count) - self.first
        inside = (idx >= 0) & (idx < len(self.have))
        if d.flags & Flag.UNDERRUN and inside.any():
            self.held += 1  # the controller held before this block's samples: it was disturbed
        stats.stale += int(np.count_nonzero(~inside))
        j = idx[inside]
        dup = self.have[j]
        stats.duplicates += int(np.count_nonzero(dup))
        j_new = j[~dup]
        self.vals[j_new] = d.values[inside][~dup]
        self.have[j_new] = True
        if len(j_new) and self.complete:
            stats.round_trip_max_s = max(stats.round_trip_max_s, time.monotonic() - self.since)
        return len(j_new)

    def missing(self) -> list[tuple[int, int]]:
        """``(first sample, count)`` of each run of samples still awaited."""
        pos = np.flatnonzero(~self.have)
        if not len(pos):
            return []
        breaks = np.flatnonzero(np.diff(pos) != 1) + 1
        return [(self.first + int(r[0]), len(r)) for r in np.split(pos, breaks)]

    def measurements(self) -> Measurements:
        """The block's measurements, with the controller's holds before it reported as underruns (the restart
        core repeats a load disturbed this way)."""
        v = self.vals
        return Measurements(setpoints=self.block, displacement=v[:, 0].copy(), velocity=v[:, 1].copy(),
                            force=v[:, 2].copy(), underruns=self.held)


def nack_reason(code: int) -> str:
    """A NACK's reason code in words."""
    try:
        return NackReason(code).name.lower().replace('_', ' ')
    except ValueError:
        return f'reason {code}'
