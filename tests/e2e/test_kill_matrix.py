"""The kill matrix (issue 7): every way an operator or the host stops a run, in accelerated mode and in real
time, and what must hold after each.

Stimuli: SIGINT and SIGTERM to ``rlt`` (once, and twice), to the whole process group (as a terminal's Ctrl-C),
and to each node; SIGKILL of ``rlt``, of each node and of the controller emulator; a signal during start-up
and one at the very end; the operator stop (``rlt stop --out DIR``). After each:

* the abort is in the bag: an ABORTED status naming its cause, and the return to rest (on the abort topics
  when the actuator makes it, in the stream when the restart node does);
* the last command is d_0, and the last measurement is at rest there;
* the bag is readable, every chunk intact, and its loss account true: what it says it recorded per topic is
  what the bag holds, and no message of a node that announced its counts is missing;
* the results are written (histories, metrics marked interrupted, report), or after a SIGKILL of ``rlt``
  the report is made from the bag;
* no process of the run is left, no shared-memory file either;
* the exit code is the documented one (130 for a signal to ``rlt`` or its group; 1 when a node was stopped
  or killed, the test having aborted; -9 for ``rlt`` killed).

The scenarios run concurrently (each is its own run, in its own ROS domain and session), a few at a time,
in one module fixture; each scenario is then checked by its own test.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from rlt_analysis.bag import BagSource
from rlt_bringup.isolation import lock_dir
from rlt_bringup.processes import ShmJanitor
from rlt_cli import RLT, LiveSteps, live_domain, node_pid, rlt, run_env
from rlt_common.stopping import ORPHANED
from rlt_recorder.mcap_storage import CHUNK_SIZE

NODE_EXE = {'actuator_node': 'rlt_actuator_sim/actuator_node', 'restart_node': 'rlt_restart_module/restart_node',
            'numerical_node': 'rlt_numerical/numerical_node', 'recorder_node': 'rlt_recorder/recorder_node',
            'controller_emulator': 'rlt_actuator_sim/controller_emulator'}
ACCELERATED = ['--duration', '1.5']  # 150 steps: a few seconds of test
# The operator stop: rlt stop --after-step, started as soon as the run has its domain, so however long the stop
# takes to start on a loaded host the test is under way, and 2500 steps leave it the time to reach it.
ACCELERATED_LONG = ['--duration', '25']
STOP_AFTER = {'accelerated': 100, 'realtime': 3}
# Real time: ten cycles of a 1.4-s period (a 1.2-s reset covers the 1-s lead and the 23-ms computation).
REALTIME = ['--clock', 'realtime', '--duration', '0.1', '--set', 'restart_node.cycle_period=1.4',
            '--set', 'restart_node.reset_duration=1.2', '--set', 'restart_node.stream_lead=1.0',
            '--set', 'restart_node.hold_lead=1.0', '--set', 'actuator_node.buffer_depth=1.2']
#: The accepted step at which an accelerated run counts as well under way (of 150; its bag reaches 11 MB); for a
#: SIGKILL of the recorder (in a 2500-step run), the size of its bag (bytes).
UNDER_WAY_STEP = 50
UNDER_WAY_BYTES = 2_000_000


@dataclass(frozen=True)
class Scenario:
    clock: str
    target: str      # rlt, group, or a process name
    sig: int
    times: int = 1
    when: str = 'running'  # running | startup | end

    @property
    def id(self) -> str:
        if self.target == 'operator':
            return f'{self.clock[:3]}-rlt-stop'
        n = '' if self.times == 1 else f'x{self.times}'
        w = '' if self.when == 'running' else f'-{self.when}'
        return f'{self.clock[:3]}-{signal.Signals(self.sig).name}{n}-{self.target}{w}'

    @property
    def udp(self) -> bool:
        """Through the UDP bridge and the emulator: where the controller must return to rest by itself."""
        return self.sig == signal.SIGKILL and self.target in ('actuator_node', 'controller_emulator')


def _scenarios() -> list[Scenario]:
    out = []
    for sig in (signal.SIGINT, signal.SIGTERM):  # accelerated: every stimulus
        out += [Scenario('accelerated', 'rlt', sig), Scenario('accelerated', 'rlt', sig, 2),
                Scenario('accelerated', 'group', sig)]
        out += [Scenario('accelerated', n, sig) for n in ('actuator_node', 'restart_node', 'numerical_node',
                                                          'recorder_node')]
    # Real time: what its stream thread and clocked playback change (a signal to rlt, twice, to the group and to
    # the streaming and the playing node; a SIGTERM per node runs the accelerated path's code); every SIGKILL.
    out += [Scenario('realtime', 'rlt', signal.SIGINT), Scenario('realtime', 'rlt', signal.SIGTERM, 2),
            Scenario('realtime', 'group', signal.SIGINT), Scenario('realtime', 'restart_node', signal.SIGTERM),
            Scenario('realtime', 'actuator_node', signal.SIGINT)]
    for clock in ('accelerated', 'realtime'):
        out += [Scenario(clock, t, signal.SIGKILL) for t in ('rlt', 'actuator_node', 'restart_node', 'numerical_node',
                                                              'recorder_node', 'controller_emulator')]
        out += [Scenario(clock, 'group', signal.SIGINT, when='startup'),
                Scenario(clock, 'group', signal.SIGTERM, when='end'),
                Scenario(clock, 'operator', 0)]  # the operator stop: rlt stop --out DIR
    return out


SCENARIOS = _scenarios()


@dataclass
class Outcome:
    out: Path
    code: int | None = None
    stderr: str = ''
    left: list[str] = field(default_factory=list)
    shm: list[str] = field(default_factory=list)
    used_shm: set[str] = field(default_factory=set)  # /dev/shm names the run's processes mapped or held open
    report_code: int | None = None
    report_err: str = ''
    stimulus_step: int = 0  # the accepted step at which the probe sent an accelerated run's stimulus
    error: str = ''
    wall_s: float = 0.0
    t_claim: float = 0.0  # when rlt said its ROS domain (it holds it from then; monotonic)
    t_exit: float = 0.0   # when rlt had exited (it releases the domain before; its nodes had gone)
    t_release: float = 0.0  # when rlt's flock on the domain's lock file was seen gone (/proc/locks)
    t_start: float = 0.0


def _holds_flock(path: Path, pid: int) -> bool:
    """``pid`` holds a flock on ``path`` (read from /proc/locks, which takes no lock: the runs are not disturbed)."""
    try:
        inode = path.stat().st_ino
        lines = Path('/proc/locks').read_text().splitlines()
    except OSError:
        return False
    for line in lines:
        f = line.split()
        if len(f) >= 6 and f[1] == 'FLOCK' and f[4] == str(pid) and f[5].rsplit(':', 1)[-1] == str(inode):
            return True
    return False


def _procs(marker: str) -> dict[int, str]:
    found = {}
    for p in Path('/proc').iterdir():
        if p.name.isdigit():
            try:
                cmd = (p / 'cmdline').read_bytes().replace(b'\0', b' ').decode(errors='replace')
            except OSError:
                continue
            if marker in cmd and int(p.name) != os.getpid():
                found[int(p.name)] = cmd
    return found


def _alive(pid: int) -> bool:
    """``pid`` runs (a zombie, exited but not yet reaped by rlt, has an empty command line)."""
    try:
        return bool(Path(f'/proc/{pid}/cmdline').read_bytes())
    except OSError:
        return False


def _pid_of(name: str, marker: str) -> int | None:
    exe = NODE_EXE.get(name)
    for pid, cmd in _procs(marker).items():
        if exe in cmd:
            return pid
    return None


def _shm_files() -> set[str]:
    return {f for f in os.listdir('/dev/shm') if 'fastrtps' in f or 'fastdds' in f}


def _shm_left(names: set[str]) -> set[str]:
    """Those of the /dev/shm ``names`` that exist and belong to no Fast DDS object a live process uses (a port
    another worker's process has open keeps its named mutex, which it maps only for a moment)."""
    busy = ShmJanitor.groups_in_use()
    return {f for f in names & _shm_files() if ShmJanitor.group(f) not in busy}


def _text(path: Path) -> str:
    try:
        return path.read_text()
    except OSError:
        return ''


def _loading(bag: Path) -> bool:
    """The restart node has started loading (its RUNNING status is in the bag read so far)."""
    try:
        return any(m.source == 'restart_node' and m.state == 2
                   for _t, _ts, m in BagSource(bag).messages({'/rlt/status'}))
    except Exception:  # noqa: BLE001 - a bag that is being written, not yet a bag of the graph
        return False


def _own_shm(out: Path, before: set[str]) -> list[str]:
    """Shared-memory files of the run's own ROS domain left after it (Fast DDS names its port files by the
    port number, 7400 + 250 domain + ...; a domain is one run's alone). Files shared by every run on the host
    (the discovery ports 7000..) are checked once all runs have ended: test_nothing_is_left_in_dev_shm."""
    try:
        domain = int(json.loads((out / '.rlt.lock').read_text())['domain'])
    except (OSError, ValueError, KeyError):
        return []
    ports = range(7400 + 250 * domain, 7400 + 250 * (domain + 1))
    own = []
    for f in _shm_files() - before:
        port = ShmJanitor.group(f)
        digits = port.removeprefix('fastrtps_port')
        if port.startswith('fastrtps_port') and digits.isdigit() and int(digits) in ports:
            own.append(f)
    return sorted(_shm_left(set(own)))


def _execute(sc: Scenario, base: Path) -> Outcome:
    out = base / sc.id
    o = Outcome(out)
    t0 = o.t_start = time.monotonic()
    shm0 = _shm_files()
    extra = ['--backend', 'udp'] if sc.udp else []
    # the operator stop and the recorder's SIGKILL wait on something slower than the test (rlt stop's start; the
    # niced recorder's file, which lagged a 150-step test's end under the suite's own load): a long run, ended by
    # the stop itself
    long = sc.target == 'operator' or (sc.target == 'recorder_node' and sc.sig == signal.SIGKILL)
    accelerated = ACCELERATED_LONG if long else ACCELERATED
    cmd = [str(RLT), 'run', 'paper-simulation', '--method', 'rlt', '--out', str(out), '--quiet',
           *(accelerated if sc.clock == 'accelerated' else REALTIME), *extra]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                         env=run_env())
    marker = str(out)
    err_buf: list[str] = []
    reader = threading.Thread(target=lambda: err_buf.append(p.stderr.read()), daemon=True)
    reader.start()

    def watch_claim() -> None:
        # rlt writes its domain into the results-folder lock right after it has claimed it, and holds the
        # domain's host-wide lock until it releases it, before it makes the report and exits
        lock = out / '.rlt.lock'
        while p.poll() is None:
            try:
                text = lock.read_text()
                if '"domain"' in text:
                    o.t_claim = time.monotonic()
                    break
            except OSError:
                pass
            time.sleep(0.01)
        else:
            return
        domain_lock = lock_dir() / f'domain-{json.loads(text)["domain"]}.lock'
        while _holds_flock(domain_lock, p.pid):
            time.sleep(0.01)
        o.t_release = time.monotonic()
    threading.Thread(target=watch_claim, daemon=True).start()

    noted = threading.Event()

    def note_shm() -> None:
        # what this run's processes use, for test_nothing_is_left_in_dev_shm: with two test workers the host's
        # /dev/shm also holds the other worker's files, which are not this run's to remove
        while not noted.wait(0.3):  # a scan of /proc and of each process's maps: 1-3 ms of this worker's CPU
            for pid in _procs(marker) | {p.pid: ''}:
                o.used_shm |= {f.removeprefix('/dev/shm/') for f in ShmJanitor.files_of(pid)}
    noting = threading.Thread(target=note_shm, daemon=True)
    noting.start()
    try:
        deadline = time.monotonic() + 120
        mcap = out / 'bags' / 'rlt' / 'rlt.mcap'
        stimulated = False
        recorder_killed = sc.target == 'recorder_node' and sc.sig == signal.SIGKILL
        if sc.when == 'startup':
            while _pid_of('actuator_node', marker) is None:
                assert p.poll() is None and time.monotonic() < deadline, 'the nodes did not start'
                time.sleep(0.01)
        elif sc.when == 'end':
            numerical = None
            while numerical is None:
                numerical = _pid_of('numerical_node', marker)
                assert p.poll() is None and time.monotonic() < deadline, 'the numerical node did not start'
                time.sleep(0.01)
            # the numerical node exits right after the last step: the test is at its very end (its /proc entry,
            # not a scan of /proc, is watched: the moment is short)
            while _alive(numerical):
                assert p.poll() is None and time.monotonic() < deadline, 'the run ended unseen'
                time.sleep(0.002)
        elif sc.target == 'operator':
            while '"domain"' not in _text(out / '.rlt.lock'):
                assert p.poll() is None and time.monotonic() < deadline, 'the run did not claim a domain'
                time.sleep(0.01)
        elif sc.clock == 'accelerated':
            # Under way: by the test's own progress, heard live, and the stimulus sent by the probe that hears it.
            # The recorder is niced: beside a CPU hog its file can lag the whole of a 150-step test (0.6 s on a
            # quiet host), and this process's threads may be busy reading the other scenarios' bags. Where the
            # recorder is killed the bag keeps only what it had written: there the bag's size decides as well.
            if recorder_killed:  # in a 2500-step run: the file reaches its size long before the test's end
                while not (mcap.exists() and mcap.stat().st_size > UNDER_WAY_BYTES):
                    assert p.poll() is None and time.monotonic() < deadline, 'the run did not get under way'
                    time.sleep(0.005)
            else:
                pid = (p.pid if sc.target == 'rlt' else -p.pid if sc.target == 'group'
                       else node_pid(NODE_EXE[sc.target], marker, p))
                with LiveSteps(live_domain(out, p), fire=(UNDER_WAY_STEP, sc.sig, pid, sc.times)) as live:
                    live.wait_fired(p, 120)
                    o.stimulus_step = live.fired_at
                stimulated = True
        else:
            # Real time streams holds before the test is released: wait for the first loads in the bag (its
            # chunks are written every second), mid-cycle by then.
            while not _loading(mcap.parent):
                assert p.poll() is None and time.monotonic() < deadline, 'the run did not get under way'
                time.sleep(0.3)
        for k in range(0 if stimulated else sc.times):
            if sc.target == 'operator':
                r = rlt('stop', '--out', str(out), '--after-step', str(STOP_AFTER[sc.clock]), '--timeout', '60',
                        timeout=150)
                assert r.returncode == 0 and 'stopping: returning the specimen to the initial state' in r.stderr, \
                    r.stderr
            elif sc.target == 'rlt':
                os.kill(p.pid, sc.sig)
            elif sc.target == 'group':
                os.killpg(p.pid, sc.sig)
            else:
                pid = _pid_of(sc.target, marker)
                assert pid is not None, f'{sc.target} is not running'
                os.kill(pid, sc.sig)
            if k + 1 < sc.times:
                time.sleep(0.3)
        if sc.target == 'rlt' and sc.sig == signal.SIGKILL:
            p.wait(timeout=30)
        else:
            p.wait(timeout=150)
        o.t_exit = time.monotonic()  # rlt has exited: it released its domain before (its nodes had exited)
        o.code = p.returncode
        # every process of the run ends: the nodes when their supervisor dies, too
        end = time.monotonic() + 60
        while _procs(marker) and time.monotonic() < end:
            time.sleep(0.1)
        if sc.target == 'rlt' and sc.sig == signal.SIGKILL:
            o.t_exit = time.monotonic()  # its orphaned nodes used the domain (their ports) until they had gone
            o.t_release = 0.0  # the kernel dropped the lock at the kill; the span is the orphans'
        o.left = sorted(_procs(marker).values())
        o.shm = _own_shm(out, shm0)
        if sc.target == 'rlt' and sc.sig == signal.SIGKILL:
            r = rlt('report', str(out / 'bags' / 'rlt'), '--out', str(out / 'report-after-kill'))
            o.report_code, o.report_err = r.returncode, r.stderr
    except Exception as exc:  # noqa: BLE001 - recorded, asserted by the scenario's test
        o.error = f'{type(exc).__name__}: {exc}'
        for pid in _procs(marker):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        reader.join(timeout=10)
        noted.set()
        noting.join()
        o.stderr = ''.join(err_buf)
        o.wall_s = time.monotonic() - t0
    return o


