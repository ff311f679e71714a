"""The dashboard's web side (aiohttp, no ROS): the page, its static files, the state as JSON, the live
WebSocket and the operator's controls.

Routes:
    ``GET /``: the page. ``GET /static/...``: its script, style and the vendored plotting library.
    ``GET /api/state``: the whole snapshot (JSON). ``GET /ws``: a WebSocket that sends the snapshot every
    ``update_period``, each plot's data only when it changed since that client's last message.
    ``POST /api/stop``: the operator stop (``rlt/stop``); it needs the token in the ``X-RLT-Token`` header.

Every view is read-only without the token; every control needs it (a custom header, so a page of another
site cannot send it: the browser asks first, and this server allows no other origin). A bad request gets an
HTTP error with a one-line JSON ``{"error": ...}``, never a traceback.
"""

from __future__ import annotations

import asyncio
import hmac
import ipaddress
import json
import logging
import math
import secrets
import time
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any, Protocol

from aiohttp import WSMsgType, web

from rlt_common.errors import RltError

LOG = logging.getLogger('rlt_dashboard')
TOKEN_HEADER = 'X-RLT-Token'
#: Pages served live at once; one more is refused (503): a flood of sockets cannot pile up snapshots.
MAX_CLIENTS = 32
_SECURITY_HEADERS = {
    'Content-Security-Policy': "default-src 'self'; img-src 'self' data:; style-src 'self' 'unsafe-inline'; "
                               "connect-src 'self'; frame-ancestors 'none'",
    'X-Content-Type-Options': 'nosniff', 'X-Frame-Options': 'DENY', 'Referrer-Policy': 'no-referrer',
}


class DashboardError(RltError):
    """The dashboard cannot serve (one line naming the address, file or option)."""


class Source(Protocol):
    """Where the snapshot comes from (thread-safe)."""

    def snapshot(self) -> dict[str, Any]: ...


#: The operator stop: ``(accepted, one-line answer)``.
StopControl = Callable[[str], Awaitable[tuple[bool, str]]]


def is_local(bind: str) -> bool:
    """Whether ``bind`` is a loopback address (or ``localhost``)."""
    if bind == 'localhost':
        return True
    try:
        return ipaddress.ip_address(bind).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    """A token for the controls: 128 random bits, URL-safe."""
    return secrets.token_urlsafe(16)


def checked_token(token: str, source: str, key: str) -> str:
    """``token`` if it can be one (8 characters or more, no spaces), else a :class:`ConfigError` naming ``source``
    and ``key``; empty: a new one."""
    from rlt_common.errors import ConfigError
    token = token.strip()
    if not token:
        return new_token()
    if len(token) < 8 or any(c.isspace() for c in token):
        raise ConfigError(source, key, 'at least 8 characters, no spaces')
    return token


