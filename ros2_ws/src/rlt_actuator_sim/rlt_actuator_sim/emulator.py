"""A controller emulator: the other side of the UDP bridge, as a program.

It stands in for a lab's real-time controller (Speedgoat, dSPACE, PXI, an MTS/Instron controller) so a
whole test can run through the bridge on one machine: :func:`serve` runs the protocol logic
(:class:`~rlt_actuator_sim.controller.ControllerCore`) on a :class:`~rlt_actuator_sim.channel.Channel`, on the
emulator's own clock; ``main`` is the program (``rlt emulator``, ``ros2 run rlt_actuator_sim controller_emulator``).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import NoReturn

from rlt_actuator_sim import protocol as pr
from rlt_actuator_sim.backends import simulated_from_params
from rlt_actuator_sim.channel import Channel, Faults
from rlt_actuator_sim.controller import ControllerCore, ControllerStats
from rlt_actuator_sim.controller_link import ControllerLink, Hostile
from rlt_actuator_sim.controller_store import Defect
from rlt_actuator_sim.linkauth import LinkKey, read_key_file
from rlt_actuator_sim.params import ActuatorParams
from rlt_common.errors import ConfigError, RltError

__all__ = ['ControllerCore', 'ControllerStats', 'main', 'parse_options', 'serve']


def serve(core: ControllerCore, channel: Channel, stop: Callable[[], bool] = lambda: False,
          once: bool = False, link: ControllerLink | None = None, hostile: float = 0.0) -> None:
    """Run ``core`` on ``channel`` until ``stop()`` (or, with ``once``, until a session has ended).

    Real time: ticks at ``t0 + k Ts`` while a trajectory or ramp plays (late ticks run back to back);
    datagrams are handled between ticks. ``link`` checks and authenticates what comes (default: version 1
    from loopback only, no key); ``hostile`` is :class:`~rlt_actuator_sim.controller_link.Hostile`'s probability.
    """
    link = link or ControllerLink(core)
    bad = Hostile(hostile, link)

    def send(out: list[tuple[bytes, tuple[str, int]]]) -> None:
        for data, to in out:
            channel.peer = to
            channel.send(data)
            for extra in bad.extra(data):
                channel.send(extra)
        if link.peer is not None:
            channel.peer = link.peer

    Ts = core.hw.actuator.sample_period
    next_tick = time.monotonic()
    had_session = False
    while not stop():
        now = time.monotonic()
        if core.clock == 'realtime' and core.moving:
            wait = max(0.0, next_tick - now)
        else:
            wait = 0.02
            next_tick = now + Ts
        got = channel.receive(wait)
        now = time.monotonic()
        if got is not None:
            send(link.receive(got[0], got[1], now))
        if core.clock == 'realtime':
            while core.moving and now >= next_tick:
                send(link.outgoing(core.tick(now)))
                next_tick += Ts
                now = time.monotonic()
        send(link.outgoing(core.watchdog(now)))
        channel.release_held()
        had_session = had_session or core.active
        if once and had_session and not core.active and not core.moving:
            return


def _model_params(path: Path | None) -> ActuatorParams:
    values: dict[str, object] = {}
    if path is not None:
        import yaml
        try:
            doc = yaml.safe_load(path.read_text()) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise ConfigError(str(path), '', f'cannot read: {exc}') from None
        node = doc.get('actuator_node', doc) if isinstance(doc, dict) else {}
        values = dict((node or {}).get('ros__parameters', node) or {})
        values.pop('hardware', None)
    return ActuatorParams.validated(values, str(path or 'defaults'))


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are :class:`ConfigError` (one line naming the option), not an exit."""

    def error(self, message: str) -> NoReturn:
        raise ConfigError(self.prog, '', message)