SHM: dict[str, set[str]] = {}  # /dev/shm files the scenarios' processes used, and those left after all of them


@pytest.fixture(scope='module')
def outcomes(request, tmp_path_factory) -> dict[str, Outcome]:
    base = tmp_path_factory.mktemp('kill')
    done: dict[str, Outcome] = {}
    selected = {getattr(item, 'callspec', None) and item.callspec.id for item in request.session.items}
    wanted = [s for s in SCENARIOS if s.id in selected] or SCENARIOS
    # Accelerated runs three at a time, then real-time ones four at a time (never beside accelerated ones,
    # which take every core they can; a real-time run waits on its clock most of the time).
    for clock, workers in (('accelerated', 3), ('realtime', 4)):
        batch = [s for s in wanted if s.clock == clock]
        with ThreadPoolExecutor(max_workers=workers) as pool:
            for sc, o in zip(batch, pool.map(lambda s: _execute(s, base), batch)):
                done[sc.id] = o
    SHM['used'] = set().union(*(o.used_shm for o in done.values()))
    SHM['left'] = _shm_left(SHM['used'])
    return done


def test_nothing_is_left_in_dev_shm(outcomes):
    """Once every run has ended, no shared-memory file any of them made is left (each rlt removes what its
    processes used and no live process still uses; the last run out removes the host's shared ports)."""
    assert SHM['used'] and not SHM['left'], sorted(SHM['left'])  # the runs used shared memory; none of it is left


