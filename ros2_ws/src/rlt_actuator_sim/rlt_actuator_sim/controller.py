"""The emulated controller's protocol logic, without sockets or clocks: the other side of the UDP bridge.

:class:`ControllerCore` runs the simulated actuator and damper (:class:`~rlt_actuator_sim.simulated.SimulatedHardware`)
behind the protocol of :mod:`rlt_actuator_sim.protocol`, so a test through bridge and emulator gives the simulated
backend's result to rounding. Two ways to load, as a real controller offers them:

* **streaming**: each COMMAND datagram is played on arrival (its samples are the next ones of the test);
* **trajectory upload**: numbered UPLOAD blocks build a trajectory; once acknowledged complete, START plays
  it, unpaced (``clock='accelerated'``: the sample index is the only clock) or on the emulator's own 1 kHz
  clock (``'realtime'``, through the same look-ahead :class:`~rlt_actuator_sim.playback.Player` as the
  actuator node, so a trajectory started while another plays is queued behind it).

Safety on the controller side: commands beyond the stroke are refused (the session aborts), and when the
bridge goes silent for ``heartbeat_timeout`` (a crashed or stalled host, a cut cable) the controller
returns to the initial state on its own along the quadratic abort ramp and stops at rest (ABORTED); a
new HELLO starts again from rest. Every method takes ``now`` (monotonic s); :func:`rlt_actuator_sim.emulator.serve`
runs it on a socket.
"""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np

from rlt_actuator_sim import protocol as pr
from rlt_actuator_sim.controller_store import MAX_TRAJECTORIES, ControllerStats, Defect, FeedbackHistory, Trajectory
from rlt_actuator_sim.hardware import check_stroke
from rlt_actuator_sim.playback import Player
from rlt_actuator_sim.protocol import Datagram, Flag, MessageType, NackReason
from rlt_actuator_sim.simulated import SimulatedHardware
from rlt_common.errors import ConfigError, ProtocolError, SafetyError
from rlt_common.safety import SETTLE_TIME, ReturnToRest, command_before_last
from rlt_common.stream import Measurements, Phase, Setpoints


