"""``controller_test``: the conformance kit as a program (``rlt controller-test HOST:PORT``,
``ros2 run rlt_actuator_sim controller_test HOST:PORT``); the checks are :mod:`rlt_actuator_sim.conformance`.

Exit code 0 when every requirement passed, 1 when one failed or stayed undecided, 2 on a usage error (one line)
or when no controller answers at all.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from types import FrameType

from rlt_actuator_sim import protocol as pr
from rlt_actuator_sim.conformance import Check, Kit
from rlt_actuator_sim.conformance_client import KitClient
from rlt_actuator_sim.linkauth import LinkKey, read_key_file
from rlt_actuator_sim.protocol import Datagram, MessageType
from rlt_actuator_sim.udp_link import is_loopback
from rlt_common.errors import ConfigError, RltError


def _interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt  # SIGTERM stops the kit as Ctrl-C does


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT``.

    Raises:
        ConfigError: Naming the value, if it is not a host and a port in 1..65535.
    """
    host, _, port = text.rpartition(':')
    if not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ConfigError('controller-test', 'HOST:PORT', f'{text!r} is not a host and a port (1..65535)')
    return host, int(port)


def table(results: list[Check]) -> str:
    """One line per requirement: id, the document's section, the result, the requirement, what was seen."""
    lines = [f'{"id":<4} {"section":<8} {"result":<9} requirement']
    for r in results:
        lines.append(f'{r.rid:<4} {r.section:<8} {r.status:<9} {r.title}' + (f'\n{"":<23}{r.detail}' if r.detail
                                                                                else ''))
    return '\n'.join(lines)


def main(argv: list[str] | None = None, prog: str = 'controller_test') -> int:
    ap = argparse.ArgumentParser(prog=prog, description='Conformance kit of the RLT controller protocol '
                                 '(docs/controller_protocol.md): drives the controller at HOST:PORT through every '
                                 'documented exchange with a small motion and prints a pass/fail table. The '
                                 'controller must be at rest at its initial position, with no bridge connected.')
    ap.add_argument('address', metavar='HOST:PORT', help='the controller')
    ap.add_argument('--mode', choices=('stream', 'upload'), default='stream', help='the loading mode to check')
    ap.add_argument('--key-file', type=Path, default=None, help='the lab key (rlt keygen): protocol version 2')
    ap.add_argument('--allow-v1', action='store_true', help='version 1 (no key) to a controller not on loopback')
    ap.add_argument('--amplitude', type=float, default=5e-4, help='height of the motion and of the timing steps (m; '
                    'default 0.5 mm, at most 5 mm)')
    ap.add_argument('--steps', type=int, default=100, help='square-wave steps of the timing check (default 100)')
    ap.add_argument('--sample-period', type=float, default=1e-3, help='the sample period (s; default 0.001)')
    ap.add_argument('--max-datagram', type=int, default=pr.DEFAULT_MAX_DATAGRAM, help='largest datagram (bytes)')
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        host, port = parse_address(args.address)
        for name, ok in (('--amplitude', 1e-5 <= args.amplitude <= 5e-3), ('--steps', 4 <= args.steps <= 10000),
                         ('--sample-period', 1e-5 <= args.sample_period <= 1.0),
                         ('--max-datagram', 128 <= args.max_datagram <= 65507)):
            if not ok:
                raise ConfigError(prog, name, f'{getattr(args, name[2:].replace("-", "_"))!r} is out of range')
        key = read_key_file(args.key_file) if args.key_file is not None else None
        if key is None and not (is_loopback(host) or args.allow_v1):
            raise ConfigError(prog, '--key-file', f'needed for {host} (not loopback), or --allow-v1')
        client = KitClient(host, port, args.sample_period, LinkKey(key) if key else None)
    except RltError as exc:
        print(f'{prog}: error: {exc}', file=sys.stderr)
        return 2
    print(f'{prog}: {host}:{port}, {args.mode} mode, protocol version {client.version}, Ts {args.sample_period:g} s, '
          f'amplitude {args.amplitude * 1e3:g} mm', flush=True)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        results = Kit(client, args.mode, args.amplitude, args.steps, args.max_datagram, key).run()
    except KeyboardInterrupt:
        # stopped mid-motion: the controller is told to return to rest on its own, as a bridge that cannot go
        # on tells it (section 10.1)
        for _ in range(3):
            client.send(Datagram(MessageType.ABORT, sample_index=client.next_sample))
        print(f'{prog}: interrupted: the controller was told to return to rest on its own (ABORT); no result',
              file=sys.stderr, flush=True)
        return 130
    finally:
        client.close()
    print(table(results))
    passed = sum(r.status == 'pass' for r in results)
    print(f'{prog}: {passed} of {len(results)} requirements passed'
          + ''.join(f'; {r.rid} ({r.section}) {r.status}' for r in results if r.status != 'pass'), flush=True)
    if not results or any(r.rid == "R1" and r.status != "pass" for r in results):
        return 2
    return 0 if passed == len(results) else 1


if __name__ == '__main__':
    raise SystemExit(main())
