"""The bridge's ``stream`` mode: commands go to the controller as they are to be played.

Each block is sent as COMMAND datagrams; the controller plays each on arrival and answers with FEEDBACK.
Accelerated, :meth:`UdpStreamHardware.write` sends a whole block and waits for its feedback; in real time the
actuator node's 1 kHz player sends one setpoint per tick and waits for its feedback
(:meth:`UdpStreamHardware.step`): the host's clock plays. Every exchange is keyed by the sample index, so a
lost, duplicated or reordered datagram is recovered by resending: the controller answers a repeat from its
store and names the sample it expects when a command skips ahead.
"""

from __future__ import annotations

import time

import numpy as np

from rlt_actuator_sim import protocol as pr
from rlt_actuator_sim.awaited import Awaited
from rlt_actuator_sim.channel import Faults
from rlt_actuator_sim.hardware import TickedHardware, admit
from rlt_actuator_sim.link_account import LinkOptions
from rlt_actuator_sim.protocol import Datagram, Flag, MessageType, NackReason
from rlt_actuator_sim.udp_link import UdpLink, nack_reason
from rlt_common.errors import SafetyError
from rlt_common.stream import Measurements, Phase, Setpoints


class UdpStreamHardware(UdpLink, TickedHardware):
    """The hardware interface over UDP, commands played by the controller on arrival (arguments: :class:`UdpLink`)."""

    def __init__(self, host: str, port: int, sample_period: float, stroke_limit: float, timeout: float = 0.02,
                 max_retries: int = 50, heartbeat_period: float = 0.1, heartbeat_timeout: float = 1.0,
                 max_datagram: int = pr.DEFAULT_MAX_DATAGRAM, faults: Faults | None = None,
                 bind_host: str = '0.0.0.0', options: LinkOptions | None = None) -> None:
        super().__init__(host, port, sample_period, stroke_limit, timeout, max_retries, heartbeat_period,
                         heartbeat_timeout, max_datagram, faults, bind_host, options)
        self.cmd_cap = pr.command_capacity(max_datagram, upload=False, version=self.version)
        self._measured: list[Measurements] = []

    def write(self, block: Setpoints) -> None:
        """Send ``block`` and wait for all of its feedback (resending what is not answered)."""
        with self._lock:
            admit(block, self._active, self._next_sample, self.stroke_limit)
            m = self._exchange(block)
            self._next_sample += block.count
            self._measured.append(m)
            self._observe(m)

    def read(self, timeout: float = 0.0) -> list[Measurements]:
        """The feedback of the blocks :meth:`write` sent (never waits: write waited for it)."""
        out, self._measured = self._measured, []
        return out

    def step(self, command: float) -> tuple[float, float, float]:
        """Real time: send one setpoint and return the feedback of its sample."""
        with self._lock:
            if not self._active:
                raise SafetyError('actuator is not active')
            k = self._next_sample
            sp = Setpoints(cycle=0, attempt=1, phase=Phase.LOAD, sample_index=k, cycle_sample=0, count=1,
                           command=np.array([command]))
            m = self._exchange(sp)
            self._next_sample = k + 1
            self._observe(m)
            return float(m.displacement[0]), float(m.velocity[0]), float(m.force[0])

    def _exchange(self, block: Setpoints) -> Measurements:
        """COMMAND datagrams out until every sample of ``block`` is answered."""
        chunks = self._chunks(block, self.cmd_cap)
        fb = Awaited(block)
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
                if d.reason != NackReason.GAP:
                    raise SafetyError(f'controller {self.where} refused sample {block.sample_index}: '
                                      f'{nack_reason(d.reason)}')
                e = d.sample_index
                # Every command sent past a lost one is refused: resend from the sample expected once, not
                # once per refusal (that would multiply the traffic).
                fresh = e != resent_from[0] or time.monotonic() - resent_from[1] > self.timeout
                if block.sample_index <= e < block.sample_index + block.count and fresh:
                    self.stats.resent += 1
                    send(e)
                    resent_from = (e, time.monotonic())
        return fb.measurements()
