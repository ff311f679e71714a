"""The live dashboard in a real browser (issue 19): headless Chromium from Debian, driven by Selenium.

A short real-time run of the paper's experiment with ``--dashboard``: the page's progress advances, this cycle's
hysteresis is drawn from the data the graph measured (compared, sample by sample, with the bag afterwards), a
screenshot is left in ``test-artifacts/``; the stop button asks, then stops the test, and the page and the bag
say the specimen is back at rest. The same page then opens the bag. On a bind other than loopback the controls
need the token, the views do not, and bad requests get one-line HTTP errors.
"""

import json
import signal
import subprocess
import urllib.error
import urllib.request

import pytest
from browser import ARTIFACTS, chromium, url_from, wait_for

from rlt_analysis.bag import BagSource
from rlt_cli import RLT, run_env

# 10 steps with a restart every 2 s: 20 s of test, long enough to see the progress move and to stop it mid-test.
RUN = ['run', 'paper-experiment', '--method', 'rlt-1', '--duration', '0.1', '--set', 'restart_node.cycle_period=2.0',
       '--dashboard', '0']
TS = 1e-3  # s, the case's sample period


def _js(driver, script: str):
    return driver.execute_script(script)


def _get(url: str, token: str = '', method: str = 'GET', body: bytes | None = None) -> tuple[int, str]:
    req = urllib.request.Request(url, data=body, method=method, headers={'X-RLT-Token': token} if token else {})
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status, r.read().decode()
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode()


