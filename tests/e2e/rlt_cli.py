"""The rlt command as the end-to-end tests run it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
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


def live_domain(out: Path, proc: subprocess.Popen, timeout: float = 60.0) -> int:
    """The ROS domain that the live run or resume writing ``out`` holds now (not what a stale lock file says)."""
    from rlt_bringup.isolation import live_runs
    deadline = time.monotonic() + timeout
    while True:
        held = [r for r in live_runs() if Path(str(r.get('out', ''))).resolve() == Path(out).resolve()]
        if held:
            return int(held[0]['domain'])
        assert proc.poll() is None and time.monotonic() < deadline, f'no live run holds a domain for {out}'
        time.sleep(0.01)


def total_steps(out: Path, timeout: float = 60.0) -> int:
    """The steps of the run writing ``out``, from its run configuration (written before its nodes start)."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            cfg = json.loads((Path(out) / 'params' / 'rlt.run_config.json').read_text())
            num = cfg['parameters']['numerical_node']
            return int(round(num['duration'] / num['dt']))
        except (OSError, ValueError, KeyError):
            assert time.monotonic() < deadline, f'no run configuration in {out}/params'
            time.sleep(0.02)


class LiveSteps:
    """The highest step the test in ``domain`` has accepted, heard live (``progress_probe.py``, a process of its
    own), and how many steps were heard: a test's progress that does not wait on its recorder, which is niced
    and, beside a CPU hog, lags the test by seconds. A context manager: the probe leaves the domain at exit.

    With ``fire=(step, signal, pid, times)`` the probe itself signals ``pid`` (a process group: ``-pgid``) once it
    hears ``step``: a stimulus at a step of the test, however busy this process's other threads are.
    """

    def __init__(self, domain: int, fire: tuple[int, int, int, int] | None = None) -> None:
        self.step = self.heard = 0
        self.fired = threading.Event()
        self.fired_at = 0
        args = [str(domain), *(str(int(a)) for a in fire)] if fire else [str(domain)]
        self.proc = subprocess.Popen([sys.executable, str(Path(__file__).with_name('progress_probe.py')), *args],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                     text=True, env=run_env())
        self.reader = threading.Thread(target=self._read, daemon=True)

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            if line.startswith('fired '):
                self.fired_at = int(line.split()[1])
                self.fired.set()
            else:
                self.step, self.heard = max(self.step, int(line)), self.heard + 1

    def wait_fired(self, run: subprocess.Popen, timeout: float) -> None:
        """Until the probe has fired; fails if the run ``run`` ended first or ``timeout`` s passed."""
        deadline = time.monotonic() + timeout
        while not self.fired.wait(0.01):
            # a run that the stimulus ends may exit before the probe's word of it is read
            ended = run.poll() is not None and not self.fired.wait(2.0)
            assert not ended and time.monotonic() < deadline, \
                f'the run did not get to the step of the stimulus (heard step {self.step})'

    def __enter__(self) -> LiveSteps:
        self.reader.start()
        return self

    def __exit__(self, *exc: object) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.close()  # the probe's cue to leave the domain cleanly (its Fast DDS files go with it)
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.reader.join(timeout=5)
