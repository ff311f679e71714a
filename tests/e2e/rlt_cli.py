"""The rlt command as the end-to-end tests run it."""

import os
import subprocess
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
RLT = REPO / '.venv' / 'bin' / 'rlt'
CASE = REPO / 'ros2_ws/src/rlt_bringup/cases/paper-simulation.yaml'


def rlt(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    """``.venv/bin/rlt ARGS`` with this session's environment (its ROS domain)."""
    return subprocess.run([str(RLT), *args], capture_output=True, text=True, timeout=timeout, env=dict(os.environ))


def node_pid(exe: str, marker: str, proc: subprocess.Popen, timeout: float = 60.0) -> int:
    """The pid of the process whose command line holds ``exe`` and ``marker`` (a run's folder), once it is
    up; fails if ``proc`` (the rlt run) ends first or nothing appears within ``timeout`` s."""
    from pathlib import Path
    deadline = time.monotonic() + timeout
    while True:
        for p in Path('/proc').iterdir():
            if not p.name.isdigit():
                continue
            try:
                cmd = (p / 'cmdline').read_bytes().replace(b'\0', b' ').decode(errors='replace')
            except OSError:
                continue
            if exe in cmd and marker in cmd:
                return int(p.name)
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f'{exe} did not start'
        time.sleep(0.05)