class ControllerCore:
    """Protocol logic of the emulated controller.

    Args:
        hardware: The model it runs (activated on HELLO).
        clock: ``'accelerated'`` (trajectories and abort ramps play at once) or ``'realtime'`` (on
            :meth:`tick`, one sample per call).
        heartbeat_timeout: Silence of the bridge after which the controller aborts on its own (s).
        heartbeat_period: Period of the controller's own heartbeats while a session is open (s).
        abort_velocity: Speed bound of the return to the initial state on an abort (m/s).
        abort_acceleration: Acceleration bound of that return (m/s^2).
        settle_time: Hold at the initial state after that return, so the actuator is at rest (s).
        max_datagram: Largest feedback datagram sent (bytes).
        history: Samples of feedback kept for resending.
        buffer_samples: Real time: samples the trajectory queue may hold (the actuator node's
            ``buffer_depth`` is the same in seconds).
        starvation_ticks: Real time: ticks the queue may stay empty while playing before aborting (the
            actuator node's ``starvation_limit`` in seconds).
        defect: A deliberate violation of the protocol (:class:`~rlt_actuator_sim.controller_store.Defect`), to
            show that the conformance kit and the bridge's checks catch it; ``NONE`` for a conforming controller.
    """

    def __init__(self, hardware: SimulatedHardware, clock: str = 'accelerated', heartbeat_timeout: float = 1.0,
                 heartbeat_period: float = 0.1, abort_velocity: float = 0.05, abort_acceleration: float = 10.0,
                 settle_time: float = SETTLE_TIME, max_datagram: int = pr.DEFAULT_MAX_DATAGRAM,
                 history: int = 1 << 20, buffer_samples: int = 1 << 22, starvation_ticks: int = 1000,
                 defect: Defect = Defect.NONE) -> None:
        if clock not in ('accelerated', 'realtime'):
            raise ConfigError('controller_emulator', 'clock', f'{clock!r} is not accelerated or realtime')
        self.hw = hardware
        self.clock = clock
        self.heartbeat_timeout = heartbeat_timeout
        self.heartbeat_period = heartbeat_period
        Ts = hardware.actuator.sample_period
        self.rest = ReturnToRest(hardware.initial_position, abort_velocity, abort_acceleration, Ts, settle_time)
        self.max_datagram = max_datagram
        self.fb_cap = pr.feedback_capacity(max_datagram)  # version 2 (tagged) sessions: ControllerLink sets it
        self.buffer_samples = buffer_samples
        self.starvation_ticks = starvation_ticks
        self.stats = ControllerStats()
        self._history = FeedbackHistory(history)
        self._seq = 0
        self.active = False
        self.aborted = False
        self.abort_reason = ''
        self.next_sample = 0
        self._last_command = hardware.initial_position
        self._prev_command = hardware.initial_position  # the command before the last (abort velocity)
        self._traj: dict[int, Trajectory] = {}
        self._player: Player | None = None
        self._last_heard = 0.0
        self._last_beat = 0.0
        self._ramp: np.ndarray | None = None
        self._ramp_pos = 0
        self.underrun = False
        self._player_end = 0  # stream index after the last sample queued on the clock
        self.refuse_sessions = False  # the emulator is stopping: no new session
        self.defect = defect

    # -- helpers ------------------------------------------------------------------------------------
    def _dg(self, t: MessageType, **kw) -> Datagram:
        self._seq += 1
        return Datagram(t, sequence=self._seq, **kw)

    @property
    def status(self) -> int:
        f = Flag.NONE
        if self.active:
            f |= Flag.ACTIVE
        if self._player is not None and not self._player.stopped and self._player.started:
            f |= Flag.PLAYING
        if self.underrun:
            f |= Flag.UNDERRUN
        if self._ramp is not None:
            f |= Flag.ABORTING
        if self.aborted and self._ramp is None:
            f |= Flag.ABORTED
        if self.abort_reason.startswith('limit'):
            f |= Flag.LIMIT
        return int(f)

    def _nack(self, reason: NackReason, detail: float = 0.0) -> list[Datagram]:
        self.stats.nacks += 1
        self.stats.nack_reasons[reason.name] = self.stats.nack_reasons.get(reason.name, 0) + 1
        return [self._dg(MessageType.NACK, sample_index=self.next_sample, reason=int(reason), flags=self.status,
                         detail=detail)]

    def _store(self, m: Measurements) -> None:
        if self.defect is Defect.FEEDBACK_AFTER_COMMAND and not m.setpoints.held:
            # deliberately wrong: sample k is what was measured once command k had acted (one sample late)
            d_end, v_end = (float(x) for x in self.hw.actuator.state)
            f_end = float(self.hw.damper.respond(np.array([d_end]), np.array([v_end]))[-1])
            m = replace(m, displacement=np.append(m.displacement[1:], d_end), velocity=np.append(m.velocity[1:], v_end),
                        force=np.append(m.force[1:], f_end))
        self._history.store(m)

    def _feedback(self, first: int, count: int) -> list[Datagram]:
        """FEEDBACK datagrams for the stored samples among ``first .. first + count - 1``."""
        return [self._dg(MessageType.FEEDBACK, sample_index=k, count=len(v), values=v,
                         flags=self.status | (int(Flag.UNDERRUN) if held else 0))
                for k, v, held in self._history.runs(first, count, self.fb_cap)]

    def _block_feedback(self, first: int, count: int, held: bool) -> list[Datagram]:
        """The feedback of a block of ``count`` samples from ``first``: its last sample only if held."""
        if not held:
            return self._feedback(first, count)
        out = self._feedback(first + count - 1, 1)
        if self.defect is Defect.HOLD_FIRST_SAMPLE:  # deliberately wrong: the held command's first sample, HOLD set
            for d in out:
                d.sample_index, d.flags = first, d.flags | int(Flag.HOLD)
        return out

    def _play_now(self, sp: Setpoints) -> list[Datagram]:
        """Play a block at once (streaming, or an accelerated trajectory) and return its feedback."""
        check_stroke(sp, self.hw.stroke_limit)
        m = self.hw.apply(sp)
        self._store(m)
        self.next_sample += sp.count
        self._prev_command = command_before_last(sp.command, sp.count, self._last_command)
        self._last_command = float(sp.command[-1])
        self.stats.samples_played += sp.count
        return self._block_feedback(sp.sample_index, sp.count, sp.held)

    # -- input --------------------------------------------------------------------------------------
    def handle(self, data: bytes, now: float) -> list[Datagram]:
        """Act on one received version 1 datagram; return the datagrams to send back (without the checks of
        :class:`~rlt_actuator_sim.controller_link.ControllerLink`, which serves a socket)."""
        try:
            d = pr.decode(data)
        except ProtocolError:
            self.stats.malformed += 1
            return []
        return self.dispatch(d, now)

    def dispatch(self, d: Datagram, now: float) -> list[Datagram]:
        """Act on one accepted datagram; return the datagrams to send back."""
        self._last_heard = now
        t = d.type
        if t is MessageType.HELLO:
            return self._hello(d, now)
        if t is MessageType.HEARTBEAT:
            return []
        if t is MessageType.BYE:
            ok = self.active and self._ramp is None and (self._player is None or self._player.stopped)
            if ok:  # the session ends, an aborted one too: IDLE, nothing of the abort left in the status
                self.active, self.aborted, self.abort_reason = False, False, ''
            return [self._dg(MessageType.BYE, sample_index=self.next_sample, flags=self.status)]
        if t is MessageType.ABORT:
            self.abort('the bridge asked for an abort', now)
            return [self._dg(MessageType.HEARTBEAT, sample_index=self.next_sample, flags=self.status)]
        if t is MessageType.RESEND:
            self.stats.resends += 1
            return self._feedback(d.sample_index, min(d.count, self._history.size))
        if self.aborted:
            return self._nack(NackReason.ABORTED)
        if not self.active:
            return self._nack(NackReason.NOT_ACTIVE)
        if t is MessageType.COMMAND:
            return self._command(d, now)
        if t is MessageType.UPLOAD:
            return self._upload(d)
        if t is MessageType.START:
            return self._start(d, now)
        return []  # a controller-to-bridge type sent to the controller: ignored

    def hello_refusal(self, d: Datagram) -> NackReason | None:
        """Why a HELLO would be refused (in the document's order: period, moving, at rest), or None."""
        if abs(float(d.values[0]) - self.hw.actuator.sample_period) > 1e-12:
            return NackReason.WRONG_PERIOD
        if self._ramp is not None or (self._player is not None and not self._player.stopped) or self.refuse_sessions:
            return NackReason.BUSY  # still moving (or stopping): a new session starts from rest only
        d0, v0 = (float(x) for x in self.hw.actuator.state)
        return NackReason.NOT_AT_REST if abs(d0 - self.hw.initial_position) > 1e-5 or abs(v0) > 1e-4 else None

    def _hello(self, d: Datagram, now: float) -> list[Datagram]:
        if (why := self.hello_refusal(d)) is not None:
            return self._nack(why, self.hw.actuator.sample_period if why is NackReason.WRONG_PERIOD else 0.0)
        self.hw.activate()  # sample 0, at rest at the initial position (checked above: no teleporting)
        self._history.clear()
        self._traj.clear()
        self._player = None
        self.active, self.aborted, self.abort_reason, self.underrun = True, False, '', False
        self.next_sample = 0
        self._last_command = self._prev_command = self.hw.initial_position
        self._last_heard = self._last_beat = now
        self.stats.sessions += 1
        return [self._dg(MessageType.WELCOME, flags=self.status,
                         values=np.array([self.hw.actuator.sample_period, self.hw.initial_position]))]

    def _as_setpoints(self, d: Datagram) -> Setpoints:
        return Setpoints(cycle=0, attempt=1, phase=Phase.LOAD, sample_index=d.sample_index, cycle_sample=0,
                         count=d.count, held=d.held, end_of_cycle=False, end_of_test=bool(d.flags & Flag.END),
                         command=d.values)

    def _command(self, d: Datagram, now: float) -> list[Datagram]:
        self.stats.commands += 1
        if self._player is not None and not self._player.stopped:
            return self._nack(NackReason.BUSY)
        end = d.sample_index + d.count
        if end <= self.next_sample:  # played already: the feedback was lost, or this is a duplicate
            self.stats.duplicates += 1
            return self._block_feedback(d.sample_index, d.count, d.held)
        if d.sample_index != self.next_sample:
            return self._nack(NackReason.GAP)  # skipped ahead (an earlier command lost or reordered)
        try:
            return self._play_now(self._as_setpoints(d))
        except SafetyError as exc:
            self.abort(f'limit: {exc}', now)
            return self._nack(NackReason.ABORTED)

    def _upload(self, d: Datagram) -> list[Datagram]:
        tr = self._traj.get(d.trajectory)
        if tr is None:
            started = [k for k, t in self._traj.items() if t.started]
            if len(started) > 64:  # forget old started ones (kept a while to answer a repeated START)
                for k in sorted(started)[:-32]:
                    del self._traj[k]
            if len(self._traj) >= MAX_TRAJECTORIES:
                return self._nack(NackReason.BUSY)  # the bridge uploads far ahead of what it starts
            tr = self._traj[d.trajectory] = Trajectory(d.blocks)
        if d.block in tr.parts or d.blocks != tr.blocks:
            self.stats.duplicates += d.block in tr.parts
            if not tr.missing:
                return [self._ack(d.trajectory, tr)]  # the first acknowledgement may have been lost
            return []
        tr.parts[d.block] = d
        if not tr.missing:
            return [self._ack(d.trajectory, tr)]
        return []

    def _ack(self, number: int, tr: Trajectory) -> Datagram:
        missing = tr.missing[:(self.max_datagram - pr.HEADER_SIZE - 12 - 32) // 4]  # what fits; the bridge asks on
        return self._dg(MessageType.UPLOAD_ACK, trajectory=number, block=len(tr.parts), count=len(missing),
                        flags=self.status, values=np.array(missing, dtype=np.int64))

    def _start(self, d: Datagram, now: float) -> list[Datagram]:
        tr = self._traj.get(d.trajectory)
        if tr is None:
            return self._nack(NackReason.UNKNOWN_TRAJECTORY)
        if tr.started:
            return [self._dg(MessageType.START, trajectory=d.trajectory, sample_index=d.sample_index,
                             flags=self.status)]
        if tr.missing:
            return [self._ack(d.trajectory, tr)]
        parts = [tr.parts[b] for b in range(tr.blocks)]
        first = parts[0].sample_index
        contiguous = all(b.sample_index == a.sample_index + a.count for a, b in zip(parts, parts[1:]))
        queued_end = self.next_sample if self._player is None else self._player_end
        if first != queued_end or not contiguous:
            return self._nack(NackReason.GAP)
        blocks = [self._as_setpoints(p) for p in parts]
        try:
            for sp in blocks:
                check_stroke(sp, self.hw.stroke_limit)
        except SafetyError as exc:
            self.abort(f'limit: {exc}', now)
            return self._nack(NackReason.ABORTED)
        tr.started = True
        self.stats.trajectories += 1
        out = [self._dg(MessageType.START, trajectory=d.trajectory, sample_index=first, flags=self.status)]
        if self.clock == 'accelerated':
            for sp in blocks:
                out += self._play_now(sp)
            return out
        if self._player is None or self._player.stopped:
            # the player's return, then the hold played here once it has stopped (also after a stop at rest)
            self._player = Player(self.hw, self.buffer_samples, self.starvation_ticks, self.rest.profile,
                                  first_sample=self.next_sample, held_command=self._last_command)
            self._player_end = self.next_sample
        try:
            for sp in blocks:
                self._player.push(sp)
                self._player_end += sp.count
        except SafetyError as exc:
            self.abort(f'limit: {exc}', now)
            return self._nack(NackReason.ABORTED)
        return out

    # -- clock and watchdog ---------------------------------------------------------------------------
    def tick(self, now: float) -> list[Datagram]:
        """Real time: one tick of the controller's 1 kHz clock (a trajectory sample, a ramp sample or
        nothing); returns the feedback of a block when its last sample has been played."""
        if self._ramp is not None:
            u = float(self._ramp[self._ramp_pos])
            self.hw.apply(Setpoints(cycle=0, attempt=1, phase=Phase.RESET, sample_index=self.next_sample,
                                    cycle_sample=0, count=1, held=False, end_of_cycle=False, end_of_test=False,
                                    command=np.array([u])))
            self.next_sample += 1
            self._ramp_pos += 1
            self._prev_command, self._last_command = self._last_command, u
            if self._ramp_pos == len(self._ramp):
                self._ramp = None
            return []
        p = self._player
        if p is None or p.stopped or not p.started:
            return []
        before = p.stats.underruns
        m = p.tick()
        self.underrun = p.stats.underruns > before
        self.stats.underruns += p.stats.underruns - before
        self._last_command = p.last_command
        if p.abort_reason:
            # starved: the player ramps to rest itself; stop following commands
            if not self.aborted:
                self.aborted, self.abort_reason = True, p.abort_reason
                self.stats.aborts += 1
            if p.stopped:  # back at the initial state: hold it until the actuator is at rest
                self.next_sample = self.hw.samples_played
                self._ramp, self._ramp_pos = self.rest.hold(), 0
                return []
        if m is None:
            return []
        self._store(m)
        sp = m.setpoints
        self.next_sample = sp.sample_index + sp.count
        self.stats.samples_played += sp.count
        return self._block_feedback(sp.sample_index, sp.count, sp.held)

    @property
    def moving(self) -> bool:
        """A trajectory or an abort ramp is being played on the clock."""
        return self._ramp is not None or (self._player is not None and not self._player.stopped
                                          and self._player.started)

    def watchdog(self, now: float) -> list[Datagram]:
        """Heartbeats out, and an abort when the bridge has been silent for ``heartbeat_timeout``."""
        out: list[Datagram] = []
        if not self.active:
            return out
        if not self.aborted and now - self._last_heard > self.heartbeat_timeout:
            self.abort(f'no datagram from the bridge for {now - self._last_heard:.3f} s (heartbeat_timeout '
                       f'{self.heartbeat_timeout} s)', now)
        elif self.aborted and not self.moving and now - self._last_heard > 2 * self.heartbeat_timeout:
            self.active = False  # back at rest and the bridge gone: the aborted session ends, heartbeats stop
            return out
        if now - self._last_beat >= self.heartbeat_period and self.defect is not Defect.NO_HEARTBEAT:
            self._last_beat = now
            out.append(self._dg(MessageType.HEARTBEAT, sample_index=self.next_sample, flags=self.status))
        return out

    def abort(self, reason: str, now: float) -> None:
        """Drop what is queued and return to the initial state along the quadratic ramp, then rest."""
        if self.aborted or not self.active:
            return
        self.aborted, self.abort_reason = True, reason
        self.stats.aborts += 1
        print(f'controller_emulator: abort: {reason}', file=sys.stderr, flush=True)
        if self._player is not None and not self._player.stopped:
            self._player.abort(reason)  # ramps from its last command; played by tick()
            return
        d0 = self.hw.initial_position
        ramp = self.rest(self._last_command, self._prev_command)
        if self.clock == 'accelerated':
            sp = Setpoints(cycle=0, attempt=1, phase=Phase.RESET, sample_index=self.next_sample, cycle_sample=0,
                           count=len(ramp), held=False, end_of_cycle=False, end_of_test=False, command=ramp)
            self._store(self.hw.apply(sp))
            self.next_sample += len(ramp)
            self._last_command = d0
        else:
            self._ramp, self._ramp_pos = ramp, 0
