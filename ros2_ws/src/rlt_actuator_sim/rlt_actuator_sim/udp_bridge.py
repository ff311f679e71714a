"""The UDP bridge backend of the hardware interface: setpoints to an external real-time controller.

``hardware: udp`` makes the actuator node send its setpoints to a controller that speaks the protocol of
:mod:`rlt_actuator_sim.protocol` (``docs/controller_protocol.md``), and return the controller's measured
displacement, velocity and force. Two ways to load (``bridge_mode``):

* ``stream``: commands are sent as they are to be played (COMMAND datagrams; the controller plays each on
  arrival). In real time the actuator node's own 1 kHz player sends one setpoint per tick and waits for its
  feedback (:meth:`UdpHardware.play`).
* ``upload``: each block is a trajectory: its numbered UPLOAD blocks are sent, acknowledged complete
  (missing ones are sent again), then started; the controller plays it on its own clock and returns
  the feedback (missing feedback is asked for again with RESEND). Accelerated: one block at a time
  (:meth:`UdpHardware.apply`). Real time: the actuator node forwards each block as it arrives
  (:meth:`UdpHardware.submit`, started once ``start_depth`` is uploaded) and collects the feedback
  (:meth:`UdpHardware.poll`); the controller's queue is then the look-ahead buffer.

Every exchange is keyed by the sample index, so a lost, duplicated or reordered datagram in either
direction is recovered by resending: the controller plays each sample once, answers a repeat with the
stored feedback, and names the sample it expects when a command skips ahead. Feedback is checked
sample by sample (duplicates and samples outside the block are counted and ignored; reordering and gaps
in the controller's sequence numbers are counted).

Safety: a block is refused before it leaves (non-finite, beyond the stroke); the controller's silence for
``heartbeat_timeout``, an answer that never comes after ``max_retries`` resends, or a controller that
reports an abort raises :class:`~rlt_common.errors.SafetyError`. The bridge sends a heartbeat every
``heartbeat_period`` when it has nothing else to send (:meth:`UdpHardware.service`), and the controller
returns to rest on its own when the bridge goes silent.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numpy as np

from rlt_actuator_sim import protocol as pr
from rlt_actuator_sim.channel import Channel, Faults
from rlt_actuator_sim.hardware import HardwareInterface, admit, check_stroke
from rlt_actuator_sim.protocol import Datagram, Flag, MessageType, NackReason
from rlt_common.errors import ProtocolError, SafetyError
from rlt_common.stream import Measurements, Phase, Setpoints


@dataclass
class BridgeStats:
    """Link counters of one bridge (both directions).

    Attributes:
        sent: Datagrams sent. received: datagrams received (well-formed). malformed: refused on decode.
        resent: Commands, upload blocks or feedback requests sent again. duplicates: feedback samples
        received twice. stale: feedback for samples outside the block awaited. reordered / seq_gaps: from
        the controller's sequence numbers. nacks: refusals received. timeouts: waits that ran out.
        trajectories: uploads started. round_trip_max_s: longest wait for one block's feedback.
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


