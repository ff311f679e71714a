"""Resuming a run from its bag (issue 13 of the brief, #17 here), end to end through the graph.

A short accelerated run of the paper case (100 steps) is stopped at a random point (fixed seeds) in every way an operator
or the host stops one: SIGKILL of each node, of the recorder and of ``rlt``; SIGKILL of every process at once
(the power cut: the bag ends mid-chunk, without its metadata); SIGINT; ``rlt stop``. After each, ``rlt resume``
completes the test, and the whole test's per-step history equals the uninterrupted run's bit for bit; the report
reads the segments as one run and marks the interruption, and the lab time lost is at most the cycle that was
running. Bad input to ``rlt resume`` is one line, and nothing is written into the folder.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from rlt_bringup.processes import ShmJanitor
from rlt_cli import CASE, RLT, LiveSteps, live_domain, node_pid, procs, rlt, run_env, total_steps

pytestmark = pytest.mark.slow

RUN = ['run', 'paper-simulation', '--method', 'rlt', '--duration', '1', '--quiet']  # 100 steps: bag 5 MB
EXE = {'numerical_node': 'rlt_numerical/numerical_node', 'restart_node': 'rlt_restart_module/restart_node',
       'actuator_node': 'rlt_actuator_sim/actuator_node', 'recorder_node': 'rlt_recorder/recorder_node'}
#: History columns compared (the CSV rlt writes): every per-step figure of the test.
COLUMNS = ('target', 'force', 'measured_displacement', 'measured_velocity', 'attempts', 'repeatability_error',
           'flagged', 'force_test_time')


#: Real time: ten cycles of a 1.4-s period (as the kill matrix's real-time runs).
REALTIME = ('--clock', 'realtime', '--duration', '0.1', '--set', 'restart_node.cycle_period=1.4',
            '--set', 'restart_node.reset_duration=1.2', '--set', 'restart_node.stream_lead=1.0',
            '--set', 'restart_node.hold_lead=1.0', '--set', 'actuator_node.buffer_depth=1.2')
#: The kinds of run a cut is made in: the rlt run's arguments; the size of bag to cut within (bytes), for a cut
#: whose bag keeps only what its recorder had written (a power cut, the recorder's SIGKILL); the accepted steps to
#: cut within, for the others (their recorder finalises the bag with all it has heard).
KINDS = {'paper': (tuple(RUN), (8e5, 2.5e6), (20, 60)),  # of 5 MB; the file lags the record by up to a 1-MiB chunk
         # 200 steps cut early: its continuation lasts long enough (5 s, quiet host) to be cut in turn (a 100-step
         # one's lasts 1.3 s: a loaded host once saw it end before the kill)
         'early': (('run', 'paper-simulation', '--method', 'rlt', '--duration', '2', '--quiet'), (6e5, 1.5e6),
                   (20, 60)),
         'udp': ((*RUN, '--backend', 'udp'), (8e5, 2.5e6), (20, 60)),  # through the UDP bridge to the emulator
         'opensees': (('run', 'frame-opensees-nonlinear', '--method', 'rlt', '--duration', '1.5', '--quiet'),
                      (5e5, 1.5e6), (20, 90)),
         'realtime': (('run', 'paper-simulation', '--method', 'rlt', '--quiet', *REALTIME), (0, 0), (3, 7))}
#: The cuts that end the recorder without its finalisation: cut by the bag's size, in 200-step runs ('early').
#: The recorder is niced: beside a CPU hog its file lagged so far that a 100-step test had ended (its 100 steps
#: take 0.4 s on a quiet host) before the file held the drawn 2.17 MB, and there was nothing left to resume.
#: The stops that travel (a SIGINT to rlt, rlt stop) are made in 200-step runs too: beside the hog, with the host's
#: load at 15, a SIGINT at step 20-60 took effect only after the 100th step.
BY_SIZE = ('power', 'recorder_node')


@dataclass(frozen=True)
class Cut:
    name: str
    target: str  # a node, rlt, power (every process at once), operator (rlt stop), int (SIGINT to rlt)
    seed: int
    kind: str = 'paper'


CUTS = [Cut('kill-numerical', 'numerical_node', 1), Cut('kill-restart', 'restart_node', 2),
        Cut('kill-actuator', 'actuator_node', 3), Cut('kill-recorder', 'recorder_node', 4, 'early'),
        Cut('kill-rlt', 'rlt', 5), Cut('power-cut', 'power', 6, 'early'), Cut('sigint', 'int', 7, 'early'),
        Cut('rlt-stop', 'operator', 8, 'early'), Cut('udp-kill-bridge', 'actuator_node', 9, 'udp'),
        Cut('opensees-kill-restart', 'restart_node', 10, 'opensees'),
        Cut('twice', 'numerical_node', 13, 'early')]  # and its resume stopped in turn (SIGKILL of the restart node)
REALTIME_CUTS = [Cut('realtime-rlt-stop', 'operator', 11, 'realtime'),
                 Cut('realtime-kill-numerical', 'numerical_node', 12, 'realtime')]


def _history(out: Path) -> np.ndarray:
    return np.genfromtxt(out / 'histories' / 'rlt.csv', delimiter=',', names=True)


def _start(args: list[str] | tuple[str, ...], out: Path, mcap: Path | None = None, size: float = 0.0,
           new_session: bool = False) -> subprocess.Popen:
    """``rlt ARGS --out OUT`` started, returned once its bag ``mcap`` (if given) holds ``size`` bytes."""
    p = subprocess.Popen([str(RLT), *args, '--out', str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, start_new_session=new_session, env=run_env())
    deadline = time.monotonic() + 120
    while mcap is not None and not (mcap.exists() and mcap.stat().st_size > size):
        assert p.poll() is None and time.monotonic() < deadline, f'{args}: did not get that far: {p.communicate()}'
        time.sleep(0.005)
    return p


def _tree(out: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(out)): (p.stat().st_size, p.stat().st_mtime_ns) for p in out.rglob('*')}


@dataclass
class Stopped:
    out: Path
    code: int | None
    stderr: str
    resume: subprocess.CompletedProcess | None = None
    error: str = ''


def _stop(cut: Cut, base: Path) -> Stopped:
    """Run, stop at the cut's point, wait until every process of the run has gone."""
    out = base / cut.name
    rng = np.random.default_rng(cut.seed)
    args, (lo, hi), (first, last) = KINDS[cut.kind]
    size = int(rng.uniform(lo, hi))  # bytes of bag: a random point of the run (the paper's 100 steps: 5 MB)
    p = _start(args, out, new_session=True)
    marker = str(out)
    try:
        deadline = time.monotonic() + 120
        if cut.target == 'operator':
            while '"domain"' not in ((out / '.rlt.lock').read_text() if (out / '.rlt.lock').is_file() else ''):
                assert p.poll() is None and time.monotonic() < deadline, 'no domain claimed'
                time.sleep(0.01)
            after = int(rng.integers(3, 7)) if cut.kind == 'realtime' else int(rng.integers(20, 50))
            r = rlt('stop', '--out', str(out), '--after-step', str(after), '--timeout', '60', timeout=150)
            assert r.returncode == 0, r.stderr
        else:
            mcap = out / 'bags' / 'rlt' / 'rlt.mcap'
            if cut.kind == 'realtime':  # a random cycle of ten: the test's own forces say where it is
                want = int(rng.integers(first, last))
                while _steps_done(out) < want:  # a read of the bag so far: chunks come every second anyway
                    assert p.poll() is None and time.monotonic() < deadline, 'the run did not get that far'
                    time.sleep(0.25)
            elif cut.target in BY_SIZE:
                # the bag's size draws the point; the test's progress, heard live, bounds it: past LATE_CUT of the
                # steps the cut comes once the file holds a chunk (a resume starts from a bag)
                with LiveSteps(live_domain(out, p)) as live:
                    late = int(LATE_CUT * total_steps(out))
                    while not (mcap.exists() and mcap.stat().st_size > (size if live.step < late else FIRST_CHUNK)):
                        assert p.poll() is None and time.monotonic() < deadline, 'the run did not get that far'
                        time.sleep(0.005)
            else:  # a random accepted step, heard live: the recorder hears the rest and finalises the bag
                want = int(rng.integers(first, last))
                pid, sig = ((p.pid, signal.SIGKILL) if cut.target == 'rlt' else (p.pid, signal.SIGINT)
                            if cut.target == 'int' else (node_pid(EXE[cut.target], marker, p), signal.SIGKILL))
                with LiveSteps(live_domain(out, p), fire=(want, sig, pid, 1)) as live:
                    live.wait_fired(p, 120)
            if cut.target == 'power':
                janitor = ShmJanitor(every=0.0)
                janitor.note(list(procs(marker)))
                os.killpg(p.pid, signal.SIGKILL)
            elif cut.target == 'recorder_node':
                os.kill(next(pid for pid, cmd in procs(marker).items() if EXE[cut.target] in cmd), signal.SIGKILL)
            elif cut.kind == 'realtime':
                pid = next(pid for pid, cmd in procs(marker).items() if EXE[cut.target] in cmd)
                os.kill(pid, signal.SIGKILL)
        _out, err = p.communicate(timeout=150)
        end = time.monotonic() + 60
        while procs(marker) and time.monotonic() < end:
            time.sleep(0.1)
        assert not procs(marker), f'left running: {procs(marker)}'
        if cut.target == 'power':  # the power is back: /dev/shm is empty after a reboot (nobody was left to clean)
            janitor.clean()
        return Stopped(out, p.returncode, err)
    except Exception as exc:  # noqa: BLE001 - recorded, asserted by the cut's test
        for pid in procs(marker):
            os.kill(pid, signal.SIGKILL)
        return Stopped(out, p.poll(), '', error=f'{type(exc).__name__}: {exc}')


