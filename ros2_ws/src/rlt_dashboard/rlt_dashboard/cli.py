"""``rlt dashboard``: the live dashboard of a running test, or the same views of a recorded one.

    rlt dashboard [--domain N] [--bind 127.0.0.1] [--port 8765] [--token T] [--key-file K] [--session S]
    rlt dashboard BAG [--bind ...] [--port ...]

Live, it joins the ROS domain ``--domain`` (default ``ROS_DOMAIN_ID``, else the one run on this host, with its
session and run key) as ``dashboard_node``. The controls always need the token (``--token``, the
``RLT_DASHBOARD_TOKEN`` variable, else one drawn and printed with the URL), on loopback as on any other address;
the views never do. On loopback a request must name a loopback host.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

from rlt_common.errors import ConfigError, RltError


def _parser(prog: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=prog, description='The live dashboard of a test in the browser, or of a bag.')
    ap.add_argument('bag', nargs='?', type=Path, help='a bag of a recorded test (default: the live test)')
    ap.add_argument('--domain', type=int, default=None, help='ROS domain of the test (default: ROS_DOMAIN_ID, '
                    "else the run on this host)")
    ap.add_argument('--bind', default='127.0.0.1', help='address to serve on (default 127.0.0.1: this host only)')
    ap.add_argument('--port', type=int, default=8765, help='TCP port (default 8765; 0: a free one)')
    ap.add_argument('--token', default=os.environ.get('RLT_DASHBOARD_TOKEN', ''),
                    help="the controls' token (default: RLT_DASHBOARD_TOKEN, else a new one, printed)")
    ap.add_argument('--key-file', default='', help="the run's key: only authentic messages are shown")
    ap.add_argument('--session', default='0', help='the run to show (its session id; default: the newest)')
    ap.add_argument('--plan-file', default='', help="the run's lab-time plan (rlt run --dashboard writes one)")
    ap.add_argument('--url-file', default='', help='write the URL here once serving')
    return ap


def _live_run(domain: int | None) -> tuple[int, int, str]:
    """``(domain, session, key file)`` of the test to show: the one given, or the one run on this host."""
    if domain is None and os.environ.get('ROS_DOMAIN_ID', '').strip().isdigit():
        domain = int(os.environ['ROS_DOMAIN_ID'])
    if domain is not None:
        if not 0 <= domain <= 232:
            raise ConfigError('--domain', str(domain), 'not a ROS domain (0..232)')
        return domain, 0, ''
    from rlt_bringup.isolation import live_runs
    runs = live_runs()
    if len(runs) != 1:
        what = 'no rlt run is running' if not runs else f'{len(runs)} runs are running'
        raise ConfigError('--domain', '', f'{what} on this host: name the test\'s domain')
    r = runs[0]
    session = int(str(r.get('session', '0')), 0)
    out, label = Path(str(r.get('out', ''))), str(r.get('runs', ''))
    key = out / 'params' / f'{label}.key'
    return int(r['domain']), session, str(key) if label and key.is_file() else ''


def _token(args: argparse.Namespace) -> str:
    from rlt_dashboard.web import checked_token
    return checked_token(str(args.token), '--token', '')


def _serve_bag(args: argparse.Namespace, token: str) -> int:
    import asyncio

    from rlt_common.stopping import StopSignals
    from rlt_dashboard.bag_view import BagFeed
    from rlt_dashboard.dashboard_node import LockedSource, announce, web_dir
    from rlt_dashboard.state import DashboardState
    from rlt_dashboard.web import is_local, make_app, serve
    signals = StopSignals(prog='rlt dashboard').install()
    lock = threading.Lock()
    state = DashboardState()
    feed = BagFeed(args.bag, state, lock)
    t0 = time.monotonic()
    feed.read_first()
    print(f'rlt dashboard: {args.bag}: {state.last_step()} steps read in {time.monotonic() - t0:.1f} s; the '
          'streams are read on', file=sys.stderr, flush=True)
    feed.start()
    app = make_app(LockedSource(state, lock, now=lambda: feed.end_t), web_dir(), token, None,
                   local=is_local(args.bind))
    asyncio.run(serve(app, args.bind, args.port, lambda port: announce(args.bind, port, token, args.url_file),
                      lambda: signals.requested or signals.exit_now))
    return 0


def _serve_live(args: argparse.Namespace, token: str) -> int:
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from rlt_bringup.dds import dds_environment
    from rlt_common.stopping import StopSignals
    from rlt_dashboard.dashboard_node import DashboardNode, serve_node
    from rlt_dashboard.state import DashboardState
    domain, session, key = _live_run(args.domain)
    try:
        given = int(str(args.session), 0)
    except ValueError:
        raise ConfigError('--session', str(args.session), 'not a session id') from None
    os.environ.update(dds_environment('supervisor'))  # as rlt's own participant: read before it is created
    signals = StopSignals(prog='rlt dashboard').install()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    overrides = [Parameter('bind', value=args.bind), Parameter('port', value=args.port),
                 Parameter('session', value=given or session), Parameter('key_file', value=args.key_file or key),
                 Parameter('plan_file', value=args.plan_file), Parameter('url_file', value=args.url_file)]
    node: Any = None
    try:
        node = DashboardNode(DashboardState(), threading.Lock(), context=ctx, parameter_overrides=overrides)
        print(f'rlt dashboard: ROS domain {domain}' + (f', session {given or session:#x}' if given or session else
                                                      ', the newest run'), file=sys.stderr, flush=True)
        serve_node(node, token, lambda: signals.requested or signals.exit_now)
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def main(argv: list[str] | None = None, prog: str = 'rlt dashboard') -> int:
    from rlt_dashboard.dashboard_node import idle_priority
    args = _parser(prog).parse_args(argv)
    idle_priority()  # before any thread: the viewer never takes a core from a test on this host
    try:
        if not 0 <= args.port <= 65535:
            raise ConfigError('--port', str(args.port), 'not a TCP port (0..65535)')
        token = _token(args)
        return _serve_bag(args, token) if args.bag is not None else _serve_live(args, token)
    except RltError as exc:
        print(f'{prog}: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