class UdpHardware(HardwareInterface):
    """Hardware interface over UDP to an external controller (or ``rlt emulator``).

    Args:
        host, port: The controller's address.
        mode: ``'stream'`` or ``'upload'``.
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

    def __init__(self, host: str, port: int, mode: str, sample_period: float, stroke_limit: float,
                 timeout: float = 0.02, max_retries: int = 50, heartbeat_period: float = 0.1,
                 heartbeat_timeout: float = 1.0, max_datagram: int = pr.DEFAULT_MAX_DATAGRAM,
                 faults: Faults | None = None, bind_host: str = '0.0.0.0') -> None:
        if mode not in ('stream', 'upload'):
            raise ProtocolError(f'bridge_mode {mode!r} is not stream or upload')
        self.mode = mode
        self.Ts = sample_period
        self.stroke_limit = stroke_limit
        self.timeout = timeout
        self.max_retries = max_retries
        self.heartbeat_period = heartbeat_period
        self.heartbeat_timeout = heartbeat_timeout
        self.cmd_cap = pr.command_capacity(max_datagram, upload=False)
        self.up_cap = pr.command_capacity(max_datagram, upload=True)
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
        self._trajectory = 0
        self._pending: list[_Pending] = []  # real-time upload: trajectories not yet measured in full
        self._go = False                    # real-time upload: trajectories start as they are submitted
        self._uploaded = 0
        self._measured = 0

    # -- link ---------------------------------------------------------------------------------------
    def _send(self, d: Datagram) -> None:
        self._seq += 1
        d.sequence = self._seq
        self.ch.send(pr.encode(d))
        self.stats.sent += 1
        self._last_sent = time.monotonic()

    def _receive(self, timeout: float) -> Datagram | None:
        """One well-formed datagram from the controller, or None after ``timeout`` s."""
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
                raise SafetyError(f'controller {self._where} reports an abort (status 0x{d.flags:04x}); it returns '
                                  'the specimen to the initial state itself')
            return d

    @property
    def _where(self) -> str:
        return f'{self.address[0]}:{self.address[1]}'

    def _lost(self, what: str) -> SafetyError:
        return SafetyError(f'controller {self._where} did not answer {what} after {self.max_retries} resends '
                           f'({self.timeout * 1e3:.0f} ms each)')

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
                            raise SafetyError(f'controller {self._where} runs at {Ts} s, not sample_period {self.Ts} s')
                        self._initial, self._next_sample, self._active = d0, 0, True
                        self._last_heard = time.monotonic()
                        return
                    if d.type is MessageType.NACK:
                        raise SafetyError(f'controller {self._where} refused the session '
                                          f'({_reason(d.reason)}; status 0x{d.flags:04x})')
            raise SafetyError(f'no controller answers at {self._where} (HELLO sent {self.max_retries + 1} times); '
                              'start it first (rlt emulator, or the lab controller)')

    def deactivate(self) -> None:
        """End the session: BYE when the test ended at rest, ABORT (the controller ramps to rest) if not."""
        with self._lock:
            if not self._active:
                self.ch.close()
                return
            self._active = False
            kind = MessageType.BYE
            for _ in range(5):
                self._send(Datagram(kind, sample_index=self._next_sample))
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
            now = time.monotonic()
            if now - self._last_sent >= self.heartbeat_period:
                self._send(Datagram(MessageType.HEARTBEAT, sample_index=self._next_sample))
            while self._receive(0.0) is not None:
                pass
            try:
                self._check_alive()
            except SafetyError:
                self._active = False
                raise

    def _check_alive(self) -> None:
        """Raise SafetyError when the controller has been silent for longer than ``heartbeat_timeout``."""
        silent = time.monotonic() - self._last_heard
        if silent > self.heartbeat_timeout:
            raise SafetyError(f'controller {self._where} silent for {silent:.3f} s (heartbeat_timeout '
                              f'{self.heartbeat_timeout} s)')

    # -- commands -----------------------------------------------------------------------------------
    def check(self, block: Setpoints) -> None:
        check_stroke(block, self.stroke_limit)

    def apply(self, block: Setpoints) -> Measurements:
        with self._lock:
            admit(block, self._active, self._next_sample, self.stroke_limit)
            t0 = time.monotonic()
            m = self._upload(block) if self.mode == 'upload' else self._stream(block)
            self.stats.round_trip_max_s = max(self.stats.round_trip_max_s, time.monotonic() - t0)
            self._next_sample += block.count
            return m

    def play(self, command: float) -> tuple[float, float, float]:
        """Real time, ``stream`` mode: send one setpoint and return the feedback of its sample."""
        with self._lock:
            if not self._active:
                raise SafetyError('actuator is not active')
            k = self._next_sample
            sp = Setpoints(cycle=0, attempt=1, phase=Phase.LOAD, sample_index=k, cycle_sample=0, count=1,
                           command=np.array([command]))
            m = self._stream(sp)
            self._next_sample = k + 1
            return float(m.displacement[0]), float(m.velocity[0]), float(m.force[0])

    def _chunks(self, block: Setpoints, cap: int) -> list[tuple[int, int, np.ndarray]]:
        """``(first sample, count, commands)`` of the datagrams carrying ``block`` (one if held)."""
        cmd = np.asarray(block.command, dtype=float)
        if block.held:
            return [(block.sample_index, block.count, cmd[:1])]
        return [(block.sample_index + j, min(cap, block.count - j), cmd[j:j + cap]) for j in range(0, block.count, cap)]

    def _wait(self) -> Datagram | None:
        """One datagram within ``timeout``, keeping the controller's watchdog fed meanwhile."""
        if time.monotonic() - self._last_sent >= self.heartbeat_period:
            self._send(Datagram(MessageType.HEARTBEAT, sample_index=self._next_sample))
        d = self._receive(self.timeout)
        if d is None:
            self.stats.timeouts += 1
        return d

    def _stream(self, block: Setpoints) -> Measurements:
        chunks = self._chunks(block, self.cmd_cap)
        fb = _Awaited(block)
        flags = int(Flag.HOLD) if block.held else 0
        resent_from = (-1, 0.0)  # the last resend: from which sample, when

        def send(from_sample: int) -> None:
            for s0, c, v in chunks:
                if s0 + c > from_sample:
                    self._send(Datagram(MessageType.COMMAND, sample_index=s0, count=c, flags=flags, values=v))

        send(block.sample_index)
        retries = 0
        while not fb.complete:
            d = self._wait()
            if d is None:
                retries += 1
                if retries > self.max_retries:
                    raise self._lost(f'the commands of samples {block.sample_index}..'
                                     f'{block.sample_index + block.count - 1}')
                # What is not answered yet, again: played samples are answered from the controller's store,
                # the next one is played, later ones are played or refused naming the sample expected.
                start = block.sample_index if block.held else fb.first + int(np.argmin(fb.have))
                self.stats.resent += 1
                send(start)
                resent_from = (start, time.monotonic())
                continue
            if d.type is MessageType.FEEDBACK:
                if fb.take(d, self.stats):
                    retries = 0
            elif d.type is MessageType.NACK:
                self.stats.nacks += 1
                if d.reason != NackReason.GAP:
                    raise SafetyError(f'controller {self._where} refused sample {block.sample_index}: '
                                      f'{_reason(d.reason)}')
                e = d.sample_index
                # Every command sent past a lost one is refused: resend from the sample expected once, not
                # once per refusal (that would multiply the traffic).
                fresh = e != resent_from[0] or time.monotonic() - resent_from[1] > self.timeout
                if block.sample_index <= e < block.sample_index + block.count and fresh:
                    self.stats.resent += 1
                    send(e)
                    resent_from = (e, time.monotonic())
        return fb.measurements()

    def _upload(self, block: Setpoints) -> Measurements:
        self._trajectory += 1
        tid = self._trajectory
        chunks = self._chunks(block, self.up_cap)
        nb = len(chunks)
        base = int(Flag.HOLD) if block.held else 0

        def send_block(b: int) -> None:
            s0, c, v = chunks[b]
            f = base | (int(Flag.END) if block.end_of_test and b == nb - 1 else 0)
            self._send(Datagram(MessageType.UPLOAD, sample_index=s0, count=c, flags=f, values=v, trajectory=tid,
                                block=b, blocks=nb))

        for b in range(nb):
            send_block(b)
        # Acknowledged complete, then started: START also asks for the missing blocks when the complete
        # acknowledgement did not come.
        complete = started = False
        retries = 0
        fb = _Awaited(block)
        while not started:
            d = self._wait()
            if d is None:
                retries += 1
                if retries > self.max_retries:
                    raise self._lost(f'the upload of trajectory {tid} (samples {block.sample_index}..)')
                self._send(Datagram(MessageType.START, sample_index=block.sample_index, trajectory=tid))
                continue
            if d.type is MessageType.UPLOAD_ACK and d.trajectory == tid:
                if d.count == 0:
                    if not complete:
                        complete = True
                        self._send(Datagram(MessageType.START, sample_index=block.sample_index, trajectory=tid))
                else:
                    for b in d.values:
                        self.stats.resent += 1
                        send_block(int(b))
                    self._send(Datagram(MessageType.START, sample_index=block.sample_index, trajectory=tid))
            elif d.type is MessageType.START and d.trajectory == tid:
                started = True
            elif d.type is MessageType.FEEDBACK:
                fb.take(d, self.stats)  # START's echo may be overtaken by feedback
            elif d.type is MessageType.NACK and d.reason == NackReason.UNKNOWN_TRAJECTORY:
                self.stats.nacks += 1  # START overtook every block, or they were all lost: all again
                for b in range(nb):
                    self.stats.resent += 1
                    send_block(b)
                self._send(Datagram(MessageType.START, sample_index=block.sample_index, trajectory=tid))
            elif d.type is MessageType.NACK:
                self.stats.nacks += 1
                raise SafetyError(f'controller {self._where} refused trajectory {tid} at sample {block.sample_index}: '
                                  f'{_reason(d.reason)} (it expects sample {d.sample_index})')
        self.stats.trajectories += 1
        # Played on the controller's clock, the feedback comes as it is measured: silence while the controller
        # says it is playing is not loss (its watchdog and ours still run on the heartbeats).
        retries = 0
        while not fb.complete:
            d = self._wait()
            if d is None:
                if self.controller_status & Flag.PLAYING:
                    continue
                retries += 1
                if retries > self.max_retries:
                    raise self._lost(f'the feedback of trajectory {tid}')
                for s0, c in fb.missing():
                    self.stats.resent += 1
                    self._send(Datagram(MessageType.RESEND, sample_index=s0, count=c))
                continue
            if d.type is MessageType.FEEDBACK:
                if fb.take(d, self.stats):
                    retries = 0
            elif d.type is MessageType.NACK:
                self.stats.nacks += 1
        self._check_alive()
        return fb.measurements()


    # -- real time on the controller's clock (upload mode, asynchronous) ------------------------------
    @property
    def plays_on_own_clock(self) -> bool:
        """Upload mode: in a real-time test the controller's clock plays, from its own look-ahead queue."""
        return self.mode == 'upload'

    def submit(self, block: Setpoints) -> None:
        """Upload ``block`` as the next trajectory, without waiting; started at once once :meth:`start` was
        called (before that, held back so the controller begins with a margin queued).

        Raises:
            SafetyError: If the block is refused (stream gap, not finite, beyond the stroke).
        """
        with self._lock:
            admit(block, self._active, self._next_sample, self.stroke_limit)
            self._trajectory += 1
            pend = _Pending(self._trajectory, self._chunks(block, self.up_cap), _Awaited(block))
            self._pending.append(pend)
            self._next_sample += block.count
            self._uploaded += block.count
            for b in range(len(pend.chunks)):
                self._send_block(pend, b)
            if self._go:
                self._send_start(pend)

    @property
    def uploaded_ahead(self) -> int:
        """Samples uploaded whose feedback has not come back yet (the controller's look-ahead, at most)."""
        return self._uploaded - self._measured

    def start(self) -> None:
        """Start the trajectories held back so far, in order; later ones start as they are submitted."""
        with self._lock:
            self._go = True
            for pend in self._pending:
                if not pend.started:
                    self._send_start(pend)

    def poll(self) -> list[Measurements]:
        """Take what the controller sent (without waiting), recover what was lost, and return the
        measurements of the blocks now complete, in stream order.

        Raises:
            SafetyError: If the controller reports an abort or is silent for ``heartbeat_timeout``.
        """
        with self._lock:
            now = time.monotonic()
            if now - self._last_sent >= self.heartbeat_period:
                self._send(Datagram(MessageType.HEARTBEAT, sample_index=self._next_sample))
            while (d := self._receive(0.0)) is not None:
                self._route(d)
            now = time.monotonic()
            first_unstarted = True
            for pend in self._pending:
                if not pend.started and not first_unstarted:
                    break  # later trajectories start after this one (the controller queues them in order)
                if now - pend.last_action < self.timeout:
                    first_unstarted = first_unstarted and pend.started
                    continue
                if self._go and not pend.started:
                    self._send_start(pend)  # also asks which blocks are missing
                    first_unstarted = False
                elif pend.started and not (self.controller_status & Flag.PLAYING) and not pend.fb.complete:
                    for s0, c in pend.fb.missing():
                        self.stats.resent += 1
                        self._send(Datagram(MessageType.RESEND, sample_index=s0, count=c))
                    pend.last_action = now
            self._check_alive()
            out: list[Measurements] = []
            while self._pending and self._pending[0].fb.complete:
                fb = self._pending.pop(0).fb
                out.append(fb.measurements())
                self._measured += fb.block.count
            return out

    def _send_block(self, pend: _Pending, b: int) -> None:
        s0, c, v = pend.chunks[b]
        blk = pend.fb.block
        f = (int(Flag.HOLD) if blk.held else 0) | (int(Flag.END) if blk.end_of_test and b == len(pend.chunks) - 1
                                                   else 0)
        self._send(Datagram(MessageType.UPLOAD, sample_index=s0, count=c, flags=f, values=v, trajectory=pend.tid,
                            block=b, blocks=len(pend.chunks)))

    def _send_start(self, pend: _Pending) -> None:
        self._send(Datagram(MessageType.START, sample_index=pend.fb.block.sample_index, trajectory=pend.tid))
        pend.last_action = time.monotonic()

    def _route(self, d: Datagram) -> None:
        """One datagram of the asynchronous exchange."""
        if d.type is MessageType.FEEDBACK:
            for queued in self._pending:  # in stream order: stop past the datagram's last sample
                if queued.fb.first > d.sample_index + d.count - 1:
                    break
                if queued.fb.overlaps(d):
                    queued.fb.take(d, self.stats)
            return
        pend = next((p for p in self._pending if p.tid == d.trajectory), None)
        if d.type is MessageType.START and pend is not None:
            if not pend.started:
                pend.started = True
                self.stats.trajectories += 1
                nxt = next((p for p in self._pending if not p.started), None)
                if nxt is not None and self._go and nxt.tid > pend.tid and nxt.refused:
                    self._send_start(nxt)  # it was refused while this one was not queued yet
        elif d.type is MessageType.UPLOAD_ACK and pend is not None:
            for b in d.values:
                self.stats.resent += 1
                self._send_block(pend, int(b))
            if self._go and not pend.started and self._is_next(pend):
                self._send_start(pend)
        elif d.type is MessageType.NACK:
            self.stats.nacks += 1
            if d.reason == NackReason.GAP:  # a START overtook an earlier one: it is retried after that one
                for p in self._pending:
                    if not p.started and p.fb.block.sample_index > d.sample_index:
                        p.refused = True
                    elif not p.started and p.fb.block.sample_index == d.sample_index and self._go:
                        self._send_start(p)
            elif d.reason == NackReason.UNKNOWN_TRAJECTORY:  # every block of it lost: all again
                for p in self._pending:
                    if not p.started:
                        for b in range(len(p.chunks)):
                            self.stats.resent += 1
                            self._send_block(p, b)
                        break
            else:
                raise SafetyError(f'controller {self._where} refused a trajectory: {_reason(d.reason)}')

    def _is_next(self, pend: _Pending) -> bool:
        """Every trajectory before ``pend`` has started (the controller queues them in order)."""
        for p in self._pending:
            if p is pend:
                return True
            if not p.started:
                return False
        return True