#: The fraction of a test's steps by which a cut is made whatever its bag's size; the bag's least size then (bytes).
LATE_CUT = 0.75
FIRST_CHUNK = 6e5
#: The continuation of 'twice' is cut once this many of its steps have been heard.
CONTINUATION_STEPS = 15


def _stop_and_resume(cut: Cut, base: Path) -> Stopped:
    st = _stop(cut, base)
    if not st.error and cut.name == 'twice':
        st.error = _stop_resume(st.out)
    if not st.error:
        st.resume = rlt('resume', str(st.out), '--quiet', timeout=240)
    return st


def _stop_resume(out: Path) -> str:
    """Resume ``out`` and SIGKILL that continuation's restart node once its bag segment is under way."""
    p = subprocess.Popen([str(RLT), 'resume', str(out), '--quiet'], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=run_env())
    deadline = time.monotonic() + 120
    with LiveSteps(live_domain(out, p)) as live:  # the continuation's own domain
        while live.heard < CONTINUATION_STEPS:
            if p.poll() is not None or time.monotonic() > deadline:
                return f'the first resume ended before it was stopped: {p.communicate()[1][-2000:]}'
            time.sleep(0.002)
    pid = next(pid for pid, cmd in procs(str(out)).items() if EXE['restart_node'] in cmd)
    os.kill(pid, signal.SIGKILL)
    _out, err = p.communicate(timeout=150)
    end = time.monotonic() + 60
    while procs(str(out)) and time.monotonic() < end:
        time.sleep(0.1)
    return '' if p.returncode == 1 and 'to go on: rlt resume' in err else f'exit {p.returncode}: {err[-2000:]}'



