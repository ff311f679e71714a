"""The processes of a run: starting them (stop signals blocked, one log file each), ending them (the
stragglers of a controlled stop, the recorder last, the emulator), and what killed ones leave in ``/dev/shm``.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from rlt_bringup.dds import executable
from rlt_bringup.topology import RECORDER_NAME, Process
from rlt_common.stopping import EXIT_NOW_SIGNAL, GRAPH_ENDED_SIGNAL, NICE_ENV, STACKS_SIGNAL, stop_signals_blocked

#: Niceness of the recorder process (``RLT_RECORDER_NICE``): it takes the CPU the test leaves, and the
#: stream waits for it only when it is more than RECORD_WINDOW blocks behind.
RECORDER_NICE = int(os.environ.get('RLT_RECORDER_NICE', '10'))
#: How long the recorder may take to close its bag once told that the graph has ended (s), and then to exit
#: at once; how long the emulator may take to end its session.
RECORDER_CLOSE = 120.0
RECORDER_EXIT = 10.0
EMULATOR_EXIT = 15.0
#: How long a hanging process is given to write its threads' stacks before SIGKILL (s).
STACKS_WAIT = 0.5
#: How long the recorder is given to stop by itself once every node has exited (s): the nodes' last
#: announcements may still be on their way to it.
ANNOUNCE_GRACE = 5.0


@dataclass
class Proc:
    """A process of the run: its name, handle and log file."""

    name: str
    proc: subprocess.Popen[bytes]
    log: IO[bytes]
    signalled: float | None = None  # when rlt sent it its own stop signal

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    @property
    def returncode(self) -> int | None:
        return self.proc.returncode

    def signal(self, sig: int) -> None:
        if self.alive:
            try:
                self.proc.send_signal(sig)
            except ProcessLookupError:
                pass

    def wait(self, timeout: float) -> bool:
        try:
            self.proc.wait(timeout=max(0.0, timeout))
            return True
        except subprocess.TimeoutExpired:
            return False

    def kill(self) -> None:
        """Its threads' stacks into its log (where it hangs), then SIGKILL, and reap it."""
        self.signal(STACKS_SIGNAL)
        self.wait(STACKS_WAIT)
        if self.alive:
            self.proc.kill()
        self.proc.wait()


