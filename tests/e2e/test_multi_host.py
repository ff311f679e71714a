"""The graph across three hosts (Linux network namespaces on one bridge, 1 % random loss on every link by
nftables; this kernel has no netem, so no added delay): the numerical node, the restart node with the recorder
and rlt's monitor, and the actuator node, each on its own host, started with ``rlt node`` and ``rlt run
--remote`` exactly as docs/multi_host.md and docker/compose.yaml say. The per-step history equals the
single-host run's bitwise (accelerated: lock-step), with multicast discovery and with static peers (multicast
dropped). An intruder on a fourth host forges and replays messages at 1 kHz: none is used, all are refused and
counted. A link pulled mid-run aborts the test within the heartbeat timeout, the specimen at rest, the bag
readable. Every namespace is removed however a test ends."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from netns import Hosts, leftover, netns_unavailable

from rlt_cli import REPO, RLT, rlt, run_env

WHY = netns_unavailable() or ('' if shutil.which('nft') else 'no nft (Debian: apt-get install nftables)')
pytestmark = pytest.mark.skipif(bool(WHY), reason=WHY)
DURATION = '1'  # 100 steps
#: The intruder's record: 200 steps. Its participant has Fast DDS' defaults (3-s announcements and heartbeats): in
#: one fresh-clone suite the recorder of a 100-step run, which starts with the run, refused no forged heartbeat,
#: most likely because across the lossy link it had not matched that writer yet when the run ended.
INTRUDER_DURATION = '2'
REMOTE = ('numerical_node', 'actuator_node')
HOST_OF = {'numerical_node': 'num', 'actuator_node': 'act'}
DOMAIN = '17'  # each test's hosts are a network of their own: no other run on this machine can reach it


def _single_host(out: Path, duration: str) -> bytes:
    """The per-step history of the same run on one host."""
    r = rlt('run', 'paper-simulation', '--method', 'rlt', '--duration', duration, '--out', str(out), '--quiet')
    assert r.returncode == 0, r.stderr[-2000:]
    return (out / 'histories' / 'rlt.csv').read_bytes()


@pytest.fixture(scope='module')
def single_host(tmp_path_factory) -> bytes:
    return _single_host(tmp_path_factory.mktemp('single'), DURATION)


def _files(tmp: Path) -> tuple[Path, Path]:
    key, session = tmp / 'run.key', tmp / 'run.session'
    for cmd, f in (('keygen', key), ('session', session)):
        assert subprocess.run([str(RLT), cmd, str(f)], capture_output=True).returncode == 0
    return key, session


def _env(h: Hosts, host: str, tmp: Path, static: bool) -> dict[str, str]:
    return h.env(host, run_env(ROS_DOMAIN_ID=DOMAIN), tmp / 'locks', static_peers=static)


def _start_remote(h: Hosts, tmp: Path, key: Path, session: Path, static: bool, duration: str = DURATION,
                  nodes: tuple[str, ...] = REMOTE) -> dict[str, subprocess.Popen]:
    out = {}
    for node in nodes:
        host = HOST_OF[node]
        log = (tmp / f'{host}.log').open('wb')
        cmd = [str(RLT), 'node', node, '--case', 'paper-simulation', '--method', 'rlt', '--duration', duration,
               '--session-file', str(session), '--key-file', str(key), '--out', str(tmp / host)]
        out[node] = subprocess.Popen(h.command(host, cmd), env=_env(h, host, tmp, static), stdout=log,
                                     stderr=subprocess.STDOUT)
    return out


def _run_lab(h: Hosts, tmp: Path, key: Path, session: Path, static: bool, duration: str = DURATION,
             remote: tuple[str, ...] = REMOTE) -> subprocess.Popen:
    cmd = [str(RLT), 'run', 'paper-simulation', '--method', 'rlt', '--duration', duration, '--remote',
           ','.join(remote), '--session-file', str(session), '--key-file', str(key), '--out', str(tmp / 'lab')]
    return subprocess.Popen(h.command('lab', cmd), env=_env(h, 'lab', tmp, static), stdout=subprocess.PIPE,
                            stderr=(tmp / 'lab.log').open('wb'))


def _finish(procs: dict[str, subprocess.Popen], lab: subprocess.Popen, timeout: float) -> dict[str, int]:
    codes = {'lab': lab.wait(timeout=timeout)}
    for n, p in procs.items():
        codes[n] = p.wait(timeout=60)
    return codes


def _metrics(tmp: Path) -> dict:
    return json.loads((tmp / 'lab' / 'metrics.json').read_text())['runs']['rlt']


@pytest.mark.parametrize('discovery', ['multicast', 'static-peers'])
def test_three_hosts_equal_one(tmp_path, single_host, discovery):
    static = discovery == 'static-peers'
    key, session = _files(tmp_path)
    with Hosts(['lab', 'num', 'act'], loss=1, multicast=not static) as h:
        tag = h.tag
        procs = _start_remote(h, tmp_path, key, session, static)
        lab = _run_lab(h, tmp_path, key, session, static)
        codes = _finish(procs, lab, 300)
        dropped = {n: h.dropped(n) for n in h.names}
    log = (tmp_path / 'lab.log').read_text(errors='replace')
    assert codes == {'lab': 0, 'numerical_node': 0, 'actuator_node': 0}, log[-3000:]
    assert leftover(tag) == []
    assert all(n > 0 for n in dropped.values()), dropped  # the links did lose packets
    assert (tmp_path / 'lab' / 'histories' / 'rlt.csv').read_bytes() == single_host
    m = _metrics(tmp_path)
    rec = m['recording']
    assert rec['lossless'] and rec['authenticated_nodes'] == {
        '/actuator_node': True, '/numerical_node': True, '/restart_node': True}
    assert not rec['refused_messages'] and not rec['refused_by_nodes']
    assert 'used by the run' in session.read_text()
    # the session is one run's: a second runner with the same file is refused before anything starts
    # (refused before any domain is claimed: it runs outside the namespaces, on this machine's network)
    again = subprocess.run([str(RLT), 'run', 'paper-simulation', '--method', 'rlt', '--remote', 'numerical_node',
                            '--session-file', str(session), '--key-file', str(key), '--out', str(tmp_path / 'again')],
                           capture_output=True, text=True, env=run_env(ROS_DOMAIN_ID=DOMAIN), timeout=120)
    assert again.returncode == 2 and 'this session was used by the run' in again.stderr, again.stderr


INTRUDER = r'''
import sys, time, os, secrets
import rclpy
from rlt_msgs.msg import SetpointBlock, LoadingTarget, RestoringForce, TestStatus, Heartbeat
from rlt_msgs.srv import Command
rclpy.init()
node = rclpy.create_node('intruder')
from rlt_common import qos, topics
captured = {}
session = [0]
def grab(topic):
    def cb(data):
        if int.from_bytes(data[-40:-32], 'little'):  # the graph's, not this node's own forgeries (sequence 0)
            captured.setdefault(topic, []).append(data)
    return cb
types = {'/rlt/setpoints': SetpointBlock, '/rlt/target': LoadingTarget, '/rlt/restoring_force': RestoringForce,
         '/rlt/status': TestStatus, '/rlt/heartbeat': Heartbeat}
names = {'/rlt/setpoints': topics.SETPOINTS, '/rlt/target': topics.TARGET, '/rlt/restoring_force': topics.RESTORING_FORCE,
         '/rlt/status': topics.STATUS, '/rlt/heartbeat': topics.HEARTBEAT}
profile = {'/rlt/status': qos.STATUS, '/rlt/heartbeat': qos.HEARTBEAT}
subs = [node.create_subscription(t, names[k], grab(k), profile.get(k, qos.LOCKSTEP), raw=True) for k, t in types.items()]
def on_status(msg):  # every node's latched status gives the session away before the test starts
    if not session[0]:
        session[0] = msg.session
        open(sys.argv[3], 'w').close()
subs.append(node.create_subscription(TestStatus, topics.STATUS, on_status, qos.STATUS))
pubs = {k: node.create_publisher(t, names[k], qos.LOCKSTEP) for k, t in types.items()}
stop = node.create_client(Command, topics.STOP)
sent = {'forged': dict.fromkeys(types, 0), 'replayed': dict.fromkeys(types, 0), 'stop_requests': 0}
answers = []
import threading  # what it receives (its own forgeries too) is handled beside the 1-kHz loop, never queued behind it
threading.Thread(target=rclpy.spin, args=(node,), daemon=True).start()
deadline = time.monotonic() + float(sys.argv[1])
i = 0
next_t = time.monotonic()
data, state = list(types)[:3], list(types)[3:]
while time.monotonic() < deadline and not os.path.exists(sys.argv[2]):
    if session[0]:
        # the data topics at 1 kHz (as before); statuses and heartbeats at 50 Hz each: what would stop the test
        # or excuse a peer needs no flood, and a flood of them only delays the readers' start-up
        k, replay = (data[i % 3], i % 2) if i % 20 else (state[(i // 20) % 2], (i // 40) % 2)
        if replay and captured.get(k):
            pubs[k].publish(captured[k][-1 - (i // 10) % len(captured[k])])
            sent['replayed'][k] += 1
        else:
            m = types[k]()
            m.session = session[0]
            m.auth_tag = list(secrets.token_bytes(32))
            if k == '/rlt/setpoints':
                m.sample_count = 1; m.held = True; m.command = [0.05]; m.sample_period = 0.001
            elif k == '/rlt/target':
                m.step = 5; m.displacement = 0.05
            elif k == '/rlt/restoring_force':
                m.step = 5; m.force = 1e5
            elif k == '/rlt/status':  # the restart node aborts: every node would stop the test
                m.source = 'restart_node'; m.state = TestStatus.STATE_ABORTED; m.message = 'forged'
            else:  # the actuator says it has finished: its watchers would stop watching it
                m.source = 'actuator_node'; m.state = TestStatus.STATE_FINISHED
            pubs[k].publish(m)
            sent['forged'][k] += 1
        if i % 50 == 0 and stop.service_is_ready():  # a stop without the run's proof, 20 a second
            stop.call_async(Command.Request(session=session[0], requester='intruder')).add_done_callback(
                lambda f: answers.append((f.result().success, f.result().message)))
            sent['stop_requests'] += 1
        i += 1
    next_t += 0.001
    time.sleep(max(0.0, next_t - time.monotonic()))
import json
sent['stop_answers'] = answers
print(json.dumps(sent), flush=True)
'''


def test_intruder_is_refused_and_counted(tmp_path):
    single_host = _single_host(tmp_path / 'single', INTRUDER_DURATION)
    key, session = _files(tmp_path)
    stop, ready = tmp_path / 'stop-intruder', tmp_path / 'intruder-ready'
    with Hosts(['lab', 'num', 'act', 'x'], loss=1) as h:
        procs = _start_remote(h, tmp_path, key, session, False, INTRUDER_DURATION)
        # a plain ROS 2 process: Fast DDS' defaults on the subnet (no profile of rlt's)
        env = {k: v for k, v in _env(h, 'x', tmp_path, False).items() if k != 'FASTRTPS_DEFAULT_PROFILES_FILE'}
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
        intruder = subprocess.Popen(h.command('x', [sys.executable, '-c', INTRUDER, '240', str(stop), str(ready)]),
                                    env=env, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 60  # it has the session (and is in the graph) before the test starts
        while not ready.exists():
            assert time.monotonic() < deadline and intruder.poll() is None, 'the intruder found no status'
            time.sleep(0.05)
        lab = _run_lab(h, tmp_path, key, session, False, INTRUDER_DURATION)
        codes = _finish(procs, lab, 300)
        stop.write_text('')
        out, err = intruder.communicate(timeout=60)
    log = (tmp_path / 'lab.log').read_text(errors='replace')
    assert codes == {'lab': 0, 'numerical_node': 0, 'actuator_node': 0}, log[-3000:]
    sent = json.loads(out.strip().splitlines()[-1])
    assert sum(sent['forged'].values()) > 500 and sum(sent['replayed'].values()) > 500, (sent, err[-1000:])
    # the results are the clean run's: nothing forged or replayed was played or used
    assert (tmp_path / 'lab' / 'histories' / 'rlt.csv').read_bytes() == single_host
    rec = _metrics(tmp_path)['recording']
    by_node = rec['refused_by_nodes']
    # every subscriber of a forged topic refused both kinds, and never more than was sent
    for node, topic in (('/actuator_node', '/rlt/setpoints'), ('/restart_node', '/rlt/target'),
                        ('/numerical_node', '/rlt/restoring_force')):
        got = by_node[node][topic]
        assert got['unauthenticated'] > 0 and got['replayed'] > 0, (node, got, sent)
        assert got['unauthenticated'] <= sent['forged'][topic] and got['replayed'] <= sent['replayed'][topic]
    # statuses and heartbeats too: every node refused the forged and the replayed ones (none stopped the test or
    # excused a peer from its watch), and the restart node every stop request without the run's proof
    for node in ('/actuator_node', '/restart_node', '/numerical_node'):
        for topic in ('/rlt/status', '/rlt/heartbeat'):
            got = by_node[node][topic]
            assert got['unauthenticated'] > 0 and got['replayed'] > 0, (node, topic, got, sent)
            assert got['unauthenticated'] <= sent['forged'][topic]
    # the stop requests the restart node answered were all refused (those before its end are in its account)
    answered = sent['stop_answers']
    assert answered and all(not ok and text.startswith('refused (unauthenticated)') for ok, text in answered), sent
    stops = by_node['/restart_node'].get('/rlt/stop', {})
    assert stops.get('unauthenticated', 0) <= sent['stop_requests'] and not stops.get('replayed'), (stops, sent)
    for topic in ('/rlt/setpoints', '/rlt/target', '/rlt/restoring_force', '/rlt/status', '/rlt/heartbeat'):
        assert rec['refused_messages'][topic]['unauthenticated'] > 0  # and the recorder kept them out of the bag
    assert rec['lossless']


def test_link_cut_aborts_to_rest(tmp_path):
    key, session = _files(tmp_path)
    with Hosts(['lab', 'num', 'act'], loss=1) as h:
        tag = h.tag
        procs = _start_remote(h, tmp_path, key, session, False, duration='8')
        lab = _run_lab(h, tmp_path, key, session, False, duration='8')
        deadline = time.monotonic() + 200
        step = 0
        while step < 60:
            assert time.monotonic() < deadline and lab.poll() is None, (tmp_path / 'lab.log').read_text()[-3000:]
            text = (tmp_path / 'lab.log').read_text(errors='replace')
            steps = re.findall(r'step (\d+)/800', text)
            step = int(steps[-1]) if steps else 0
            time.sleep(0.2)
        t_cut = time.monotonic()
        h.cut('num')
        code = lab.wait(timeout=200)
        t_end = time.monotonic()
        for p in procs.values():
            p.wait(timeout=120)
    assert leftover(tag) == []
    log = (tmp_path / 'lab.log').read_text(errors='replace')
    assert code == 1, log[-3000:]
    m = _metrics(tmp_path)
    # the restart node's heartbeat watch stopped the test within its timeout of the numerical node's silence
    timeout = float(re.search(r'heartbeat_timeout ([0-9.]+) s', m['reason']).group(1))
    silence = float(re.search(r'numerical_node lost: no heartbeat for ([0-9.]+) s', m['reason']).group(1))
    assert m['aborted'] and timeout <= silence < timeout + 0.5, m['reason']
    assert t_end - t_cut < 90
    # the specimen at rest (the actuator's host and link are up: its return to rest is in the bag)
    assert 'specimen returned to the initial state and at rest' in m['final_status']['actuator_node']
    from rlt_analysis.bag import read_metadata
    assert read_metadata(tmp_path / 'lab' / 'bags' / 'rlt') is not None  # closed, readable
    assert m['recording']['lost_messages'] == 0
    history = (tmp_path / 'lab' / 'histories' / 'rlt.csv').read_text().splitlines()
    assert len(history) == 802  # header, step 0 and every step
    assert (tmp_path / 'lab' / 'report' / 'report.html').is_file()  # made from the bag


def test_a_remote_node_of_another_configuration_is_named(tmp_path):
    key, session = _files(tmp_path)
    with Hosts(['lab', 'num'], loss=0) as h:
        host, node = 'num', 'numerical_node'
        cmd = [str(RLT), 'node', node, '--case', 'paper-simulation', '--method', 'rlt', '--duration', DURATION,
               '--set', 'numerical_node.heartbeat_timeout=3.5', '--session-file', str(session), '--key-file',
               str(key), '--out', str(tmp_path / host)]
        remote = subprocess.Popen(h.command(host, cmd), env=_env(h, host, tmp_path, False),
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        lab = _run_lab(h, tmp_path, key, session, False, remote=(node,))
        code = lab.wait(timeout=200)
        remote.send_signal(2)
        remote.wait(timeout=60)
    err = (tmp_path / 'lab.log').read_text(errors='replace')
    assert code == 2, err[-2000:]
    assert 'rlt: error: numerical_node: not the configuration of this run: heartbeat_timeout: 2.0 here, 3.5 there' \
        in err, err[-2000:]
    assert not (tmp_path / 'lab' / 'histories' / 'rlt.csv').exists()  # nothing was released


def _compose_command(service: dict, tmp: Path, addr: dict[str, str]) -> list[str]:
    """A compose service's command as this host runs it: its variables' defaults, the volumes' folders."""
    def fill(text: str) -> str:
        text = re.sub(r'\$\{[A-Z_]+:-([^}]*)\}', r'\1', text)
        text = text.replace('/run-files', str(tmp / 'run')).replace('.venv/bin/rlt', str(RLT))
        text = text.replace('results/', f'{tmp}/results/')
        for host, ip in addr.items():
            text = text.replace(f'{host}:47000', f'{ip}:47000')
        return text
    return [fill(str(c)) for c in service['command']]