def _steps_done(out: Path) -> int:
    """Steps accepted so far in a running run, from its bag (a real-time run's chunks are written every second)."""
    from rlt_analysis.bag import BagSource
    try:
        return max((int(m.step) for _t, _ts, m in BagSource(out / 'bags' / 'rlt').messages({'/rlt/restoring_force'})),
                   default=0)
    except Exception:  # noqa: BLE001 - a bag being written, not yet a bag of the graph
        return 0


def _references(base: Path, kinds: list[str]) -> dict[str, Path]:
    def one(kind: str) -> Path:
        out = base / kind
        r = rlt(*KINDS[kind][0], '--out', str(out))
        assert r.returncode == 0, r.stderr
        return out
    with ThreadPoolExecutor(max_workers=3) as pool:
        return dict(zip(kinds, pool.map(one, kinds)))


@pytest.fixture(scope='module')
def references(tmp_path_factory) -> dict[str, Path]:
    return _references(tmp_path_factory.mktemp('reference'), ['paper', 'udp', 'opensees', 'early'])


@pytest.fixture(scope='module')
def reference(references) -> Path:
    return references['paper']


@pytest.fixture(scope='module')
def resumed(references, tmp_path_factory) -> dict[str, Stopped]:
    base = tmp_path_factory.mktemp('resume')
    with ThreadPoolExecutor(max_workers=3) as pool:
        return dict(zip((c.name for c in CUTS), pool.map(lambda c: _stop_and_resume(c, base), CUTS)))