class Launcher:
    """Starts the processes of one run in ``env``, each with its output in ``<log_dir>/<label>-<name>.log``.

    Args:
        log_level: ROS log level of the nodes (the recorder logs at info: its one-line loss account is an info).
    """

    def __init__(self, env: dict[str, str], log_dir: Path, label: str, log_level: str = 'warn') -> None:
        self.env = env
        self.log_dir = log_dir
        self.label = label
        self.log_level = log_level

    def log_file(self, name: str) -> Path:
        return self.log_dir / f'{self.label}-{name}.log'

    def launch(self, name: str, cmd: list[str], extra_env: dict[str, str] | None = None) -> Proc:
        """Start ``cmd`` as the process ``name``."""
        log = self.log_file(name).open('wb')
        # Started with the stop signals blocked: a signal during the child's start-up is held until its
        # handlers are installed (rlt_common.stopping), never fatal mid-import.
        with stop_signals_blocked():
            proc = subprocess.Popen(cmd, env=dict(self.env, **(extra_env or {})), stdout=log,
                                    stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        return Proc(name, proc, log)

    def start(self, process: Process, params_file: Path) -> Proc:
        """Start one process of the graph's plan (a node reads ``params_file``)."""
        cmd = [str(executable(process.package, process.executable)), *process.arguments]
        extra: dict[str, str] = {}
        if process.parameters:
            level = 'info' if process.name == RECORDER_NAME else self.log_level
            cmd += ['--ros-args', '--params-file', str(params_file), '--log-level', level]
        if process.name == RECORDER_NAME and RECORDER_NICE:
            extra[NICE_ENV] = str(RECORDER_NICE)
        return self.launch(process.name, cmd, extra)


def stragglers(procs: Iterable[Proc], stopped_at: float, bound: float) -> None:
    """Processes that outlive the controlled stop told at ``stopped_at`` by ``bound`` s get their own stop
    signal, then, ``bound`` s later, SIGKILL."""
    now = time.monotonic()
    for p in procs:
        if not p.alive:
            continue
        if p.signalled is None and now - stopped_at > bound:
            p.signal(signal.SIGINT)  # its own controlled stop
            p.signalled = now
        elif p.signalled is not None and now - p.signalled > bound:
            p.kill()


def end_nodes(procs: Iterable[Proc], bound: float) -> None:
    """Every node ended: one still alive (something went wrong above) gets its stop signal, then SIGKILL."""
    for p in procs:
        if p.alive:
            p.signal(signal.SIGINT)
            if not p.wait(bound):
                p.kill()
        p.log.close()


def end_recorder(recorder: Proc, node_killed: bool) -> None:
    """End the recorder once the nodes have exited.

    It stops by itself once every node has announced its counts; a node that crashed never does, so the
    recorder is told that the graph has ended (it drains and closes the bag): at once when a node was killed,
    else after :data:`ANNOUNCE_GRACE` for the last announcements to arrive.
    """
    if not recorder.wait(0.0 if node_killed else ANNOUNCE_GRACE):
        recorder.signal(GRAPH_ENDED_SIGNAL)
        if not recorder.wait(RECORDER_CLOSE):
            recorder.signal(EXIT_NOW_SIGNAL)
            if not recorder.wait(RECORDER_EXIT):
                recorder.kill()
    recorder.log.close()


def end_emulator(emulator: Proc) -> None:
    """The session has ended: the emulator exits (or ends its session at rest first)."""
    emulator.signal(signal.SIGTERM)
    emulator.signal(signal.SIGCONT)  # a hung (stopped) emulator wakes to it
    if not emulator.wait(EMULATOR_EXIT):
        emulator.kill()
    emulator.log.close()


class ShmJanitor:
    """The files in ``/dev/shm`` a run's processes use (Fast DDS' shared-memory segments, ports and their
    locks), and the removal of those a killed process left behind.

    The files of each process are noted while it runs (``/proc/<pid>/maps`` and its open files), at most
    once a second; at the end the noted files that no live process on the host maps or holds open are
    removed. A file another run shares (a port) stays while that run uses it.
    """

    def __init__(self, every: float = 1.0) -> None:
        self.seen: set[str] = set()
        self._every = every
        self._last = -math.inf

    @staticmethod
    def files_of(pid: int | str) -> set[str]:
        """``/dev/shm`` files process ``pid`` maps or holds open."""
        out: set[str] = set()
        try:
            for line in Path(f'/proc/{pid}/maps').read_text().splitlines():
                at = line.find(' /dev/shm/')
                if at >= 0:
                    out.add(line[at + 1:].removesuffix(' (deleted)'))
        except OSError:
            return out
        try:
            for fd in Path(f'/proc/{pid}/fd').iterdir():
                try:
                    target = os.readlink(fd)
                except OSError:
                    continue
                if target.startswith('/dev/shm/'):
                    out.add(target)
        except OSError:
            pass
        return out

    def note(self, pids: list[int]) -> None:
        now = time.monotonic()
        if now - self._last < self._every:
            return
        self._last = now
        for pid in pids:
            self.seen |= self.files_of(pid)

    @staticmethod
    def group(path: str) -> str:
        """The Fast DDS object a file belongs to: ``<name>``, ``<name>_el`` (its lock) and ``sem.<name>_mutex``
        (the named mutex of a port) are one object, whatever directory they are in."""
        return os.path.basename(path).removeprefix('sem.').removesuffix('_mutex').removesuffix('_el')

    @classmethod
    def companions(cls, path: str) -> set[str]:
        """A Fast DDS file and the ones that go with it, which are not always mapped when noted."""
        d, base = os.path.dirname(path), cls.group(path)
        return {os.path.join(d, base), os.path.join(d, f'{base}_el'), os.path.join(d, f'sem.{base}_mutex')}

    @classmethod
    def groups_in_use(cls) -> set[str]:
        """The Fast DDS objects some live process on the host maps or holds open (any file of the group)."""
        used: set[str] = set()
        for proc in Path('/proc').iterdir():
            if proc.name.isdigit():
                used |= {cls.group(f) for f in cls.files_of(proc.name)}
        return used

    def clean(self) -> list[str]:
        """Remove the noted files (and their companions) of objects no live process uses; returns them.

        A port's named mutex is opened only for a moment, so it is mapped by nobody while another run's
        process still uses the port; it stays as long as any file of its object is in use.
        """
        left = {f for seen in self.seen for f in self.companions(seen) if os.path.exists(f)}
        if not left:
            return []
        busy = self.groups_in_use()
        left = {f for f in left if self.group(f) not in busy}
        removed = []
        for f in sorted(left):
            try:
                os.unlink(f)
                removed.append(f)
            except OSError:
                pass
        return removed
