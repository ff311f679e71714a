"""The dashboard's web side without ROS (issue 19): routes, the token on the controls, the WebSocket's updates
(a plot's data only when it changed), one-line errors instead of tracebacks, and the vendored plotting library."""

import asyncio
import hashlib
import json
from pathlib import Path

import pytest
from aiohttp.test_utils import TestClient, TestServer

from rlt_dashboard.dashboard_node import web_dir
from rlt_dashboard.web import TOKEN_HEADER, DashboardError, delta, is_local, make_app

WEB = Path(__file__).resolve().parents[2] / 'ros2_ws' / 'src' / 'rlt_dashboard' / 'web'
TOKEN = 'tok-0123456789abcdef'


class Source:
    def __init__(self):
        self.version = 1
        self.fail = False

    def snapshot(self):
        if self.fail:
            raise RuntimeError('boom in the core')
        return {'mode': 'live', 'progress': {'step': self.version},
                'series': {'history': {'version': self.version, 'force': [1.0] * 3},
                           'cycle': {'version': 7, 't': [0.0]}}}


def run(scenario, stop=None):
    async def main():
        src = Source()
        app = make_app(src, WEB, TOKEN, stop, update_period=0.05)
        async with TestClient(TestServer(app)) as client:
            return await scenario(client, src)
    return asyncio.run(main())


def test_views_are_open_and_the_stop_needs_the_token():
    calls = []

    async def stop(remote):
        calls.append(remote)
        return True, 'stopping: the specimen returns to rest'

    async def scenario(client, _src):
        r = await client.get('/')
        assert r.status == 200 and 'RTHT-RLT dashboard' in await r.text()
        assert r.headers['X-Frame-Options'] == 'DENY' and "frame-ancestors 'none'" in r.headers['Content-Security-Policy']
        r = await client.get('/api/state')
        assert r.status == 200 and (await r.json())['progress'] == {'step': 1}
        r = await client.get('/api/info')
        assert await r.json() == {'controls': True, 'authorized': False, 'update_period_s': 0.05}
        r = await client.get('/api/info', headers={TOKEN_HEADER: TOKEN})
        assert (await r.json())['authorized'] is True
        for given in ({}, {TOKEN_HEADER: 'wrong'}, {TOKEN_HEADER: TOKEN + 'x'}):
            r = await client.post('/api/stop', headers=given)
            assert r.status == 403 and 'token' in (await r.json())['error']
        assert calls == []
        r = await client.post('/api/stop', headers={TOKEN_HEADER: TOKEN})
        assert r.status == 200 and await r.json() == {'accepted': True,
                                                      'message': 'stopping: the specimen returns to rest'}
        assert len(calls) == 1
        r = await client.get('/static/vendor/uplot/uPlot.iife.min.js')
        assert r.status == 200 and 'uPlot' in await r.text()
    run(scenario, stop)


def test_bad_requests_get_one_line_errors_never_a_traceback():
    async def scenario(client, src):
        checks = [('GET', '/nope', 404), ('POST', '/api/state', 405), ('GET', '/ws', 400),
                  ('GET', '/static/../../etc/passwd', 404), ('GET', '/static/%2e%2e/setup.py', 404),
                  ('GET', '/static/', 403), ('POST', '/api/stop', 409)]
        for method, path, want in checks:
            headers = {TOKEN_HEADER: TOKEN} if path == '/api/stop' else {}
            r = await client.request(method, path, headers=headers)
            body = await r.text()
            assert r.status == want and 'Traceback' not in body, (path, r.status, body)
            error = json.loads(body)['error']
            assert set(json.loads(body)) == {'error'} and '\n' not in error and error, body
        # Another site's page can neither read nor control it; on loopback a rebound DNS name gets nothing.
        r = await client.get('/api/state', headers={'Origin': 'http://evil.example'})
        assert r.status == 403 and 'another origin' in (await r.json())['error']
        r = await client.get('/ws', headers={'Origin': 'http://evil.example', 'Upgrade': 'websocket',
                                             'Connection': 'Upgrade', 'Sec-WebSocket-Version': '13',
                                             'Sec-WebSocket-Key': 'dGhlIHNhbXBsZSBub25jZQ=='})
        assert r.status == 403
        r = await client.get('/api/state', headers={'Host': 'rebound.example:8765'})
        assert r.status == 403 and 'loopback only' in (await r.json())['error']
        r = await client.get('/api/state', headers={'Origin': f'http://{client.host}:{client.port}'})
        assert r.status == 200  # its own page
        r = await client.post('/api/stop', headers={TOKEN_HEADER: TOKEN}, data=b'x' * 100_000)
        assert r.status == 413 and 'Traceback' not in await r.text()
        src.fail = True
        r = await client.get('/api/state')
        assert r.status == 500 and await r.json() == {'error': 'internal error (see the dashboard log)'}
    run(scenario)  # no controls: a recorded test (stop: 409)


