"""``rlt controller-test HOST:PORT``: the conformance kit of the controller protocol
(``docs/controller_protocol.md`` section 13).

It drives a controller through every documented exchange with a small, safe motion (smooth ramps of
``--amplitude`` (0.5 mm) from the initial position, a square wave of that height for the timing, holds) and
prints one line per requirement, naming the document's section: pass, FAIL, or undecided. The controller must
be at rest at its initial position, with nothing else connected; the kit ends with it there.
"""

from __future__ import annotations

import math
import time

import numpy as np

from rlt_actuator_sim import protocol as pr
from rlt_actuator_sim.channel import Faults
from rlt_actuator_sim.conformance_client import Check, KitClient, ramp, said
from rlt_actuator_sim.hardware import play_block
from rlt_actuator_sim.link_account import LinkOptions
from rlt_actuator_sim.linkauth import LinkKey
from rlt_actuator_sim.protocol import Datagram, Flag, MessageType, NackReason
from rlt_actuator_sim.timing_check import step_statistic, verdict
from rlt_actuator_sim.udp_bridge import open_bridge
from rlt_common.errors import RltError
from rlt_common.stream import Phase, Setpoints

__all__ = ['Check', 'Kit', 'ramp']


class Kit:
    """The checks, in the order they run (each needs the state the one before left).

    Args:
        client: The raw client, not yet in a session.
        mode: ``'stream'`` or ``'upload'``.
        amplitude: Height of the motion (m).
        steps: Square-wave steps of the timing check.
        max_datagram: The largest datagram either side may send (bytes).
        key: The lab key's bytes (version 2), or None.
    """

    def __init__(self, client: KitClient, mode: str, amplitude: float = 5e-4, steps: int = 100,
                 max_datagram: int = pr.DEFAULT_MAX_DATAGRAM, key: bytes | None = None) -> None:
        self.c = client
        self.mode = mode
        self.A = amplitude
        self.steps = steps
        self.max_datagram = max_datagram
        self.key = key
        self.v = client.version
        self.results: list[Check] = []
        self.d0 = math.nan
        self.hold = math.nan  # the position last commanded (m)
        self.cap = pr.feedback_capacity(max_datagram, self.v)
        self._tid = 0
        self._chunks: dict[int, list[tuple[int, int, np.ndarray, int]]] = {}

    def check(self, rid: str, section: str, title: str, ok: bool | None, detail: str = '') -> bool:
        self.results.append(Check(rid, section, title, 'undecided' if ok is None else 'pass' if ok else 'FAIL',
                                  detail))
        return bool(ok)

    # -- motion -----------------------------------------------------------------------------------------
    def move(self, values: np.ndarray, held: bool = False) -> tuple[np.ndarray, list[Datagram]]:
        """Play ``values`` from the next sample (one held value if ``held``: ``values`` is ``(count,)`` of it);
        return the feedback ``(count, 3)`` (NaN where none came) and its datagrams."""
        c, first, n = self.c, self.c.next_sample, len(values)
        flags = int(Flag.HOLD) if held else 0
        if self.mode == 'stream':
            cap = pr.command_capacity(self.max_datagram, False, self.v)
            for s0, cnt, v in pr.split(first, n, values, held, cap):
                c.send(Datagram(MessageType.COMMAND, sample_index=s0, count=cnt, flags=flags, values=v))
        else:
            self.upload(values, held, start=True, end=True)  # the clock stops after it (no starvation while idle)
        got = c.feedback(first + n - 1, 1, 2.0 + n * c.Ts) if held else c.feedback(first, n, 2.0 + n * c.Ts)
        c.next_sample = first + n
        self.hold = float(values[-1])
        return got

    def upload(self, values: np.ndarray, held: bool = False, start: bool = True, order: list[int] | None = None,
               end: bool = False) -> tuple[int, int]:
        """Upload ``values`` from the next sample as a new trajectory (blocks in ``order``); START it if asked.
        Returns ``(trajectory, blocks)``."""
        cap = pr.command_capacity(self.max_datagram, True, self.v)
        first, n = self.c.next_sample, len(values)
        chunks = pr.split(first, n, values, held, cap)
        self._tid += 1
        self._chunks[self._tid] = [(s0, cnt, v, (int(Flag.HOLD) if held else 0)
                                    | (int(Flag.END) if end and b == len(chunks) - 1 else 0))
                                   for b, (s0, cnt, v) in enumerate(chunks)]
        for b in (order or range(len(chunks))):
            self.send_block(self._tid, b)
        if start:
            self.c.send(Datagram(MessageType.START, sample_index=first, trajectory=self._tid))
        return self._tid, len(chunks)

    def block(self, tid: int, b: int) -> Datagram:
        """UPLOAD block ``b`` of trajectory ``tid`` (as :meth:`upload` cut it)."""
        s0, cnt, v, flags = self._chunks[tid][b]
        return Datagram(MessageType.UPLOAD, sample_index=s0, count=cnt, flags=flags, values=v, trajectory=tid, block=b,
                        blocks=len(self._chunks[tid]))

    def send_block(self, tid: int, b: int) -> None:
        self.c.send(self.block(tid, b))

    def welcomed(self, timeout: float) -> Datagram | None:
        """HELLO until WELCOME (a controller still returning to rest refuses BUSY meanwhile), or None."""
        deadline = time.monotonic() + timeout
        got: Datagram | None = None
        while time.monotonic() < deadline:
            got = self.c.hello(timeout=0.5)
            if got is not None and got.type is MessageType.WELCOME:
                return got
            self.c.poll(0.2)
        return got

    # -- the run ----------------------------------------------------------------------------------------
    def run(self) -> list[Check]:
        """Every check; a controller that opens no session fails the first and stops the kit."""
        c = self.c
        nack = c.hello(c.Ts * 2.0)
        if nack is not None and nack.type is MessageType.WELCOME:  # the controller runs at 2 Ts: close that session
            c.ask(Datagram(MessageType.BYE, sample_index=0), lambda d: d.type is MessageType.BYE)
        self.check('R2', '5.1', 'HELLO at another sample period is refused with NACK WRONG_PERIOD',
                   nack is not None and nack.type is MessageType.NACK and nack.reason == NackReason.WRONG_PERIOD
                   and (self.v == 1 or abs(nack.detail - c.Ts) < 1e-12),
                   said(nack) + (f', detail {nack.detail:g} s' if nack is not None and self.v == 2 else ''))
        w = c.hello()
        if not self._session(w):
            return self.results
        t0 = time.monotonic()
        c.poll(1.0)
        gaps = c.heartbeat_gaps(t0)
        hb = [g.d for g in c.log if g.when >= t0 and g.d is not None and g.d.type is MessageType.HEARTBEAT]
        self.check('R3', '5.2', 'HEARTBEAT from WELCOME on, gaps within 2 heartbeat periods, sample_index the '
                   'next sample, ACTIVE set', max(gaps) <= 2 * c.heartbeat_period + 0.05 and bool(hb)
                   and all(d.sample_index == 0 and d.flags & Flag.ACTIVE for d in hb),
                   f'{len(hb)} heartbeats in 1 s, longest gap {max(gaps):.3f} s')
        out, fb = self.move(ramp(self.d0, self.d0 + self.A, 300))
        ok = bool(np.all(np.isfinite(out))) and abs(out[-1, 0] - (self.d0 + self.A)) < 0.5 * self.A
        if self.mode == 'stream':
            self._stream(out, fb)
        else:
            self.check('U4', '9.3', 'a started trajectory is played and every sample answered', ok,
                       f'{int(np.isfinite(out[:, 0]).sum())} of 300 samples answered')
            self._upload_exchanges()
        self._not_at_rest()
        self._timing()
        self._malformed()
        if self.v == 2:
            self._authentication()
        self._operator_stop()
        self._abort_and_watchdog()
        self._faults()
        counts = [g.d.count for g in c.log if g.d is not None and g.d.type is MessageType.FEEDBACK]
        self.check('R4', '2.2', f'no datagram over {self.max_datagram} bytes, no FEEDBACK over {self.cap} samples',
                   max(g.size for g in c.log) <= self.max_datagram and max(counts, default=0) <= self.cap,
                   f'largest datagram {max(g.size for g in c.log)} bytes, largest FEEDBACK {max(counts, default=0)} '
                   'samples')
        return self.results

    def _session(self, w: Datagram | None) -> bool:
        ok = w is not None and w.type is MessageType.WELCOME and abs(float(w.values[0]) - self.c.Ts) < 1e-12
        detail = said(w)
        bad = [g.error.split(':')[0] for g in self.c.log if g.d is None]
        if bad:  # what came was not the protocol (another service, another key, another version)
            detail += f'; {len(bad)} datagrams refused ({", ".join(sorted(set(bad)))})'
        if w is not None and w.type is MessageType.NACK and w.reason == NackReason.BUSY:
            detail += ': the controller is in use by another bridge'
        if w is not None and w.type is MessageType.NACK and w.reason == NackReason.WRONG_PERIOD and self.v == 2:
            detail += f': it runs at {w.detail:g} s (--sample-period)'
        if ok and w is not None and self.v == 2:
            cap_ok = 1 <= w.capacity <= self.cap
            ok = ok and w.timing == pr.FeedbackTiming.BEFORE_COMMAND and cap_ok and 0.2 < float(w.values[2]) <= 60
            detail += f', timing {w.timing}, capacity {w.capacity}, watchdog {float(w.values[2]):g} s'
            self.cap = w.capacity if cap_ok else self.cap
        if ok and w is not None:
            self.d0 = self.hold = float(w.values[1])
            detail += f', initial position {self.d0:g} m'
        return self.check('R1', '5.1', 'HELLO at the sample period opens a session: WELCOME with its declarations',
                          ok, detail)

    def _stream(self, out: np.ndarray, fb: list[Datagram]) -> None:
        c = self.c
        n0 = c.next_sample
        self.check('R5', '8.1', 'each COMMAND is played once, in order, and answered with FEEDBACK of its samples',
                   bool(np.all(np.isfinite(out))) and c.controller_next(self.hold) == n0,
                   f'{int(np.isfinite(out[:, 0]).sum())} of 300 samples, in {len(fb)} FEEDBACK datagrams')
        last = ramp(self.d0, self.d0 + self.A, 300)[-60:]
        c.send(Datagram(MessageType.COMMAND, sample_index=n0 - 60, count=60, values=last))
        again, _ = c.feedback(n0 - 60, 60, 1.0)
        self.check('R6', '8.2', 'a COMMAND sent again (new sequence number) is answered from the store, bit for '
                   'bit, and not played again', np.array_equal(again, out[-60:]) and c.controller_next(self.hold) == n0)
        c.send(Datagram(MessageType.RESEND, sample_index=n0 - 300, count=100))
        again, _ = c.feedback(n0 - 300, 100, 1.0)
        self.check('R7', '8.3', 'RESEND is answered from the store, bit for bit', np.array_equal(again, out[:100]))
        for rid, s0, what in (('R8', n0 + 5, 'beyond the next sample'), ('R9', n0 - 2, 'overlapping played samples')):
            nk = c.ask(Datagram(MessageType.COMMAND, sample_index=s0, count=4, values=np.full(4, self.d0 + self.A)),
                       lambda d: d.type in (MessageType.NACK, MessageType.FEEDBACK) and d.sample_index >= n0)
            self.check(rid, '8.4', f'a COMMAND {what} is refused with NACK GAP naming the next sample; nothing is '
                       'played', nk is not None and nk.type is MessageType.NACK and nk.reason == NackReason.GAP
                       and nk.sample_index == n0 and c.controller_next(self.hold) == n0, said(nk))
        held, fb = self.move(np.full(400, self.d0 + self.A), held=True)
        f0 = fb[0] if fb else None
        played = c.controller_next(self.hold) == n0 + 400
        self.check('R10', '7.3', 'a HOLD of 400 samples (over 181) is played and answered with one FEEDBACK of its '
                   'last sample, count 1, HOLD clear', len(fb) == 1 and f0 is not None and f0.count == 1
                   and f0.sample_index == n0 + 399 and not f0.flags & Flag.HOLD and played, said(f0))

    def _upload_exchanges(self) -> None:
        c, n0 = self.c, self.c.next_sample
        vals = np.full(400, self.d0 + self.A)
        tid, blocks = self.upload(vals, start=False, order=[2, 0, 1], end=True)
        ack = c.expect(0.5, lambda d: d.type is MessageType.UPLOAD_ACK and d.trajectory == tid) or c.ask(
            self.block(tid, 0), lambda d: d.type is MessageType.UPLOAD_ACK and d.trajectory == tid)
        self.check('U1', '9.1', 'blocks in any order: UPLOAD_ACK once the trajectory is complete (no block missing, '
                   'blocks held = blocks)', ack is not None and ack.count == 0 and ack.block == blocks, said(ack))
        nk = c.ask(Datagram(MessageType.START, sample_index=n0, trajectory=tid + 100),
                   lambda d: d.type is MessageType.NACK)
        self.check('U3', '9.2', 'START of an unknown trajectory is refused with NACK UNKNOWN_TRAJECTORY',
                   nk is not None and nk.reason == NackReason.UNKNOWN_TRAJECTORY, said(nk))
        start = Datagram(MessageType.START, sample_index=n0, trajectory=tid)
        echo = c.ask(start, lambda d: d.type is MessageType.START)
        out, _ = c.feedback(n0, 400, 2.0 + 400 * c.Ts)
        c.next_sample = n0 + 400
        echo2 = c.ask(start, lambda d: d.type is MessageType.START)
        self.check('U5', '7.7', 'START is echoed (trajectory, its first sample, count 0); a repeated START is '
                   'echoed again and not played twice', echo is not None and echo.trajectory == tid
                   and echo.sample_index == n0 and echo.count == 0 and echo2 is not None
                   and bool(np.all(np.isfinite(out))) and c.controller_next(self.hold, 1.0) == n0 + 400, said(echo))
        n1, cap = c.next_sample, pr.command_capacity(self.max_datagram, True, self.v)
        tid, _ = self.upload(np.full(3 * cap, self.d0 + self.A), start=False, order=[0, 2], end=True)
        ack = c.ask(Datagram(MessageType.START, sample_index=n1, trajectory=tid),
                    lambda d: d.type is MessageType.UPLOAD_ACK and d.trajectory == tid)
        self.check('U2', '9.2', 'START of an incomplete trajectory is answered with UPLOAD_ACK listing the missing '
                   'blocks', ack is not None and list(ack.values) == [1], said(ack))
        self.send_block(tid, 1)
        c.ask(Datagram(MessageType.START, sample_index=n1, trajectory=tid), lambda d: d.type is MessageType.START)
        out, _ = c.feedback(n1, 3 * cap, 2.0 + 3 * cap * c.Ts)
        c.next_sample = n1 + 3 * cap
        self.check('U7', '9.5', 'a trajectory whose last block carries END is played like any other',
                   bool(np.all(np.isfinite(out))), f'{int(np.isfinite(out[:, 0]).sum())} of {3 * cap} samples')
        held, fb = self.move(np.full(500, self.d0 + self.A), held=True)
        self.check('U6', '9.4', 'a HOLD trajectory block is answered with the FEEDBACK of its last sample only',
                   len(fb) == 1 and fb[0].sample_index == c.next_sample - 1 and fb[0].count == 1, said(fb[0] if fb
                                                                                                          else None))

    def _not_at_rest(self) -> None:
        c = self.c
        w = self.c.welcome
        nack = c.hello(timeout=0.5)
        c.welcome = w
        out, _ = self.move(np.full(10, self.d0 + self.A), held=False)
        self.check('R11', '5.1', 'HELLO while the actuator is displaced is refused (NACK NOT_AT_REST or BUSY), and '
                   'the open session goes on', nack is not None and nack.type is MessageType.NACK
                   and nack.reason in (NackReason.NOT_AT_REST, NackReason.BUSY) and bool(np.all(np.isfinite(out))),
                   said(nack))

    def _timing(self) -> None:
        hi, lo = self.d0 + self.A, self.d0
        u = np.concatenate([np.full(100, hi if i % 2 == 0 else lo) for i in range(1, self.steps + 1)]
                           + [np.full(100, lo)])
        out, _ = self.move(u)
        rho, z = step_statistic(u, out[:, 0]) if np.all(np.isfinite(out)) else (math.nan, math.nan)
        v = verdict(rho, z)
        self.check('R12', '3.2', 'feedback sample k is measured before command k acts (no response at a step\'s own '
                   'sample)', None if v == 'undecided' else v == 'ok',
                   f'{self.steps} steps of {self.A * 1e3:g} mm: step share {rho:.3f}, z {z:.1f} ({v})')

    def _quiet(self, datagrams: list[bytes]) -> tuple[bool, int]:
        """Send ``datagrams``; whether the controller then answered none within 0.3 s, and its next sample."""
        c = self.c
        n = c.next_sample
        for data in datagrams:
            c.send_raw(data)
        got = c.poll(0.3)
        answered = [g for g in got if g.d is not None and g.d.type in (MessageType.FEEDBACK, MessageType.NACK)]
        return not answered and c.controller_next(self.hold) == n, n

    def _malformed(self) -> None:
        c, n = self.c, self.c.next_sample
        good = c.encode(Datagram(MessageType.COMMAND, sample_index=n, count=1, values=np.array([self.d0])))
        nan = bytearray(good)
        nan[pr.HEADER_SIZE:pr.HEADER_SIZE + 8] = np.array([np.nan]).tobytes()
        if self.v == 2 and c.key is not None:
            nan = bytearray(nan[:-32] + c.key.tag(bytes(nan[:-32]), False))  # authentic, and not finite
        bad = [b'garbage', good[:-3], b'XXXX' + good[4:], bytes(nan), good[:4] + bytes([7]) + good[5:]]
        quiet, _ = self._quiet(bad)
        self.check('R13', '2.3', 'malformed datagrams (garbage, truncated, other magic or version, a non-finite '
                   'command) are dropped: no answer, nothing played', quiet)

    def _authentication(self) -> None:
        c, n = self.c, self.c.next_sample
        forged = bytearray(c.encode(Datagram(MessageType.COMMAND, sample_index=n, count=1, values=np.array([self.d0]))))
        forged[-1] ^= 0x01
        quiet, _ = self._quiet([bytes(forged)])
        self.check('R14', '4.3', 'a datagram with a wrong tag is dropped: not answered, not played', quiet)
        replay = c.encode(Datagram(MessageType.RESEND, sample_index=max(0, n - 10), count=10))
        c.send_raw(replay)
        c.feedback(max(0, n - 10), 10, 0.5)
        quiet, _ = self._quiet([replay])
        self.check('R15', '4.4', 'a replayed datagram (the same bytes again) is dropped: not answered', quiet)
        v1 = pr.encode(Datagram(MessageType.RESEND, sequence=c.seq + 1, sample_index=max(0, n - 10), count=10))
        quiet, _ = self._quiet([v1])
        self.check('R16', '2.3', 'an unauthenticated version 1 datagram in a version 2 session is dropped', quiet)

    def _operator_stop(self) -> None:
        c = self.c
        self.move(ramp(self.d0 + self.A, self.d0, 300))  # the return to rest, as COMMANDs (upload: a trajectory)
        self.move(np.full(300, self.d0), held=True)
        bye = c.ask(Datagram(MessageType.BYE, sample_index=c.next_sample), lambda d: d.type is MessageType.BYE)
        nk = c.ask(Datagram(MessageType.COMMAND, sample_index=c.next_sample, count=1, values=np.array([self.d0])),
                   lambda d: d.type is MessageType.NACK)
        self.check('R17', '10.2', 'the operator stop (the return to rest, then BYE): BYE echoed with ACTIVE clear, '
                   'commands then refused with NACK NOT_ACTIVE', bye is not None and not bye.flags & Flag.ACTIVE
                   and nk is not None and nk.reason == NackReason.NOT_ACTIVE, f'{said(bye)}; then {said(nk)}')

    def _abort_and_watchdog(self) -> None:
        c = self.c
        for rid, section, title in (('R18', '10.1', 'ABORT: ABORTING/ABORTED reported, commands refused with NACK '
                                     'ABORTED, back at rest (a new HELLO is welcomed) within 10 s'),
                                    ('R19', '5.3', "the bridge's silence: the controller aborts on its own within "
                                     'its watchdog (+0.5 s) and returns to rest')):
            w = self.welcomed(10.0)
            if w is None or w.type is not MessageType.WELCOME:
                self.check(rid, section, title, False, f'no session: {said(w)}')
                continue
            watchdog = float(w.values[2]) if self.v == 2 else 1.0
            self.move(ramp(self.d0, self.d0 + self.A, 300))
            t0 = time.monotonic()
            if rid == 'R18':
                c.send(Datagram(MessageType.ABORT, sample_index=c.next_sample))
                st = c.status_within(1.0, Flag.ABORTING | Flag.ABORTED)
                nk = c.probe(self.hold)
                ok = (st is not None or nk is not None and bool(nk.flags & (Flag.ABORTING | Flag.ABORTED))) and (
                    nk is not None and nk.type is MessageType.NACK and nk.reason == NackReason.ABORTED)
            else:
                c.silent = True
                st = c.status_within(watchdog + 0.5, Flag.ABORTING | Flag.ABORTED)
                c.silent = False
                if st is None:  # a controller that does not report unasked: its answer says
                    st = c.probe(self.hold)
                    st = st if st is not None and st.flags & (Flag.ABORTING | Flag.ABORTED) else None
                ok = st is not None
            again = self.welcomed(10.0)
            ok = ok and again is not None and again.type is MessageType.WELCOME
            self.check(rid, section, title, ok, f'abort seen after {time.monotonic() - t0:.2f} s; then {said(again)}')
            if again is not None and again.type is MessageType.WELCOME:
                c.ask(Datagram(MessageType.BYE, sample_index=0), lambda d: d.type is MessageType.BYE)

    def _faults(self) -> None:
        """The bridge's own client, with 10 % of its datagrams lost, duplicated and reordered."""
        host, port = self.c.address
        options = LinkOptions(key=LinkKey(self.key) if self.key else None, allow_v1=True, timing_check=False)
        ok, detail = False, ''
        try:
            br = open_bridge(host, port, self.mode, self.c.Ts, 0.25, timeout=0.02, max_retries=100,
                             max_datagram=self.max_datagram, faults=Faults(0.1, 0.1, 0.1, seed=3), options=options)
            try:
                br.activate()
                d0 = br.initial_position
                u = np.concatenate([ramp(d0, d0 + self.A, 500), ramp(d0 + self.A, d0, 500), np.full(200, d0)])
                got = 0
                for j in range(0, len(u), 100):
                    sp = Setpoints(cycle=1, attempt=1, phase=Phase.LOAD, sample_index=j, cycle_sample=j, count=100,
                                   command=u[j:j + 100])
                    got += int(np.isfinite(play_block(br, sp).displacement).sum())
                # the faults bit (which datagrams they hit depends on the host's timing: heartbeats draw too)
                ch = br.ch
                ok = got == len(u) and ch.dropped + ch.duplicated + ch.reordered > 0
                detail = (f'{got} of {len(u)} samples, {br.stats.resent} resends, {br.stats.nacks} NACKs; injected: '
                          f'{ch.dropped} lost, {ch.duplicated} duplicated, {ch.reordered} reordered')
            finally:
                br.deactivate()
        except RltError as exc:
            detail = str(exc)
        self.check('R20', '8.5', "loss, duplication and reordering (10 % each, the bridge's own client) are "
                   'recovered: every sample answered', ok, detail)
