"""The shared-memory janitor removes what a run's processes left in /dev/shm, and nothing another process still
uses: a Fast DDS port's named mutex is mapped only while it is locked, so the port's segment being in use is
what keeps it (two test workers, or two runs, share the host's ports)."""

import os
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from rlt_bringup.processes import ShmJanitor

SHM = Path('/dev/shm')
HOLDER = '''
import mmap, sys
f = open(sys.argv[1], "r+b")
m = mmap.mmap(f.fileno(), 4096)
print("mapped", flush=True)
sys.stdin.read()
'''


@pytest.fixture
def port():
    """A port's three files (segment, lock, named mutex) under a name no Fast DDS process uses."""
    base = f'fastrtps_rlttest_{uuid.uuid4().hex}'
    files = [SHM / base, SHM / f'{base}_el', SHM / f'sem.{base}_mutex']
    for f in files:
        f.write_bytes(b'\0' * 4096)
    yield files
    for f in files:
        f.unlink(missing_ok=True)


def test_the_files_of_a_port_are_one_object(port):
    assert {ShmJanitor.group(str(f)) for f in port} == {port[0].name}
    assert {ShmJanitor.companions(str(f)) == {str(g) for g in port} for f in port} == {True}


def test_a_port_in_use_elsewhere_keeps_its_mutex_and_is_removed_once_free(port):
    segment, _lock, mutex = port
    holder = subprocess.Popen([sys.executable, '-c', HOLDER, str(segment)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == 'mapped'
        janitor = ShmJanitor(every=0.0)
        janitor.seen = {str(mutex)}  # what a run's process had open for a moment
        assert janitor.clean() == []  # the holder maps the segment: its lock and mutex are its too
        assert all(f.exists() for f in port)
    finally:
        assert holder.stdin is not None
        holder.stdin.close()
        holder.wait(timeout=10)
    deadline = time.monotonic() + 10
    while os.path.exists(f'/proc/{holder.pid}') and time.monotonic() < deadline:
        time.sleep(0.01)
    removed = janitor.clean()
    assert sorted(removed) == sorted(str(f) for f in port)
    assert not any(f.exists() for f in port)
