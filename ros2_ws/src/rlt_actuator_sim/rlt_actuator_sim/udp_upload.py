"""The bridge's ``upload`` mode: each block is a trajectory the controller plays on its own clock.

The exchange, written once for accelerated and real-time tests:

1. :meth:`UdpUploadHardware.write` sends the block's numbered UPLOAD datagrams, and START once the bridge has been
   started (:meth:`UdpUploadHardware.start`; until then trajectories are held back, so a real-time controller begins
   with a margin queued). The controller queues trajectories in order.
2. :meth:`UdpUploadHardware.read` takes what came (waiting up to its ``timeout`` for the first datagram) and
   recovers what was lost: an UPLOAD_ACK listing missing blocks gets them again; a START that is not echoed within
   ``timeout`` is sent again (it also asks for the missing blocks); a NACK ``unknown trajectory`` (every block
   lost, or START overtook them) gets all blocks again; a NACK ``gap`` (a START overtook an earlier one) is retried
   after that one starts; feedback still missing once the controller stopped playing is asked for with RESEND.
   Silence while the controller reports PLAYING is not loss (the heartbeats still run both ways).
3. A trajectory with no progress after ``max_retries`` resends, or a controller silent for ``heartbeat_timeout``,
   raises :class:`~rlt_common.errors.SafetyError`.

Accelerated, the actuator node's block driver writes one block and reads until it is measured
(:func:`~rlt_actuator_sim.hardware.play_block`); in real time its forwarding driver writes blocks as they arrive,
starts once ``start_depth`` is uploaded and reads without waiting every tick: the controller's queue is then the
look-ahead buffer.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from rlt_actuator_sim import protocol as pr
from rlt_actuator_sim.awaited import Awaited
from rlt_actuator_sim.channel import Faults
from rlt_actuator_sim.hardware import QueuedHardware, admit
from rlt_actuator_sim.link_account import LinkOptions
from rlt_actuator_sim.protocol import Datagram, Flag, MessageType, NackReason
from rlt_actuator_sim.udp_link import UdpLink, nack_reason
from rlt_common.errors import SafetyError
from rlt_common.stream import Measurements, Setpoints


@dataclass
class _Pending:
    """A trajectory uploaded and not yet measured in full.

    Attributes:
        tid: Its trajectory number. chunks: ``(first sample, count, commands)`` per UPLOAD block.
        fb: The feedback awaited. started: its START was echoed, or its feedback came (the echo was lost).
        last_action: when it was last sent or asked for (monotonic s). tries: resends since the last progress.
        refused: its START came before the trajectory ahead of it was queued (NACK gap): it is retried once that
        one starts.
    """

    tid: int
    chunks: list[tuple[int, int, np.ndarray]]
    fb: Awaited
    started: bool = False
    last_action: float = 0.0
    tries: int = 0
    refused: bool = False


class UdpUploadHardware(UdpLink, QueuedHardware):
    """The hardware interface over UDP, blocks played on the controller's clock (arguments: :class:`UdpLink`)."""

    def __init__(self, host: str, port: int, sample_period: float, stroke_limit: float, timeout: float = 0.02,
                 max_retries: int = 50, heartbeat_period: float = 0.1, heartbeat_timeout: float = 1.0,
                 max_datagram: int = pr.DEFAULT_MAX_DATAGRAM, faults: Faults | None = None,
                 bind_host: str = '0.0.0.0', options: LinkOptions | None = None) -> None:
        super().__init__(host, port, sample_period, stroke_limit, timeout, max_retries, heartbeat_period,
                         heartbeat_timeout, max_datagram, faults, bind_host, options)
        self.up_cap = pr.command_capacity(max_datagram, upload=True, version=self.version)
        self._trajectory = 0
        self._pending: list[_Pending] = []  # trajectories not yet measured in full, in stream order
        self._go = False                    # trajectories start as they are written

    def write(self, block: Setpoints) -> None:
        """Upload ``block`` as the next trajectory without waiting; START follows at once once started."""
        with self._lock:
            admit(block, self._active, self._next_sample, self.stroke_limit)
            self._trajectory += 1
            pend = _Pending(self._trajectory, self._chunks(block, self.up_cap), Awaited(block))
            self._pending.append(pend)
            self._next_sample += block.count
            for b in range(len(pend.chunks)):
                self._send_block(pend, b)
            if self._go:
                self._send_start(pend)

    def start(self) -> None:
        with self._lock:
            if self._go:
                return
            self._go = True
            for pend in self._pending:
                if not pend.started:
                    self._send_start(pend)

    @property
    def uploaded_ahead(self) -> int:
        """Samples written whose feedback has not come back in full (the controller's look-ahead, at most)."""
        return sum(p.fb.block.count for p in self._pending)

    def read(self, timeout: float = 0.0) -> list[Measurements]:
        with self._lock:
            self._beat_if_idle()
            d = self._receive(timeout)
            if d is None and timeout > 0:
                self.stats.timeouts += 1
            while d is not None:
                self._route(d)
                d = self._receive(0.0)
            self._recover(time.monotonic())
            self._check_alive()
            out: list[Measurements] = []
            while self._pending and self._pending[0].fb.complete:
                out.append(self._pending.pop(0).fb.measurements())
                self._observe(out[-1])
            return out

    # -- the exchange -------------------------------------------------------------------------------
    def _recover(self, now: float) -> None:
        """Send again what was not answered within ``timeout``: the START of the first trajectory not started
        (later ones start after it: the controller queues them in order), the missing feedback of started ones
        once the controller stopped playing."""
        first_unstarted = True
        for pend in self._pending:
            if not pend.started and not first_unstarted:
                break
            if now - pend.last_action < self.timeout:
                first_unstarted = first_unstarted and pend.started
                continue
            if self._go and not pend.started:
                self._retry(pend, 'the upload')
                self.stats.resent += 1
                self._send_start(pend)  # also asks which blocks are missing
                first_unstarted = False
            elif pend.started and not (self.controller_status & Flag.PLAYING) and not pend.fb.complete:
                self._retry(pend, 'the feedback')
                for s0, c in pend.fb.missing():
                    self.stats.resent += 1
                    self._send(Datagram(MessageType.RESEND, sample_index=s0, count=c))
                pend.last_action = now

    def _retry(self, pend: _Pending, what: str) -> None:
        pend.tries += 1
        if pend.tries > self.max_retries:
            raise self._lost(f'{what} of trajectory {pend.tid} (samples {pend.fb.block.sample_index}..)')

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
        """One datagram of the exchange."""
        if d.type is MessageType.FEEDBACK:
            for queued in self._pending:  # in stream order: stop past the datagram's last sample
                if queued.fb.first > d.sample_index + d.count - 1:
                    break
                if queued.fb.overlaps(d) and queued.fb.take(d, self.stats):
                    queued.tries = 0
                    if not queued.started:  # its START's answer was lost: the controller plays it all the same
                        self._mark_started(queued)
            return
        pend = next((p for p in self._pending if p.tid == d.trajectory), None)
        if d.type is MessageType.START and pend is not None:
            if not pend.started:
                self._mark_started(pend)
        elif d.type is MessageType.UPLOAD_ACK and pend is not None:
            for b in d.values:
                self.stats.resent += 1
                self._send_block(pend, int(b))
            if self._go and not pend.started and self._is_next(pend):
                self._send_start(pend)
        elif d.type is MessageType.NACK:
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
                raise SafetyError(f'controller {self.where} refused a trajectory: {nack_reason(d.reason)} '
                                  f'(it expects sample {d.sample_index})')

    def _mark_started(self, pend: _Pending) -> None:
        """``pend`` started (its START echoed, or its feedback came first): the next trajectory's START, refused
        while this one was not queued yet, goes again at once, not a ``timeout`` later (a chain of refused
        trajectories, each retried a timeout after the one before, could outlast the lead)."""
        pend.started = True
        pend.tries = 0
        self.stats.trajectories += 1
        nxt = next((p for p in self._pending if not p.started), None)
        if nxt is not None and self._go and nxt.tid > pend.tid and nxt.refused:
            self._send_start(nxt)

    def _is_next(self, pend: _Pending) -> bool:
        """Every trajectory before ``pend`` has started (the controller queues them in order)."""
        for p in self._pending:
            if p is pend:
                return True
            if not p.started:
                return False
        return True