def test_the_websocket_sends_a_plot_only_when_it_changed():
    async def scenario(client, src):
        ws = await client.ws_connect('/ws')
        first = json.loads((await ws.receive()).data)
        assert first['series']['history']['force'] == [1.0, 1.0, 1.0]
        second = json.loads((await ws.receive()).data)
        assert second['series']['history'] == {'version': 1, 'same': True}
        assert second['series']['cycle'] == {'version': 7, 'same': True}
        src.version = 2
        for _ in range(5):
            m = json.loads((await ws.receive()).data)
            if m['progress']['step'] == 2:
                break
        assert m['series']['history']['force'] == [1.0, 1.0, 1.0] and m['series']['cycle'] == {'version': 7,
                                                                                                'same': True}
        await ws.close()
        import rlt_dashboard.web as webmod
        socks = [await client.ws_connect('/ws') for _ in range(webmod.MAX_CLIENTS)]
        r = await client.get('/ws', headers={'Upgrade': 'websocket', 'Connection': 'Upgrade',
                                              'Sec-WebSocket-Version': '13', 'Sec-WebSocket-Key': 'dGhlIHNhbXBsZSBub25jZQ=='})
        assert r.status == 503 and 'pages are open already' in (await r.json())['error']
        for w in socks:
            await w.close()
    run(scenario)


def test_delta_and_addresses():
    sent = {}
    snap = {'series': {'a': {'version': 1, 'x': [1]}}}
    assert delta(snap, sent)['series']['a']['x'] == [1] and delta(snap, sent)['series']['a'] == {'version': 1,
                                                                                                  'same': True}
    assert is_local('127.0.0.1') and is_local('::1') and is_local('localhost')
    assert not is_local('0.0.0.0') and not is_local('192.168.1.20') and not is_local('lab-pc')
    with pytest.raises(DashboardError, match='needs a token'):
        make_app(Source(), WEB, '')
    with pytest.raises(DashboardError, match='the page is missing'):
        make_app(Source(), WEB / 'nowhere', TOKEN)


def test_the_vendored_plotting_library_is_the_one_its_record_names():
    """uPlot 1.6.32 (MIT) ships with the package, byte for byte as in the npm tarball (VENDORED.md), installed."""
    vendor = WEB / 'vendor' / 'uplot'
    record = (vendor / 'VENDORED.md').read_text()
    for name in ('uPlot.iife.min.js', 'uPlot.min.css', 'LICENSE'):
        digest = hashlib.sha256((vendor / name).read_bytes()).hexdigest()
        assert digest in record, name
    assert 'MIT License' in (vendor / 'LICENSE').read_text()
    installed = web_dir() / 'vendor' / 'uplot' / 'uPlot.iife.min.js'
    assert installed.read_bytes() == (vendor / 'uPlot.iife.min.js').read_bytes()
    page = (WEB / 'index.html').read_text()
    assert 'http://' not in page and 'https://' not in page  # no CDN: the page loads nothing from elsewhere