def test_live_dashboard_follows_a_run_and_stops_it(tmp_path):
    out = tmp_path / 'out'
    log = (tmp_path / 'rlt.log').open('w')
    proc = subprocess.Popen([str(RLT), *RUN, '--out', str(out)], stdout=log, stderr=subprocess.STDOUT, env=run_env())
    driver = None
    try:
        url = url_from(out / 'params' / 'rlt-1.dashboard_url', 90, lambda: proc.poll() is None)
        assert '?token=' in url and url.startswith('http://127.0.0.1:'), url
        driver = chromium(tmp_path / 'profile')
        driver.get(url)
        assert '?token' not in driver.current_url  # the page takes the token out of the address bar
        wait_for('the test running on the page', lambda: _js(driver, 'return window.rltDash.state && '
                 'window.rltDash.state.progress.state') == 'running', 60)
        first = wait_for('a first accepted step', lambda: int(driver.find_element('id', 'step').text), 30)
        wait_for('the progress to advance by two steps', lambda: int(driver.find_element('id', 'step').text)
                 >= first + 2, 30)
        assert driver.find_element('id', 'total').text == '10'
        # This cycle's loop is drawn, and what is drawn is what was sent: the load's measured samples.
        wait_for('a hysteresis loop of 50 samples', lambda: _js(driver, 'return window.rltDash.hysteresisPoints') >= 50,
                 30)
        drawn, sent = _js(driver, '''const u = window.rltDash.plots["hysteresis-plot"], c = window.rltDash.series.cycle;
            let n = 0; for (let i = 0; i < c.t.length; i++) if (c.load[i] && c.displacement[i] !== null && c.force[i] !== null) n++;
            return [u.data[2][0].length, n];''')
        assert drawn == sent and drawn >= 50, (drawn, sent)
        cycle = _js(driver, 'return window.rltDash.series.cycle')
        forces = [f for f in cycle['force'] if f is not None]
        assert 50.0 < max(abs(f) for f in forces) < 5e4  # a damper's force, within the force limit (N)
        assert driver.find_element('id', 'hysteresis-plot').get_attribute('data-points') == str(drawn)
        assert driver.find_element('id', 'state').text.lower() == 'running'
        ARTIFACTS.mkdir(exist_ok=True)
        shot = ARTIFACTS / 'dashboard-live.png'
        driver.save_screenshot(str(shot))
        assert shot.stat().st_size > 20_000

        # The stop: it asks first; cancel changes nothing, confirm stops the test.
        stop = driver.find_element('id', 'stop')
        assert stop.is_enabled()
        stop.click()
        assert driver.find_element('id', 'confirm').is_displayed()
        driver.find_element('id', 'confirm-no').click()
        assert not driver.find_element('id', 'confirm').is_displayed() and proc.poll() is None
        stop.click()
        driver.find_element('id', 'confirm-yes').click()
        answer = wait_for('the stop answer', lambda: _js(driver, 'return window.rltDash.stopAnswer'), 15)
        assert answer['accepted'] is True, answer
        try:
            banner = wait_for('the page to say the specimen is at rest', lambda: 'at rest' in (
                driver.find_element('id', 'banner').text) and driver.find_element('id', 'banner').text, 60)
        except AssertionError as exc:  # seen once beside a CPU hog: say what the page and rlt said
            raise AssertionError(f'{exc}; the banner: {driver.find_element("id", "banner").text!r}; the page\'s '
                                 f'nodes: {_js(driver, "return JSON.stringify(window.rltDash.state.nodes)")}; '
                                 f'rlt: {(tmp_path / "rlt.log").read_text()[-2000:]}') from None
        assert 'operator stop' in banner, banner
        driver.save_screenshot(str(ARTIFACTS / 'dashboard-stopped.png'))
        assert proc.wait(timeout=120) == 1  # the test was aborted, by the operator
    finally:
        if driver is not None:
            driver.quit()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=120)
        log.close()
    text = (tmp_path / 'rlt.log').read_text()
    assert 'rlt: rlt-1: dashboard http://127.0.0.1:' in text, text

    # The bag says so: the operator's stop, and the return ends at d_0 at rest.
    bag = BagSource(out / 'bags' / 'rlt-1')
    statuses = [m for _t, _ts, m in bag.messages({'/rlt/status'})]
    assert any(m.state == 4 and 'operator stop (rlt/stop)' in m.message for m in statuses), [m.message for m in statuses]
    meas = [m for _t, _ts, m in bag.messages({'/rlt/measurements', '/rlt/abort_measurements'}) if len(m.displacement)]
    last = max(meas, key=lambda m: int(m.sample_index) + int(m.sample_count))
    assert abs(float(last.displacement[-1])) < 1e-6 and abs(float(last.velocity[-1])) < 1e-4

    # What the page drew of that cycle is what the actuator measured, sample for sample (rounded to 0.01 um).
    blocks = [m for m in meas if int(m.cycle) == cycle['cycle'] and int(m.attempt) == cycle['attempt']]
    measured = {}
    for m in blocks:
        one = len(m.displacement) == 1  # a held block carries one measurement for its whole hold
        for k in range(int(m.sample_count)):
            measured[int(m.cycle_sample) + k] = (float(m.displacement[0 if one else k]), float(m.force[0 if one else k]))
    compared = 0
    for t, x, f in zip(cycle['t'], cycle['displacement'], cycle['force']):
        if x is None:
            continue
        bx, bf = measured[round(t / TS)]
        assert abs(x - bx) <= 5e-9 and abs(f - bf) <= 5e-3, (t, x, bx, f, bf)
        compared += 1
    assert compared >= 50

    # The recorded test in the same page: rlt dashboard BAG.
    url_file = tmp_path / 'bag.url'
    viewer = subprocess.Popen([str(RLT), 'dashboard', str(out / 'bags' / 'rlt-1'), '--port', '0', '--url-file',
                               str(url_file)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              env=run_env())
    try:
        base = url_from(url_file, 60, lambda: viewer.poll() is None).split('?')[0]
        forces = [m for _t, _ts, m in bag.messages({'/rlt/restoring_force'})]
        state = wait_for('the bag read', lambda: (lambda s: s if s['progress']['step'] == max(int(f.step) for f in forces)
                                                   and s['abort']['at_rest'] else None)(
            json.loads(_get(base + 'api/state')[1])), 30)
        assert state['mode'] == 'bag' and state['abort']['aborted'] and state['run'] == 'rlt-1'
        assert state['series']['history']['forces'] == len({int(f.step) for f in forces})
        code, body = _get(base + 'api/stop', token=url_file.read_text().split('token=')[1].strip(), method='POST')
        assert code == 409 and 'recorded test' in json.loads(body)['error']
    finally:
        viewer.send_signal(signal.SIGINT)
        assert viewer.wait(timeout=30) == 0, viewer.communicate()
    assert 'Traceback' not in viewer.stdout.read()


@pytest.fixture
def held_domain():
    """A ROS domain no other run uses, held for the test (so its stop can reach no one else's test)."""
    from rlt_bringup.isolation import claim_domain
    claim = claim_domain(None, {'command': 'test', 'case': 'dashboard token'})
    try:
        yield claim.domain
    finally:
        claim.release()


def test_non_local_bind_needs_the_token_for_the_controls(tmp_path, held_domain):
    bad = subprocess.run([str(RLT), 'dashboard', '--domain', str(held_domain), '--bind', '0.0.0.0', '--token', 'short'],
                         capture_output=True, text=True, timeout=60, env=run_env())
    assert bad.returncode == 2 and bad.stderr.strip().splitlines() == [
        'rlt dashboard: error: --token: at least 8 characters, no spaces'], bad.stderr
    url_file = tmp_path / 'url'
    proc = subprocess.Popen([str(RLT), 'dashboard', '--domain', str(held_domain), '--bind', '0.0.0.0', '--port', '0',
                             '--url-file', str(url_file)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=run_env())
    driver = None
    try:
        url = url_from(url_file, 60, lambda: proc.poll() is None)
        token = url.split('token=')[1]
        assert len(token) >= 20  # drawn: 128 random bits
        port = url.split(':')[2].split('/')[0]
        base = f'http://127.0.0.1:{port}/'
        code, page = _get(base)
        assert code == 200 and '<title>RTHT-RLT dashboard</title>' in page
        code, body = _get(base + 'api/state')
        assert code == 200 and json.loads(body)['mode'] == 'live'  # the views are open, read-only
        for given in ('', 'x' * 22, token[:-1] + ('A' if token[-1] != 'A' else 'B')):
            code, body = _get(base + 'api/stop', token=given, method='POST')
            assert code == 403 and 'token' in json.loads(body)['error'], (given, code, body)
        code, body = _get(base + 'api/stop', token=token, method='POST')
        assert code == 409 and json.loads(body) == {'accepted': False, 'message': 'no restart node offers rlt/stop '
                                                    '(has the test ended?)'}
        # Bad requests: an HTTP error with one line of JSON, never a traceback.
        for path, method, want in (('nothing', 'GET', 404), ('static/../../../etc/passwd', 'GET', 404),
                                   ('static/%2e%2e/%2e%2e/etc/passwd', 'GET', 404), ('api/state', 'POST', 405),
                                   ('ws', 'GET', 400), ('api/stop', 'GET', 405)):
            code, body = _get(base + path, method=method)
            assert code == want and 'Traceback' not in body and set(json.loads(body)) == {'error'}, (
                path, code, body)
        code, body = _get(base + 'api/stop', token=token, method='POST', body=b'x' * 200_000)
        assert code == 413 and 'Traceback' not in body
        # In the browser: without the token the stop button is disabled and the page says why.
        driver = chromium(tmp_path / 'profile')
        driver.get(base)
        wait_for('the access line', lambda: 'read-only' in driver.find_element('id', 'access').text, 20)
        assert not driver.find_element('id', 'stop').is_enabled()
    finally:
        if driver is not None:
            driver.quit()
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=30)
    output = proc.stdout.read()
    assert code == 0 and 'Traceback' not in output, output
    assert f'rlt dashboard: ROS domain {held_domain}, the newest run' in output