def _finite(obj: Any) -> Any:
    """JSON has no NaN: NaN and infinities become ``null`` (the page shows a dash)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def dumps(obj: Any) -> str:
    """Strict JSON of a snapshot."""
    return json.dumps(_finite(obj), allow_nan=False, separators=(',', ':'))


def delta(snap: dict[str, Any], sent: dict[str, Any]) -> dict[str, Any]:
    """``snap`` with each plot whose version the client has already been sent reduced to its version; ``sent``
    is updated (one client's memory)."""
    out = dict(snap)
    series = {}
    for name, data in snap.get('series', {}).items():
        v = data.get('version')
        if name in sent and sent[name] == v:
            series[name] = {'version': v, 'same': True}
        else:
            series[name] = data
            sent[name] = v
    out['series'] = series
    return out


@web.middleware
async def _errors(request: web.Request, handler: Callable[[web.Request], Awaitable[web.StreamResponse]]
                  ) -> web.StreamResponse:
    try:
        resp = await handler(request)
    except web.HTTPException as exc:
        if exc.status < 400:
            raise
        text = exc.text if exc.text and not exc.text.startswith(str(exc.status)) else exc.reason
        resp = web.json_response({'error': ' '.join(str(text).split())[:300]}, status=exc.status)  # one line
    except asyncio.CancelledError:
        raise
    except Exception as exc:  # noqa: BLE001 - whatever a handler raises, the client sees one line, no traceback
        LOG.error('dashboard: %s %s failed: %s: %s', request.method, request.path, exc.__class__.__name__, exc)
        resp = web.json_response({'error': 'internal error (see the dashboard log)'}, status=500)
    if not resp.prepared:
        resp.headers.update(_SECURITY_HEADERS)
    return resp


def make_app(source: Source, web_dir: Path, token: str, stop: StopControl | None = None,
             update_period: float = 0.5, local: bool = True) -> web.Application:
    """The dashboard's aiohttp application.

    Args:
        source: The snapshot's source.
        web_dir: The folder of ``index.html``, ``dashboard.js``, ``dashboard.css`` and ``vendor/``.
        token: The controls' token (non-empty).
        stop: The operator stop; ``None``: no controls (a bag).
        update_period: Seconds between two WebSocket messages.
        local: It is served on loopback only: a request must name a loopback host (a page of another site
            that a DNS name rebound to 127.0.0.1 cannot read it).
    """
    if not token:
        raise DashboardError('the dashboard needs a token for its controls')
    index = web_dir / 'index.html'
    if not index.is_file():
        raise DashboardError(f'{index}: the page is missing (is rlt_dashboard installed?)')
    @web.middleware
    async def _same_origin(request: web.Request, handler: Callable[[web.Request], Awaitable[web.StreamResponse]]
                           ) -> web.StreamResponse:
        origin = request.headers.get('Origin')
        if origin is not None and origin.split('://', 1)[-1].rstrip('/') != request.host:
            raise web.HTTPForbidden(text=f'a request from another origin ({origin[:80]}) is refused')
        if local and request.host.rsplit(':', 1)[0].strip('[]') not in ('127.0.0.1', 'localhost', '::1'):
            raise web.HTTPForbidden(text='this dashboard serves loopback only: open it as 127.0.0.1 or localhost')
        return await handler(request)

    app = web.Application(middlewares=[_errors, _same_origin], client_max_size=64 * 1024)
    clients: set[web.WebSocketResponse] = set()

    async def page(_request: web.Request) -> web.StreamResponse:
        return web.FileResponse(index, headers={'Cache-Control': 'no-store'})

    async def state(_request: web.Request) -> web.Response:
        snap = await asyncio.to_thread(source.snapshot)
        return web.Response(text=dumps(snap), content_type='application/json', headers={'Cache-Control': 'no-store'})

    async def info(request: web.Request) -> web.Response:
        return web.json_response({'controls': stop is not None, 'authorized': _authorized(request, token),
                                  'update_period_s': update_period})

    async def do_stop(request: web.Request) -> web.Response:
        await request.read()  # a body over client_max_size is refused (413) before anything is done
        if not _authorized(request, token):
            raise web.HTTPForbidden(text=f'the stop needs the dashboard token in the {TOKEN_HEADER} header '
                                    '(open the URL the dashboard printed)')
        if stop is None:
            raise web.HTTPConflict(text='no test to stop: this dashboard shows a recorded test')
        ok, message = await stop(request.remote or '?')
        return web.json_response({'accepted': ok, 'message': message}, status=200 if ok else 409)

    async def socket(request: web.Request) -> web.WebSocketResponse:
        if len(clients) >= MAX_CLIENTS:
            raise web.HTTPServiceUnavailable(text=f'{MAX_CLIENTS} pages are open already: close one')
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=4096)
        await ws.prepare(request)
        clients.add(ws)
        sent: dict[str, Any] = {}
        try:
            reader = asyncio.ensure_future(_drain(ws))
            while not ws.closed and not reader.done():
                snap = await asyncio.to_thread(source.snapshot)
                await ws.send_str(dumps(delta(snap, sent)))
                await asyncio.wait([reader], timeout=update_period)
        except (ConnectionResetError, RuntimeError):
            pass  # the client went away mid-send
        finally:
            clients.discard(ws)
            reader.cancel()
        return ws

    async def close_clients(_app: web.Application) -> None:
        async def close(ws: web.WebSocketResponse) -> None:
            try:
                await asyncio.wait_for(ws.close(code=1001, message=b'dashboard stopped'), 1.0)
            except (TimeoutError, ConnectionError):
                pass  # a client that does not answer its close: the server stops anyway
        await asyncio.gather(*(close(ws) for ws in list(clients)))

    app.on_shutdown.append(close_clients)
    app.router.add_get('/', page)
    app.router.add_get('/api/state', state)
    app.router.add_get('/api/info', info)
    app.router.add_post('/api/stop', do_stop)
    app.router.add_get('/ws', socket)
    app.router.add_static('/static/', web_dir, show_index=False, follow_symlinks=False)
    return app


def _authorized(request: web.Request, token: str) -> bool:
    given = request.headers.get(TOKEN_HEADER, '')
    return bool(given) and hmac.compare_digest(given.encode(), token.encode())


async def _drain(ws: web.WebSocketResponse) -> None:
    """Read (and ignore) what a client sends until it closes: the socket is one way."""
    async for msg in ws:
        if msg.type in (WSMsgType.ERROR, WSMsgType.CLOSE):
            break


async def serve(app: web.Application, bind: str, port: int, ready: Callable[[int], object],
                should_stop: Callable[[], bool]) -> None:
    """Serve ``app`` on ``bind:port`` (0: a free port) until ``should_stop()``; ``ready(port)`` once listening.

    Raises:
        DashboardError: The address cannot be listened on (one line naming it).
    """
    runner = web.AppRunner(app, access_log=None, handle_signals=False, shutdown_timeout=2.0)
    await runner.setup()
    try:
        site = web.TCPSite(runner, bind, port, reuse_address=True)
        try:
            await site.start()
        except OSError as exc:
            why = exc.strerror or str(exc).rsplit(': ', 1)[-1]
            raise DashboardError(f'cannot listen on {bind}:{port} ({why}): choose another port or address') from None
        server = getattr(site, '_server', None)
        sockets = getattr(server, 'sockets', None) or []
        ready(int(sockets[0].getsockname()[1]) if sockets else port)
        while not should_stop():
            await asyncio.sleep(0.1)
    finally:
        t0 = time.monotonic()
        await runner.cleanup()
        LOG.debug('dashboard: closed in %.2f s', time.monotonic() - t0)