def parse_options(argv: list[str], prog: str = 'controller_emulator') -> argparse.Namespace:
    """The emulator's options, checked (``rlt run`` checks ``--emulator-args`` with this before anything starts).

    Raises:
        ConfigError: One line naming the bad option or value (an unknown option, a probability outside
            [0, 1), a negative port...).
    """
    ap = _Parser(prog=prog, description='Emulated real-time actuator controller on UDP.')
    ap.add_argument('--bind', default='127.0.0.1', help='address to listen on (default 127.0.0.1)')
    ap.add_argument('--port', type=int, default=47000, help='UDP port (default 47000; 0 picks a free one)')
    ap.add_argument('--params-file', type=Path, default=None,
                    help="actuator_node parameters (YAML) for the model: the node's, or a run's params file")
    ap.add_argument('--clock', choices=('accelerated', 'realtime'), default=None,
                    help='play uploaded trajectories unpaced or on a 1 kHz clock (default: the params file clock)')
    ap.add_argument('--heartbeat-timeout', type=float, default=1.0, help='abort after this silence of the bridge (s)')
    ap.add_argument('--abort-velocity', type=float, default=None,
                    help='speed bound of the return to rest on an abort (m/s; default: the params file)')
    ap.add_argument('--abort-acceleration', type=float, default=None,
                    help='acceleration bound of that return (m/s^2; default: the params file)')
    ap.add_argument('--max-datagram', type=int, default=pr.DEFAULT_MAX_DATAGRAM, help='largest datagram sent (bytes)')
    ap.add_argument('--drop', type=float, default=0.0, help='fault injection: probability of dropping a datagram')
    ap.add_argument('--duplicate', type=float, default=0.0, help='fault injection: probability of duplicating one')
    ap.add_argument('--reorder', type=float, default=0.0, help='fault injection: probability of reordering one')
    ap.add_argument('--delay', type=float, default=0.0, help='fault injection: added latency (s)')
    ap.add_argument('--fault-seed', type=int, default=0, help='seed of the fault pattern')
    ap.add_argument('--hostile', type=float, default=0.0,
                    help='fault injection: probability per datagram of also sending a truncated, a non-finite '
                         '(feedback), a forged and a replayed copy (the bridge must refuse and count them; each hit '
                         'adds 2-4 bad datagrams, so 0.3 already passes the bridge\'s 50 %% refusal limit)')
    ap.add_argument('--key-file', type=Path, default=None,
                    help='the lab key (rlt keygen): speak protocol version 2, every datagram authenticated')
    ap.add_argument('--allow-v1', action='store_true',
                    help='accept unauthenticated version 1 from any address (default: from loopback only)')
    ap.add_argument('--defect', choices=[d.value for d in Defect], default='none',
                    help='break the protocol on purpose (to see the conformance kit and the bridge catch it)')
    ap.add_argument('--once', action='store_true', help='exit when the first session has ended')
    ap.add_argument('--port-file', type=Path, default=None, help='write the bound port here once listening')
    ap.add_argument('--stop-grace', type=float, default=10.0,
                    help='on SIGINT/SIGTERM, serve the open session this long at most for the bridge to end it '
                         'at rest (s); then return to rest on its own and exit')
    args = ap.parse_args(argv)
    checks = (('--port', 0 <= args.port <= 65535), ('--heartbeat-timeout', 0 < args.heartbeat_timeout <= 3600),
              ('--max-datagram', 64 <= args.max_datagram <= 65507), ('--stop-grace', 0 <= args.stop_grace <= 3600),
              ('--abort-velocity', args.abort_velocity is None or 0 < args.abort_velocity <= 10),
              ('--hostile', 0 <= args.hostile < 1),
              ('--abort-acceleration', args.abort_acceleration is None or 0 < args.abort_acceleration <= 1e4))
    for name, ok in checks:
        if not ok:
            raise ConfigError(prog, name, f'{getattr(args, name[2:].replace("-", "_"))!r} is out of range')
    try:
        args.faults = Faults(args.drop, args.duplicate, args.reorder, args.delay, args.fault_seed)
    except ConfigError as exc:
        raise ConfigError(prog, f'--{exc.key}', exc.problem) from None
    return args