@pytest.fixture(scope='module')
def resumed_realtime(resumed, tmp_path_factory) -> tuple[Path, dict[str, Stopped]]:
    """After the accelerated runs (which take every core): the real-time reference and cuts side by side."""
    base = tmp_path_factory.mktemp('realtime')
    with ThreadPoolExecutor(max_workers=3) as pool:
        ref = pool.submit(_references, base, ['realtime'])
        cuts = dict(zip((c.name for c in REALTIME_CUTS),
                        pool.map(lambda c: _stop_and_resume(c, base), REALTIME_CUTS)))
        return ref.result()['realtime'], cuts


@pytest.mark.parametrize('cut', CUTS, ids=[c.name for c in CUTS])
def test_a_stopped_run_resumes_to_the_uninterrupted_result(references, resumed, cut):
    st, reference = resumed[cut.name], references[cut.kind]
    assert not st.error, st.error
    assert st.resume is not None and st.resume.returncode == 0, st.resume.stderr if st.resume else ''
    said = st.resume.stderr
    assert 'Traceback' not in said and 'resuming after step' in said, said
    full, got = _history(reference), _history(st.out)
    for col in COLUMNS:
        assert np.array_equal(full[col], got[col], equal_nan=True), (col, np.flatnonzero(full[col] != got[col])[:5])
    # and so is the file, to the last digit of every float (repr)
    assert (st.out / 'histories' / 'rlt.csv').read_bytes() == (reference / 'histories' / 'rlt.csv').read_bytes()
    rep = json.loads((st.out / 'report' / 'metrics.json').read_text())
    run = rep['runs']['rlt']
    total = len(full) - 1
    assert run['ended'] == 'finished' and run['completed_steps'] == total, run['stop']
    assert [s['segment'] for s in run['segments']] == ([1, 2, 3] if cut.name == 'twice' else [1, 2])
    it = run['interruptions'][-1]
    ref = json.loads((reference / 'report' / 'metrics.json').read_text())
    assert rep['comparisons'] == ref['comparisons']  # the whole test's figures are the uninterrupted one's
    # Lab time lost: what was played after the point, at most the cycle that was running (the fixed restart
    # period, or its load of the history so far, its reset and its wait) and the stop: the bounded return to
    # rest and the hold at d_0 that ends a test (each within a reset's time here).
    cfg = json.loads((st.out / 'params' / 'rlt.run_config.json').read_text())['parameters']['restart_node']
    i = it['resumed_after_step']
    n = round(cfg['dt'] / cfg['sample_period'])
    cycle = max(cfg['cycle_period'], (n * (i + 1) + 1) * cfg['sample_period'] + cfg['reset_duration'] + 1.0) \
        + 2 * cfg['reset_duration']
    assert 0 <= it['lab_time_lost_s'] <= cycle, (it, cycle)
    assert it['cause'], it


