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

import numpy as np

from rlt_actuator_sim import protocol as pr
from rlt_actuator_sim.channel import Channel, Faults
from rlt_actuator_sim.link_account import BridgeStats, LinkOptions, RefusalLog
from rlt_actuator_sim.linkauth import ReplayWindow, new_nonce
from rlt_actuator_sim.protocol import Datagram, DatagramError, FeedbackTiming, Flag, MessageType, NackReason
from rlt_actuator_sim.timing_check import TimingCheck, verdict
from rlt_common.errors import ConfigError, SafetyError
from rlt_common.stream import Measurements, Setpoints

__all__ = ['BridgeStats', 'LinkOptions', 'UdpLink', 'is_loopback', 'nack_reason']

#: NACK reasons the bridge acts on itself (the others end the exchange with the reason named).
_HANDLED_NACKS = (NackReason.GAP, NackReason.UNKNOWN_TRAJECTORY)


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
        options: Authentication and the checks (:class:`LinkOptions`).

    Raises:
        ConfigError: Version 1 (no key) to a controller that is not on loopback, without ``allow_v1``.
    """

    def __init__(self, host: str, port: int, sample_period: float, stroke_limit: float,
                 timeout: float = 0.02, max_retries: int = 50, heartbeat_period: float = 0.1,
                 heartbeat_timeout: float = 1.0, max_datagram: int = pr.DEFAULT_MAX_DATAGRAM,
                 faults: Faults | None = None, bind_host: str = '0.0.0.0', options: LinkOptions | None = None) -> None:
        self.o = o = options or LinkOptions()
        if o.key is None and not (is_loopback(host) or o.allow_v1):
            raise ConfigError('actuator_node', 'controller_key_file', f'needed for the controller at {host} (not '
                              'loopback): make a key with rlt keygen, or set controller_allow_v1 to link '
                              'unauthenticated')
        self.version = 1 if o.key is None else 2
        self.Ts = sample_period
        self.stroke_limit = stroke_limit
        self.timeout = timeout
        self.max_retries = max_retries
        self.heartbeat_period = heartbeat_period
        self.heartbeat_timeout = heartbeat_timeout
        self.max_datagram = max_datagram
        self.address = (host, port)
        self.ch = Channel((bind_host if not is_loopback(host) else '127.0.0.1', 0), (host, port), faults)
        self.stats = BridgeStats()
        self.refusals = RefusalLog(self.stats, o, self.where)
        self.seq = pr.SequenceMonitor()
        self.replay = ReplayWindow()
        self.timing = TimingCheck()
        self._timing_strikes = 0
        self._lock = threading.RLock()  # the executor (heartbeats) and the playback thread share the socket
        self._seq = 0
        self._next_sample = 0
        self._initial = math.nan
        self._active = False
        self._handshake = b''  # the bridge's nonce while a HELLO waits for its answer
        self._last_sent = 0.0
        self._last_heard = 0.0
        self.controller_status = 0
        self.controller_watchdog = math.nan  # s, as WELCOME declared it (version 2)

    # -- datagrams ----------------------------------------------------------------------------------
    def _send(self, d: Datagram) -> None:
        self._seq += 1
        d.sequence = self._seq
        self.ch.send(pr.encode(d, self.o.key))
        self.stats.sent += 1
        self._last_sent = time.monotonic()

    def _decode(self, data: bytes) -> Datagram | None:
        """The datagram, or None once refused and counted (section 6.2)."""
        try:
            if self.version == 2 and pr.peek_version(data) == 1:
                d = pr.decode(data)
                if self._handshake and d.type is MessageType.NACK:
                    return d  # a controller that cannot authenticate says why (it has no key, or speaks v1)
                raise DatagramError('unauthenticated', f'{d.type.name}: an unauthenticated (version 1) datagram '
                                                       'in an authenticated session')
            d = pr.decode(data, self.o.key)
        except DatagramError as exc:
            self.stats.malformed += exc.reason not in ('bad_tag', 'no_key', 'unauthenticated')
            self.refusals.refuse(exc.reason, str(exc))
            return None
        if d.type in (MessageType.HELLO, MessageType.COMMAND, MessageType.UPLOAD, MessageType.RESEND,
                      MessageType.ABORT):
            self.refusals.refuse('direction', f'{d.type.name} is a bridge-to-controller message')
            return None
        if self.version == 2 and d.flags & Flag.HANDSHAKE and (not self._handshake or d.nonce != self._handshake):
            self.refusals.refuse('replayed', f'a {d.type.name} that answers no HELLO of this bridge (a replay)')
            return None
        if self.version == 2 and not d.flags & Flag.HANDSHAKE:
            kind = self.replay.accept(d.sequence)
            if kind != 'new':
                self.refusals.refuse(kind, f'{d.type.name} datagram {d.sequence} was seen before, or is older than '
                                           'the replay window')
                return None
        return d

    def _receive(self, timeout: float) -> Datagram | None:
        """One accepted datagram from the controller, or None after ``timeout`` s.

        Raises:
            SafetyError: If the controller reports an abort while the session is active, or the refusals pass
                the limit.
        """
        deadline = time.monotonic() + timeout
        while True:
            got = self.ch.receive(max(0.0, deadline - time.monotonic()))
            if got is None:
                self.ch.release_held()
                self.refusals.check(time.monotonic())
                return None
            data, sender = got
            if sender[1] != self.address[1] or (sender[0] != self.address[0] and not is_loopback(sender[0])):
                self.refusals.refuse('stranger', f'a datagram from {sender[0]}:{sender[1]}, not the controller')
                continue
            d = self._decode(data)
            if d is None:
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
            if d.type is MessageType.NACK:
                self.stats.nacks += 1
                name = nack_reason(d.reason).replace(' ', '_')
                self.stats.nack_reasons[name] = self.stats.nack_reasons.get(name, 0) + 1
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
                           f'({self.timeout * 1e3:.0f} ms each; actuator_node.bridge_timeout, bridge_retries)')

    def _check_alive(self) -> None:
        """Raise SafetyError when the controller has been silent for longer than ``heartbeat_timeout``."""
        silent = time.monotonic() - self._last_heard
        if silent > self.heartbeat_timeout:
            raise SafetyError(f'controller {self.where} silent for {silent:.3f} s (heartbeat_timeout '
                              f'{self.heartbeat_timeout} s)')

    def _observe(self, m: Measurements) -> None:
        """One measured block for the feedback-timing check (a copy; judged by :meth:`check_timing`)."""
        if self.o.timing_check and not m.setpoints.held:
            self.timing.feed(m.setpoints.sample_index, m.setpoints.command, m.displacement)

    def check_timing(self) -> None:
        """Judge the complete windows of the feedback-timing check (section 3.3), outside the link's lock.

        Raises:
            SafetyError: When ``timing_windows`` windows in a row find feedback that answers its own command.
        """
        st = self.stats
        for rho, z, last in self.timing.evaluate():
            st.timing_windows += 1
            st.timing_rho, st.timing_z = rho, z
            v = verdict(rho, z)
            if v == 'ok':
                self._timing_strikes = 0
                continue
            st.timing_suspect += 1
            self._timing_strikes = self._timing_strikes + 1 if v == 'abort' else 0
            what = (f'controller {self.where}: its feedback answers the command of the same sample (z {z:.1f}, '
                    f'step share {rho:.2f}, window to sample {last}): it measures after the command acts, not '
                    'before as it declared (docs/controller_protocol.md section 3)')
            if self._timing_strikes >= self.o.timing_windows:
                raise SafetyError(what)
            self.o.log(f'warning: {what}')

    # -- lifecycle ----------------------------------------------------------------------------------
    @property
    def initial_position(self) -> float:
        return self._initial

    @property
    def samples_played(self) -> int:
        return self._next_sample

    def _hello(self) -> Datagram:
        if self.version == 1:
            return Datagram(MessageType.HELLO, values=np.array([self.Ts]))
        return Datagram(MessageType.HELLO, flags=int(Flag.HANDSHAKE), nonce=self._handshake,
                        values=np.array([self.Ts, self.heartbeat_period, self.heartbeat_timeout]))

    def activate(self) -> None:
        """Open a session (HELLO -> WELCOME): the controller is at rest at its initial position.

        Raises:
            SafetyError: If the controller does not answer or refuses (another sample period, still moving, not
                at the case's initial position, another feedback timing, no common key).
        """
        with self._lock:
            self._handshake = new_nonce()
            try:
                for _ in range(self.max_retries + 1):
                    self._send(self._hello())
                    t_end = time.monotonic() + max(self.timeout, 0.05)
                    while time.monotonic() < t_end:
                        d = self._receive(t_end - time.monotonic())
                        if d is None:
                            break
                        if d.type is MessageType.WELCOME:
                            self._welcome(d)
                            return
                        if d.type is MessageType.NACK and (d.version == 1 or d.nonce == self._handshake):
                            raise SafetyError(self._refusal(d))
            finally:
                self._handshake = b''
            raise SafetyError(f'no controller answers at {self.where} (HELLO version {self.version} sent '
                              f'{self.max_retries + 1} times); start it first (rlt emulator, or the lab controller)'
                              + ('; a controller that speaks only version 1 ignores version 2' if self.version == 2
                                 else ''))

    def _refusal(self, d: Datagram) -> str:
        """The message for a controller's refusal of HELLO (section 6)."""
        why: dict[int, str] = {
            NackReason.WRONG_PERIOD: (f'it runs at sample period {d.detail:g} s, ' if d.version == 2 else
                                      'it runs at another sample period; ') + f'the test at {self.Ts:g} s',
            NackReason.NOT_AT_REST: 'the actuator is not at rest at its initial position',
            NackReason.BUSY: 'it is still moving or has a session in use',
            NackReason.AUTH: f'no common authentication: the keys differ, or one side has no key (version '
                             f'{self.version} offered)'}
        text = why.get(int(d.reason))
        return (f'controller {self.where} refused the session: {nack_reason(d.reason)}'
                + (f' ({text})' if text else '') + f'; status 0x{d.flags:04x}')

    def _welcome(self, d: Datagram) -> None:
        """Check WELCOME's declarations and open the session (a WELCOME to another HELLO never gets here: it is
        refused as a replay on decoding)."""
        Ts, d0 = float(d.values[0]), float(d.values[1])
        if self.version == 2:
            if d.timing != FeedbackTiming.BEFORE_COMMAND:
                raise SafetyError(f'controller {self.where} declares feedback timing {d.timing}; this bridge needs '
                                  f'{int(FeedbackTiming.BEFORE_COMMAND)} (sample k measured before command k acts; '
                                  'docs/controller_protocol.md section 3)')
            self.controller_watchdog = float(d.values[2])
            if not 2 * self.heartbeat_period < self.controller_watchdog <= 60.0:
                raise SafetyError(f"controller {self.where} declares a watchdog of {self.controller_watchdog:g} s; it "
                                  f'must be above twice the heartbeat period ({self.heartbeat_period:g} s) and at most '
                                  '60 s (section 5.3)')
        if abs(Ts - self.Ts) > 1e-12:
            raise SafetyError(f'controller {self.where} runs at {Ts} s, not sample_period {self.Ts} s')
        want = self.o.initial_position
        if math.isfinite(want) and abs(d0 - want) > self.o.initial_tolerance:
            raise SafetyError(f"controller {self.where} rests at {d0:.6g} m; the case's initial displacement is "
                              f'{want:.6g} m (actuator_node.initial_position, tolerance {self.o.initial_tolerance:g} '
                              'm): set the controller\'s initial position, or the case\'s')
        if self.o.key is not None:
            self.o.key.start_session(self._handshake, d.peer_nonce)
            self.replay.reset()
        self._initial, self._next_sample, self._active = d0, 0, True
        self.stats.version = self.version
        self._last_heard = time.monotonic()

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
            SafetyError: On the controller's silence for ``heartbeat_timeout``, its abort, or sustained refusals.
        """
        with self._lock:
            if not self._active:
                return
            self._beat_if_idle()
            try:
                while (d := self._receive(0.0)) is not None:
                    self._route(d)
                self._check_alive()
            except SafetyError:
                self._active = False
                raise
        self.check_timing()  # a fit outside the lock: the 1 kHz loop never waits for it

    def _route(self, d: Datagram) -> None:
        """A datagram that came between exchanges (a mode with an asynchronous exchange acts on it)."""

    @staticmethod
    def _chunks(block: Setpoints, cap: int) -> list[tuple[int, int, np.ndarray]]:
        """``(first sample, count, commands)`` of the datagrams carrying ``block`` (one if held)."""
        return pr.split(block.sample_index, block.count, block.command, block.held, cap)


def is_loopback(host: str) -> bool:
    """Whether ``host`` is this machine's loopback (where version 1 needs no flag)."""
    return host == 'localhost' or host.startswith('127.')


def nack_reason(code: int) -> str:
    """A NACK's reason code in words."""
    try:
        return NackReason(code).name.lower().replace('_', ' ')
    except ValueError:
        return f'reason {code}'