def test_the_compose_services_run_as_hosts(tmp_path):
    """docker/compose.yaml's three services, each in a namespace named after it, with its environment and
    command (there is no container engine here; the addresses compose's DNS would give are substituted)."""
    import yaml
    compose = yaml.safe_load((REPO / 'docker' / 'compose.yaml').read_text())
    services = compose['services']
    run = tmp_path / 'run'
    run.mkdir()
    _files(run)  # run/run.key and run/run.session, as the compose file's header makes them
    with Hosts(list(services), loss=1) as h:
        procs = {}
        for name in ('numerical', 'controller', 'lab'):  # depends_on's order
            env = {k: re.sub(r'\$\{[A-Z_]+:-([^}]*)\}', r'\1', str(v)) for k, v in
                   services[name]['environment'].items()}
            env = {k: v for k, v in env.items() if v}
            procs[name] = subprocess.Popen(
                h.command(name, _compose_command(services[name], tmp_path, h.addr)),
                env=h.env(name, dict(run_env(), **env), tmp_path / 'locks'),
                stdout=(tmp_path / f'{name}.out').open('wb'), stderr=subprocess.STDOUT)
        code = procs['lab'].wait(timeout=300)
        procs['numerical'].wait(timeout=60)
        procs['controller'].send_signal(2)
        procs['controller'].wait(timeout=60)
    out = (tmp_path / 'lab.out').read_text(errors='replace')
    assert code == 0, out[-3000:]
    m = json.loads((tmp_path / 'results' / 'lab' / 'metrics.json').read_text())['runs']['rlt']
    assert m['recording']['lossless'] and not m['aborted']
    assert all(m['recording']['authenticated_nodes'].values())
    assert len((tmp_path / 'results' / 'lab' / 'histories' / 'rlt.csv').read_text().splitlines()) == 202