@pytest.mark.parametrize('cut', REALTIME_CUTS, ids=[c.name for c in REALTIME_CUTS])
def test_a_real_time_run_resumes_to_the_uninterrupted_result(resumed_realtime, cut):
    """In real time the stream's timing is the host's: the histories agree to 1e-9 relative (the judgment's
    decisions, hence the attempts, exactly), as the graph and the offline runner do."""
    reference, cuts = resumed_realtime
    st = cuts[cut.name]
    assert not st.error, st.error
    assert st.resume is not None and st.resume.returncode == 0, st.resume.stderr if st.resume else ''
    full, got = _history(reference), _history(st.out)
    for col in ('target', 'force', 'measured_displacement', 'measured_velocity'):
        scale = np.nanmax(np.abs(full[col]))
        assert np.allclose(got[col], full[col], rtol=1e-9, atol=1e-9 * scale, equal_nan=True), col
    assert np.array_equal(full['attempts'], got['attempts'])
    run = json.loads((st.out / 'report' / 'metrics.json').read_text())['runs']['rlt']
    assert run['ended'] == 'finished' and len(run['interruptions']) == 1, run['stop']


def test_the_stopped_run_says_how_to_go_on(resumed):
    st = resumed['sigint']
    assert st.code == 130 and f'to go on: rlt resume {st.out} --run rlt' in st.stderr, st.stderr


def test_bad_input_to_resume_is_one_line_and_writes_nothing(reference, resumed, tmp_path):
    cases = []
    empty = tmp_path / 'empty'
    empty.mkdir()
    cases.append((['resume', str(empty)], 'not a results folder', empty))
    cases.append((['resume', str(tmp_path / 'nowhere')], 'not a folder', None))
    cases.append((['resume', str(reference)], 'finished (100/100 steps)', reference))
    st = resumed['kill-restart']
    cases.append((['resume', str(st.out), '--run', 'rtht'], "no run 'rtht'", None))
    # a bag cut inside its first chunk (1 kB of it: the header and a part of the chunk): no message is left in it
    early = tmp_path / 'early'
    shutil.copytree(st.out, early)
    shutil.rmtree(early / 'bags' / 'rlt.2')
    mcap = early / 'bags' / 'rlt' / 'rlt.mcap'
    mcap.write_bytes(mcap.read_bytes()[:1024])
    (early / 'bags' / 'rlt' / 'metadata.yaml').unlink()
    cases.append((['resume', str(early)], ('no /rlt/ topics: not a bag of the RTHT-RLT graph',  # as cut
                                           'no step was accepted in the record'), early))
    # a run stopped before its first step: its bag has the graph's statuses and no accepted step
    never = tmp_path / 'never'
    p = _start(RUN, never)
    deadline = time.monotonic() + 60
    while not any('rlt_actuator_sim/actuator_node' in c for c in procs(str(never)).values()):
        assert p.poll() is None and time.monotonic() < deadline, p.communicate()
        time.sleep(0.01)
    p.send_signal(signal.SIGINT)
    p.communicate(timeout=120)
    if (never / 'bags' / 'rlt').is_dir():
        cases.append((['resume', str(never)], 'no step was accepted in the record', never))
    garbage = tmp_path / 'garbage'
    (garbage / 'bags' / 'rlt').mkdir(parents=True)
    (garbage / 'bags' / 'rlt' / 'rlt.mcap').write_bytes(os.urandom(5000))
    cases.append((['resume', str(garbage)], str(garbage / 'bags' / 'rlt'), garbage))
    for args, want, folder in cases:
        before = _tree(folder) if folder else None
        r = rlt(*args)
        lines = r.stderr.strip().splitlines()
        wants = want if isinstance(want, tuple) else (want,)
        assert r.returncode == 2 and len(lines) == 1 and any(w in lines[0] for w in wants), (args, r.stderr)
        if folder is not None:
            assert _tree(folder) == before, args


def test_a_changed_case_is_refused_naming_the_parameter(tmp_path):
    case = tmp_path / 'case.yaml'
    case.write_text(CASE.read_text())
    out = tmp_path / 'run'
    p = _start(['run', str(case), '--method', 'rlt', '--duration', '1', '--quiet'], out,
               out / 'bags' / 'rlt' / 'rlt.mcap', 1e6)
    p.send_signal(signal.SIGINT)
    p.communicate(timeout=120)
    assert p.returncode == 130
    text = case.read_text()
    assert 'damper_coefficient' in text
    import yaml
    doc = yaml.safe_load(text)
    doc['nodes']['actuator_node']['ros__parameters']['damper_coefficient'] *= 1.1
    case.write_text(yaml.safe_dump(doc))
    before = _tree(out)
    r = rlt('resume', str(out))
    assert r.returncode == 2 and 'actuator_node.damper_coefficient' in r.stderr and 'case changed' in r.stderr, \
        r.stderr
    r = rlt('resume', str(out), '--allow-change', 'actuator_node.damper_coefficient')
    assert r.returncode == 2 and 'not a parameter a resume may change' in r.stderr, r.stderr
    r = rlt('resume', str(out), '--set', 'restart_node.stream_window=8')
    assert r.returncode == 2 and '--allow-change restart_node.stream_window' in r.stderr, r.stderr
    assert _tree(out) == before