class _Awaited:
    """The feedback awaited for one block (its last sample only if held): what has come so far.

    Attributes:
        first: Stream index of the first sample awaited.
        vals: Shape ``(n, 3)``: d, v, f per sample awaited (NaN until it comes).
        have: Shape ``(n,)``: which have come.
        held: Feedback datagrams for it that report a controller hold before its samples (an underrun).
    """

    def __init__(self, block: Setpoints) -> None:
        self.block = block
        self.first, n = ((block.sample_index + block.count - 1, 1) if block.held else (block.sample_index, block.count))
        self.vals = np.full((n, 3), np.nan)
        self.have = np.zeros(n, dtype=bool)
        self.held = 0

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
        return len(j_new)

    def missing(self) -> list[tuple[int, int]]:
        """``(first sample, count)`` of each run of samples still awaited."""
        return _runs(self.first, ~self.have)

    def measurements(self) -> Measurements:
        """The block's measurements, with the controller's holds before it reported as underruns (the restart
        core repeats a load disturbed this way)."""
        v = self.vals
        return Measurements(setpoints=self.block, displacement=v[:, 0].copy(), velocity=v[:, 1].copy(),
                            force=v[:, 2].copy(), underruns=self.held)


@dataclass
class _Pending:
    """A trajectory uploaded and not yet measured in full."""

    tid: int
    chunks: list
    fb: _Awaited
    started: bool = False
    last_action: float = 0.0
    held: int = 0
    refused: bool = False  # its START came before the trajectory ahead of it was queued


def _runs(first: int, mask: np.ndarray) -> list[tuple[int, int]]:
    """``(first sample, count)`` of each run of True in ``mask`` (index 0 is sample ``first``)."""
    pos = np.flatnonzero(mask)
    if not len(pos):
        return []
    breaks = np.flatnonzero(np.diff(pos) != 1) + 1
    return [(first + int(r[0]), len(r)) for r in np.split(pos, breaks)]


def _reason(code: int) -> str:
    try:
        return NackReason(code).name.lower().replace('_', ' ')
    except ValueError:
        return f'reason {code}'
