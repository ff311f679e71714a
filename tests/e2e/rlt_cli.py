"""The rlt command as the end-to-end tests run it."""

import os
import subprocess
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
RLT = REPO / '.venv' / 'bin' / 'rlt'
CASE = REPO / 'ros2_ws/src/rlt_bringup/cases/paper-simulation.yaml'


def run_env(**extra: str) -> dict[str, str]:
    """This session's environment without ``ROS_DOMAIN_ID``: each run picks and locks a free domain.

    Reports leave their figures out (``RLT_REPORT_FIGURES=0``, 2 s of CPU each): the tests read the numbers, and
    the report's own tests ask for the figures (``run_env(RLT_REPORT_FIGURES='1')``)."""
    env = {k: v for k, v in os.environ.items() if k != 'ROS_DOMAIN_ID'}
    env.setdefault('RLT_REPORT_FIGURES', '0')
    env.update(extra)
    return env


def rlt(*args: str, timeout: float = 240, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """``.venv/bin/rlt ARGS`` (its own ROS domain and session)."""
    return subprocess.run([str(RLT), *args], capture_output=True, text=True, timeout=timeout,
                          env=run_env() if env is None else env)


def run_domain(out: Path, proc: subprocess.Popen | None = None, timeout: float = 60.0) -> int:
    """The ROS domain of the run writing ``out`` (from its results-folder lock), once it has one."""
    import json
    deadline = time.monotonic() + timeout
    while True:
        try:
            info = json.loads((Path(out) / '.rlt.lock').read_text() or '{}')
        except (OSError, ValueError):
            info = {}
        if 'domain' in info:
            return int(info['domain'])
        assert proc is None or proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f'no run took a domain for {out}'
        time.sleep(0.05)


def procs(marker: str) -> dict[int, str]:
    """Every process (but this one) whose command line holds ``marker`` (a run's folder): pid -> command line."""
    found = {}
    for p in Path('/proc').iterdir():
        if not p.name.isdigit() or int(p.name) == os.getpid():
            continue
        try:
            cmd = (p / 'cmdline').read_bytes().replace(b'\0', b' ').decode(errors='replace')
        except OSError:
            continue
        if marker in cmd:
            found[int(p.name)] = cmd
    return found


def node_pid(exe: str, marker: str, proc: subprocess.Popen, timeout: float = 60.0) -> int:
    """The pid of the process whose command line holds ``exe`` and ``marker`` (a run's folder), once it is
    up; fails if ``proc`` (the rlt run) ends first or nothing appears within ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        for pid, cmd in procs(marker).items():
            if exe in cmd:
                return pid
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f'{exe} did not start'
        time.sleep(0.05)
