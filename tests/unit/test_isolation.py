"""Runs kept apart on a shared host, without ROS: host-wide domain locks that look at the ports really in use,
results-folder locks, session ids, and the disk-space estimate of a run's bag."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rlt_bringup import isolation as iso
from rlt_common.errors import ConfigError

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def lockdir(tmp_path, monkeypatch):
    d = tmp_path / 'locks'
    monkeypatch.setenv(iso.LOCK_DIR_ENV, str(d))
    return d


def _hold_in_child(path: Path, owner: dict) -> subprocess.Popen:
    """Another process holding a lock (flock is per open file: a lock of this process would not conflict)."""
    code = ('import fcntl, json, os, sys, time\n'
            f'fd = os.open({str(path)!r}, os.O_RDWR | os.O_CREAT, 0o666)\n'
            'fcntl.flock(fd, fcntl.LOCK_EX)\n'
            f'os.write(fd, json.dumps({owner!r}).encode())\n'
            'print("held", flush=True)\n'
            'time.sleep(60)\n')
    p = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == 'held'
    return p


def test_an_explicit_domain_held_by_another_run_is_refused_naming_it(lockdir):
    lockdir.mkdir()
    # A domain whose ports nobody binds (this test session's own domain, say, has participants in it).
    free = iso.claim_domain(None, {'pid': os.getpid()})
    d = free.domain
    free.release()
    owner = {'command': 'run', 'case': 'paper-simulation', 'runs': 'rlt', 'pid': 4242, 'out': '/data/a',
             'started': time.time()}
    p = _hold_in_child(lockdir / f'domain-{d}.lock', owner)
    try:
        with pytest.raises(ConfigError, match=rf"^ROS_DOMAIN_ID: {d}: in use by rlt run paper-simulation \(run rlt, "
                                              r"pid 4242, results /data/a, since \d\d:\d\d:\d\d\)$"):
            iso.claim_domain(d, {'pid': os.getpid()})
        # An automatic pick goes around it, and around the domains whose ports are bound.
        claims = [iso.claim_domain(None, {'pid': os.getpid()}) for _ in range(3)]
        assert len({c.domain for c in claims}) == 3 and d not in {c.domain for c in claims}
        for c in claims:
            c.release()
    finally:
        p.kill()
        p.wait()
    # Released by the kernel when its holder dies: free again.
    iso.claim_domain(d, {'pid': os.getpid()}).release()


def test_a_domain_whose_ports_another_process_binds_is_refused_and_skipped(lockdir):
    free = iso.claim_domain(None, {'pid': os.getpid()})
    d = free.domain
    free.release()
    code = ('import socket, time\n'
            's = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n'
            f's.bind(("127.0.0.1", {iso.domain_ports(d).start + 10}))\n'
            'print("bound", flush=True)\n'
            'time.sleep(60)\n')
    p = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == 'bound'
        assert iso.domain_in_use(d)
        with pytest.raises(ConfigError, match=rf'^ROS_DOMAIN_ID: {d}: in use by another ROS 2 process on this host: '
                                              rf'pid {p.pid} \(.*python.*\)$'):
            iso.claim_domain(d, {'pid': os.getpid()})
        c = iso.claim_domain(None, {'pid': os.getpid()})
        assert c.domain != d
        c.release()
    finally:
        p.kill()
        p.wait()


def test_a_results_folder_is_locked_while_a_run_writes_it(lockdir, tmp_path):
    out = tmp_path / 'out'
    out.mkdir()
    p = _hold_in_child(out / '.rlt.lock', {'command': 'run', 'case': 'c', 'runs': 'rlt', 'pid': 99, 'out': str(out),
                                          'started': 0})
    try:
        with pytest.raises(ConfigError, match=rf'^{out}: results folder in use by rlt run c \(run rlt, pid 99'):
            iso.lock_results(out, {})
    finally:
        p.kill()
        p.wait()
    lock = iso.lock_results(out, {'pid': os.getpid()})
    lock.update({'pid': os.getpid(), 'domain': 5})
    assert json.loads((out / '.rlt.lock').read_text()) == {'pid': os.getpid(), 'domain': 5}
    lock.release()


def test_live_runs_are_found_without_disturbing_them(lockdir):
    lockdir.mkdir()
    p = _hold_in_child(lockdir / 'domain-9.lock', {'case': 'x', 'out': '/o'})
    try:
        (lockdir / 'domain-10.lock').write_text('{"case": "stale"}')  # a run that ended: its lock is free
        (lockdir / 'domain-junk.lock').write_text('garbage')
        runs = iso.live_runs()
        assert runs == [{'case': 'x', 'out': '/o', 'domain': 9}]
    finally:
        p.kill()
        p.wait()


def test_sessions_are_random_positive_int64():
    s = {iso.new_session() for _ in range(1000)}
    assert len(s) == 1000 and all(0 < x < 2**63 for x in s)


def test_the_bag_estimate_counts_every_streamed_sample():
    """RLT cycle i streams 10 i + 1 load samples and a 1-s reset (1000 samples), 32 bytes each in the bag;
    the estimate holds them and the per-message overheads, and grows as N^2 (the e2e recording test compares
    it with a real bag)."""
    from rlt_bringup.budget import BYTES_PER_SAMPLE, FIXED_BYTES, estimate_bag_bytes
    from rlt_bringup.case import load_case
    case = load_case('paper-simulation')
    for n in (100, 400):
        est = estimate_bag_bytes(case.run_config('rlt', duration=n * 0.01))
        samples = 10 * n * (n + 1) // 2 + n + n * 1000
        assert BYTES_PER_SAMPLE * samples + FIXED_BYTES < est < 1.3 * BYTES_PER_SAMPLE * samples + FIXED_BYTES
    rtht = estimate_bag_bytes(case.run_config('rtht', duration=4.0))
    assert BYTES_PER_SAMPLE * 4001 + FIXED_BYTES < rtht < FIXED_BYTES + 2e6
    sq = estimate_bag_bytes(case.run_config('rlt', duration=4.0), 'sqlite3')
    assert sq > estimate_bag_bytes(case.run_config('rlt', duration=4.0))