def test_a_second_node_of_the_run_on_another_host_is_refused(tmp_path):
    """Two numerical nodes with the run's session and key, on two hosts (the domain lock of each host sees one):
    the runner refuses to start, naming the node, and nothing moves."""
    key, session = _files(tmp_path)
    with Hosts(['lab', 'num', 'num2'], loss=0) as h:
        remote = []
        for host in ('num', 'num2'):
            cmd = [str(RLT), 'node', 'numerical_node', '--case', 'paper-simulation', '--method', 'rlt',
                   '--duration', DURATION, '--session-file', str(session), '--key-file', str(key), '--out',
                   str(tmp_path / host)]
            remote.append(subprocess.Popen(h.command(host, cmd), env=_env(h, host, tmp_path, False),
                                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        lab = _run_lab(h, tmp_path, key, session, False, remote=('numerical_node',))
        code = lab.wait(timeout=200)
        for p in remote:
            p.send_signal(2)
            assert p.wait(timeout=60) in (0, 1, 130)
    err = (tmp_path / 'lab.log').read_text(errors='replace')
    assert code == 2, err[-2000:]
    assert f'rlt: error: ROS domain {DOMAIN} has two numerical_node: another run uses this domain' in err, err[-2000:]
    assert not (tmp_path / 'lab' / 'histories' / 'rlt.csv').exists()
