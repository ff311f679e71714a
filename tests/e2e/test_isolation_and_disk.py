"""Runs on a shared host (issue 7): a results folder and an explicit ROS domain are held by one run at a time,
and the record is never silently incomplete: a bag that cannot fit is refused before anything starts, and a
disk that fills during the test stops it with the specimen at rest, naming the cause."""

import json
import subprocess
import time
from pathlib import Path

from rlt_analysis.bag import BagSource
from rlt_cli import RLT, rlt, run_domain, run_env


def _start(out: Path, *extra: str, env: dict[str, str] | None = None) -> subprocess.Popen:
    return subprocess.Popen([str(RLT), 'run', 'paper-simulation', '--method', 'rlt', '--quiet', '--out', str(out),
                             *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=run_env() if env is None else env)


def _wait_size(path: Path, proc: subprocess.Popen, size: int, timeout: float = 90.0) -> None:
    deadline = time.monotonic() + timeout
    while not (path.exists() and path.stat().st_size > size):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f'{path} did not grow past {size} bytes'
        time.sleep(0.02)


def test_a_second_run_into_a_folder_being_written_is_refused_and_the_first_is_unaffected(tmp_path):
    out = tmp_path / 'shared'
    first = _start(out, '--duration', '4')
    _wait_size(out / 'bags' / 'rlt' / 'rlt.mcap', first, 1_000_000)
    second = rlt('run', 'paper-simulation', '--method', 'rlt', '--duration', '1', '--quiet', '--out', str(out))
    assert second.returncode == 2
    line = second.stderr.strip()
    assert '\n' not in line and line.startswith(f'rlt: error: {out}: results folder in use by rlt run '
                                                'paper-simulation (run rlt, pid ') and f'results {out}' in line
    _, err = first.communicate(timeout=120)
    assert first.returncode == 0, err
    assert BagSource(out / 'bags' / 'rlt').recording_account()['lossless']


def test_an_explicit_domain_in_use_is_refused_naming_the_other_run(tmp_path):
    first = _start(tmp_path / 'a', '--duration', '4')
    domain = run_domain(tmp_path / 'a', first)
    r = rlt('run', 'paper-simulation', '--method', 'rlt', '--duration', '1', '--quiet', '--out', str(tmp_path / 'b'),
            env=run_env(ROS_DOMAIN_ID=str(domain)))
    assert r.returncode == 2
    line = r.stderr.strip()
    assert line.startswith(f'rlt: error: ROS_DOMAIN_ID: {domain}: in use by rlt run paper-simulation (run rlt, pid '
                           f'{first.pid}, results {tmp_path / "a"}'), line
    assert not (tmp_path / 'b' / 'bags').exists()
    _, err = first.communicate(timeout=120)
    assert first.returncode == 0, err
    acc = BagSource(tmp_path / 'a' / 'bags' / 'rlt').recording_account()
    assert acc['lossless'] and not acc['foreign_messages'] and not acc['dropped_by_nodes']
    # Once the first has ended, the domain is free for an explicit run.
    r = rlt('run', 'paper-simulation', '--method', 'rlt', '--duration', '0.1', '--quiet', '--out',
            str(tmp_path / 'c'), env=run_env(ROS_DOMAIN_ID=str(domain)))
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / 'c' / 'metrics.json').read_text())['runs']['rlt']['domain_id'] == domain


def test_rlt_stop_names_what_it_cannot_find(tmp_path):
    r = rlt('stop', '--out', str(tmp_path / 'nothing'), '--timeout', '1')
    assert r.returncode == 2
    assert r.stderr.strip() == f'rlt stop: error: no rlt run writing {tmp_path / "nothing"} is running on this host'


def test_a_bag_that_cannot_fit_is_refused_before_anything_starts(small_disk):
    r = rlt('run', 'paper-simulation', '--method', 'rlt', '--quiet', '--out', str(small_disk / 'out'))
    assert r.returncode == 2
    line = r.stderr.strip()
    assert '\n' not in line and line.startswith(f'rlt: error: {small_disk / "out"}: the bags of this command need '
                                                'about 2.') and 'only' in line and 'are free there' in line, line
    assert not (small_disk / 'out' / 'bags').exists()


def test_a_disk_that_fills_during_the_test_stops_it_at_rest_naming_the_cause(small_disk):
    """The bag fits when the run starts (3 s of record: 16 MB); then the disk fills. The recorder's write fails,
    it says so (the file, the step), the test stops with the specimen at rest, and nothing tracebacks."""
    out = small_disk / 'out'
    p = _start(out, '--duration', '3')
    mcap = out / 'bags' / 'rlt' / 'rlt.mcap'
    _wait_size(mcap, p, 2_000_000)
    filler = small_disk / 'filler'
    with filler.open('wb') as f:
        try:
            while True:
                f.write(b'\0' * (1 << 20))
                f.flush()
        except OSError:
            pass
    _, err = p.communicate(timeout=120)
    assert p.returncode == 1, err
    assert 'Traceback' not in err
    assert 'recorder_node: no space left on device writing ' in err and f'{mcap}' in err, err
    assert 'actuator_node:' in err and 'returned to the initial state and at rest' in err, err
    # The record up to the failure is readable (the recorder could not close it on a full disk).
    filler.unlink()
    bag = BagSource(out / 'bags' / 'rlt')
    steps = [int(m.step) for _t, _ts, m in bag.messages({'/rlt/restoring_force'})]
    assert steps and steps == list(range(1, len(steps) + 1))
    named = int(err.split('no space left on device writing ')[1].split(' at step ')[1].split()[0].rstrip(';'))
    assert abs(named - steps[-1]) <= 60  # the step named is where the record ends, within a chunk and the window