def main(argv: list[str] | None = None, prog: str = 'controller_emulator') -> int:
    """``rlt emulator`` / ``ros2 run rlt_actuator_sim controller_emulator``.

    Stopping, as a controller does: the first SIGINT, SIGTERM or SIGHUP (or the death of the ``rlt`` that
    started it) refuses new sessions and keeps serving the open one until the bridge ends it at rest, or
    falls silent (then the emulator returns to rest on its own), or ``--stop-grace`` passes (then it aborts
    the session, returns to rest and exits); a third signal, or SIGUSR1, exits once any return to rest under
    way is played.
    """
    from rlt_common.stopping import StopSignals, watch_supervisor
    signals = StopSignals(prog=prog).install()
    watch_supervisor()
    try:
        args = parse_options(sys.argv[1:] if argv is None else argv, prog)
        p = _model_params(args.params_file)
        core = ControllerCore(simulated_from_params(p), args.clock or p.clock.value, args.heartbeat_timeout,
                              abort_velocity=args.abort_velocity or p.abort_velocity,
                              abort_acceleration=args.abort_acceleration or p.abort_acceleration,
                              max_datagram=args.max_datagram, defect=Defect(args.defect))
        key = LinkKey(read_key_file(args.key_file)) if args.key_file is not None else None
        link = ControllerLink(core, key, args.allow_v1, prog)
        ch = Channel((args.bind, args.port), faults=args.faults)
    except RltError as exc:
        print(f'{prog}: error: {exc}', file=sys.stderr)
        return 2
    except OSError as exc:
        print(f'{prog}: error: cannot listen on {args.bind}:{args.port} ({exc.strerror or exc})', file=sys.stderr)
        return 2
    host, port = ch.address
    if args.port_file is not None:
        args.port_file.write_text(f'{port}\n')
    print(f'{prog}: listening on {host}:{port} (protocol version {"2 with key " + str(args.key_file) if key else 1}, '
          f'clock {core.clock}, model wn {p.natural_frequency} rad/s, c {p.damper_coefficient}, alpha '
          f'{p.damper_exponent}{", DEFECT " + args.defect if core.defect is not Defect.NONE else ""})',
          file=sys.stderr, flush=True)
    stop_by: list[float] = []

    def stop() -> bool:
        if signals.exit_now:
            return True
        if not signals.requested:
            return False
        now = time.monotonic()
        if not stop_by:
            stop_by.append(now + args.stop_grace)
            core.refuse_sessions = True
            print(f'{prog}: {signals.first}: serving the open session until it ends at rest', file=sys.stderr,
                  flush=True)
        if core.moving:
            return False
        if not core.active or core.aborted:
            return True
        if now > stop_by[0]:
            core.abort(f'{prog} stopped by {signals.first}', now)  # return to rest on its own, then exit
        return False

    try:
        serve(core, ch, stop=stop, once=args.once, link=link, hostile=args.hostile)
    finally:
        # never leave the model moving: finish an abort ramp that is under way
        while core.moving and core.clock == 'realtime':
            core.tick(time.monotonic())
        ch.close()
        s = core.stats
        print(f'{prog}: {s.sessions} sessions, {s.samples_played} samples played, {s.trajectories} trajectories, '
              f'{s.duplicates} duplicates, {s.nacks} nacks{" " + str(s.nack_reasons) if s.nack_reasons else ""}, '
              f'{s.resends} resends, {s.malformed} malformed, refused {s.refused or "none"}, '
              f'{s.aborts} aborts' + (f' (last: {core.abort_reason})' if core.abort_reason else ''),
              file=sys.stderr, flush=True)
    return 1 if core.aborted else 0  # a signal is how an emulator is ended: 0 unless a session aborted


if __name__ == '__main__':
    raise SystemExit(main())