def _messages(bag: BagSource, topics: set[str]) -> list:
    return [(t, m) for t, _ts, m in bag.messages(topics)]


def _expected_code(sc: Scenario) -> int:
    if sc.target == 'operator':
        return 1  # the test was aborted, by the operator
    if sc.target in ('rlt', 'group'):
        return -9 if sc.sig == signal.SIGKILL else 130
    return 1


def _expected_cause(sc: Scenario) -> str:
    if sc.target == 'operator':
        return 'operator stop (rlt/stop)'
    name = signal.Signals(sc.sig).name
    if sc.target == 'rlt' and sc.sig == signal.SIGKILL:
        return f'stopped by {ORPHANED}'  # each process's own stop when its supervisor died
    if sc.target in ('rlt', 'group'):
        return f'stopped by {name}'
    if sc.sig == signal.SIGKILL:
        return f'{sc.target} exited with code -9'
    return f'{sc.target} stopped by {name}'


@pytest.mark.parametrize('sc', SCENARIOS, ids=[s.id for s in SCENARIOS])
def test_the_run_stops_cleanly(outcomes, sc):
    o = outcomes[sc.id]
    assert not o.error, f'{o.error}\n{o.stderr}'
    assert o.code == _expected_code(sc), o.stderr
    assert 'Traceback' not in o.stderr, o.stderr
    assert not o.left, f'left running: {o.left}'
    assert not o.shm, f'left in /dev/shm: {o.shm}'
    for log in (o.out / 'logs').glob('*.log'):
        text = log.read_text(errors='replace')
        assert 'Traceback' not in text and 'terminate called' not in text, f'{log}:\n{text[-3000:]}'

    bag_dir = o.out / 'bags' / 'rlt'
    bag = BagSource(bag_dir)
    assert not bag.damage, bag.damage
    recorder_killed = sc.target == 'recorder_node' and sc.sig == signal.SIGKILL
    acc = bag.recording_account()
    if recorder_killed:
        assert acc is None and bag.truncated  # read up to its last flushed chunk
    else:
        # The account is true: per topic, what it says is in the bag is in the bag; nothing announced is lost.
        assert acc is not None, bag.truncated
        held: dict[str, int] = {}
        for t, _ts, _m in bag.messages(set(acc['topics'])):
            held[t] = held.get(t, 0) + 1
        for t, v in acc['topics'].items():
            assert v['recorded'] == held.get(t, 0), (t, v, held.get(t))
        lossy = {t: (v['recorded'], v['published']) for t, v in acc['topics'].items()
                 if v['published'] is not None and v['lost'] and not v['best_effort']}
        assert acc['lost_messages'] == 0 and acc['lossless'], (lossy, acc)
        assert not acc['foreign_messages'] and not acc['dropped_by_nodes']
        # What ended the recording: the signal, when the recorder had one; else the nodes' own ends.
        signalled = sc.target in ('group', 'recorder_node') or (sc.target == 'rlt' and sc.sig == signal.SIGKILL)
        want = ORPHANED if sc.sig == signal.SIGKILL else signal.Signals(sc.sig).name if sc.sig else ''
        ended = ('test ended', 'graph ended')
        assert acc['stopped_by'] in ((want,) + ended if sc.when == 'end' else (want,) if signalled else ended), acc

    cause = _expected_cause(sc)
    statuses = [m for _t, m in _messages(bag, {'/rlt/status'})]
    aborted = [f'{m.source}: {m.message}' for m in statuses if m.state == 4]
    if sc.when == 'end':
        # At the very end the test may have finished just before the signal: then every node says so.
        finished = {m.source for m in statuses if m.state == 3}
        assert aborted or {'numerical_node', 'restart_node', 'actuator_node'} <= finished, aborted
    elif recorder_killed:
        # The record ends with the recorder; the monitor saw the death and stopped the test.
        assert 'recorder_node exited with code -9' in o.stderr, o.stderr
    else:
        assert any(cause in a for a in aborted), (cause, aborted)

    # The return to rest is recorded and ends at d_0 at rest. What was played is what was measured (the
    # stream may have sent blocks ahead that the actuator never played once it aborted).
    streams = _messages(bag, {'/rlt/setpoints', '/rlt/abort_setpoints', '/rlt/measurements',
                              '/rlt/abort_measurements'})
    sent = {(t.replace('setpoints', 'measurements'), int(m.sample_index)): m for t, m in streams
            if t.endswith('setpoints')}
    played = [(int(m.sample_index) + int(m.sample_count), t, m) for t, m in streams
              if t.endswith('measurements') and len(m.displacement)]
    abort_sp = [m for t, m in streams if t == '/rlt/abort_setpoints']
    if sc.target == 'controller_emulator':
        # The controller is gone: the bridge lost it and the test stopped (its own return dies with it).
        assert any('controller' in a and ('silent' in a or 'did not answer' in a or 'lost' in a) for a in aborted) \
            or any('controller_emulator exited with code -9' in a for a in aborted), aborted
    elif sc.target == 'actuator_node' and sc.sig == signal.SIGKILL:
        # The bridge is gone: the controller returned the specimen to rest on its own.
        log = (o.out / 'logs' / 'rlt-controller_emulator.log').read_text()
        assert 'abort: no datagram from the bridge' in log and '1 aborts' in log, log
    elif recorder_killed:
        # The return to rest happened after the record ended: the monitor saw the actuator say so.
        # (its own abort, or the end of the restart node's streamed return: its last status either way)
        info = json.loads((o.out / 'metrics.json').read_text())['runs']['rlt']
        last = info['final_status'].get('actuator_node', '')
        assert 'returned to the initial state and at rest' in last, (last, info['aborts'])
    elif played:
        _end, topic, final = max(played, key=lambda x: x[0])
        command = sent[(topic, int(final.sample_index))].command
        assert float(command[-1]) == 0.0, (topic, final.sample_index, command[-1])  # d_0, exactly
        # Held 0.2 s at d_0 after the bounded return (the actuator's zeta wn = 80 1/s: e^-16 of its lag is
        # left), or the test's own end, a hold of a reset duration: at rest to well within a micrometre.
        assert abs(final.displacement[-1]) < 1e-6 and abs(final.velocity[-1]) < 1e-4, (
            topic, final.displacement[-1], final.velocity[-1])
        # The stop is in the record: the actuator's return on the abort topics, the restart node's in the
        # stream followed by the test's end block at d_0.
        ends = [m for (t, _i), m in sent.items() if t == '/rlt/measurements' and m.end_of_test]
        assert abort_sp or ends, 'no return to rest in the record'

    # Results from what was recorded.
    if sc.target == 'rlt' and sc.sig == signal.SIGKILL:
        assert o.report_code == 0, o.report_err
        m = json.loads((o.out / 'report-after-kill' / 'metrics.json').read_text())['runs']['rlt']
        assert m['ended'] == 'aborted' and cause in m['stop'], m['stop']
    else:
        metrics = json.loads((o.out / 'metrics.json').read_text())
        assert metrics['interrupted'] == (signal.Signals(sc.sig).name if sc.target in ('rlt', 'group') else '')
        assert (o.out / 'histories' / 'rlt.csv').is_file() and (o.out / 'report' / 'report.html').is_file()
        rep = json.loads((o.out / 'report' / 'metrics.json').read_text())['runs']['rlt']
        assert rep['ended'] in (('aborted', 'finished') if sc.when == 'end' else
                                ('truncated',) if recorder_killed else ('aborted',)), rep['stop']
    if recorder_killed:
        # The test did not go on unrecorded: it stopped within the stream's pacing window of the record's end.
        rep = json.loads((o.out / 'report' / 'metrics.json').read_text())['runs']['rlt']
        hist = np.genfromtxt(o.out / 'histories' / 'rlt.csv', delimiter=',', names=True)
        monitor_last = int(np.flatnonzero(np.isfinite(hist['force']))[-1])
        done = rep['completed_steps']
        if sc.clock == 'accelerated':
            # The stream waits once 128 blocks are unrecorded (3 blocks a cycle here: 43 cycles); the recorder
            # counts a block when it is in the chunk being filled, and a SIGKILL loses that chunk: up to 1 MiB,
            # as many cycles as fit (the bag's mean bytes per cycle so far: cycles grow, so this errs high),
            # and the monitor sees the death within 50 ms (a few cycles).
            per_cycle = sum(f.stat().st_size for f in (o.out / 'bags' / 'rlt').glob('*.mcap')) / max(done, 1)
            lag = math.ceil(128 / 3) + math.ceil(CHUNK_SIZE / per_cycle) + 5
        else:
            lag = 3  # a cycle lasts 1.4 s and the test stops within the heartbeat timeout
        assert monitor_last - done <= lag, (monitor_last, done, lag)



def test_concurrent_runs_never_shared_a_domain(outcomes):
    """Runs from one shell at the same time (no ROS_DOMAIN_ID set) each took a domain of their own."""
    spans = []
    for sc_id, o in outcomes.items():
        lock = o.out / '.rlt.lock'
        if lock.is_file() and o.t_claim and o.t_exit:
            # the domain is held from the claim rlt reports to its release (seen in /proc/locks), which is before
            # it makes the report and exits; a SIGKILLed rlt's orphaned nodes use it until they have gone
            end = o.t_release or o.t_exit
            spans.append((o.t_claim, end, json.loads(lock.read_text())['domain'], sc_id))
    overlapping = [(a, b) for i, a in enumerate(spans) for b in spans[i + 1:] if a[0] < b[1] and b[0] < a[1]]
    assert overlapping, 'no two runs overlapped in time'
    for a, b in overlapping:
        assert a[2] != b[2], (a, b)