def test_rlt_report_reads_the_segments_as_one_run(references, resumed, tmp_path):
    st = resumed['twice']
    bags = sorted((st.out / 'bags').iterdir())
    assert [b.name for b in bags] == ['rlt', 'rlt.2', 'rlt.3']
    r = rlt('report', *map(str, bags), '--out', str(tmp_path / 'rep'))
    assert r.returncode == 0, r.stderr
    rep = json.loads((tmp_path / 'rep' / 'metrics.json').read_text())
    ref = json.loads((references['early'] / 'report' / 'metrics.json').read_text())
    assert list(rep['runs']) == ['rlt'] and rep['comparisons'] == ref['comparisons']
    run = rep['runs']['rlt']
    assert run['ended'] == 'finished' and len(run['interruptions']) == 2, run['stop']
    assert run['timing']['test_duration_s'] == ref['runs']['rlt']['timing']['test_duration_s']


def test_resuming_one_run_of_a_folder_keeps_the_others_results(tmp_path):
    """rlt run CASE (every run) stopped in its third run: the resume's results hold all three, compared."""
    out = tmp_path / 'all'
    p = _start(['run', 'paper-simulation', '--duration', '1', '--quiet'], out,
               out / 'bags' / 'rlt-window' / 'rlt-window.mcap', 3e5)
    p.send_signal(signal.SIGINT)
    _o, err = p.communicate(timeout=120)
    assert p.returncode == 130 and 'to go on: rlt resume' in err and '--run rlt-window' in err, err
    r = rlt('resume', str(out), '--run', 'rlt-window', '--quiet')
    assert r.returncode == 0, r.stderr
    metrics = json.loads((out / 'metrics.json').read_text())
    assert {'rlt', 'rtht', 'rlt-window'} <= set(metrics['runs'])
    assert {'rlt_vs_rtht', 'rlt-window_vs_rlt', 'rlt-window_vs_reference'} <= set(metrics['comparisons'])
    rep = json.loads((out / 'report' / 'metrics.json').read_text())
    assert rep['runs']['rlt-window']['ended'] == 'finished' and rep['runs']['rlt']['ended'] == 'finished'
    # the windowed run's history is the one a run without the stop gives (offline: the graph's, to rounding)
    full = rlt('offline', 'paper-simulation', '--method', 'rlt-window', '--duration', '1', '--out', str(tmp_path / 'o'))
    assert full.returncode == 0, full.stderr
    a = np.genfromtxt(out / 'histories' / 'rlt-window.csv', delimiter=',', names=True)
    b = np.genfromtxt(tmp_path / 'o' / 'histories' / 'rlt-window.csv', delimiter=',', names=True)
    assert np.allclose(a['force'], b['force'], rtol=1e-9, atol=1e-9 * np.nanmax(np.abs(b['force'])), equal_nan=True)


def test_a_resume_whose_rest_cannot_fit_is_refused_and_writes_nothing(small_disk):
    out = small_disk / 'run'
    p = _start(RUN, out, out / 'bags' / 'rlt' / 'rlt.mcap', 2e6)
    p.send_signal(signal.SIGINT)
    p.communicate(timeout=120)
    assert p.returncode == 130
    free = shutil.disk_usage(small_disk).free
    (small_disk / 'filler').write_bytes(b'\0' * (free - (4 << 20)))  # 4 MB left: the rest of the run needs more
    before = _tree(out)
    r = rlt('resume', str(out))
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and 'of bag, and only' in lines[0], r.stderr
    assert _tree(out) == before
