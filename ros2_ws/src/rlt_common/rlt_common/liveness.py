"""Which peers are alive, from their heartbeats (pure Python; the rclpy side is
:class:`rlt_common.heartbeat.Heartbeats`).

A peer counts once its first heartbeat has arrived (a peer that never appears is the connection logic's
business: nothing moves before it is there). From then on, silence longer than ``timeout`` means it is
lost (crashed, hung, its host or network gone), unless it said it had finished, or it has been excused for
longer: a peer known to be busy in a way that silences it (the numerical node computing a step with a model
that holds Python's GIL) may be silent for ``timeout`` plus its excuse.

**A busy or stalled host is not a lost node.** Silence is counted on a *credited* clock, not the wall clock: it
advances only while this watcher demonstrably runs and hears the graph.

* *Its own lateness.* Between two of its own events (a check, a heartbeat received) at most ``max_gap`` is
  credited: a watcher whose process was stopped, starved or held by a long computation cannot tell a silent peer
  from heartbeats still queued for it, so its own stall is not counted as the peers' silence.
* *The delivery path.* Time is credited only up to ``max_gap`` after the newest heartbeat from *anyone*: the
  watcher's own heartbeats, looped back by DDS (every node subscribes to the topic it publishes on), and the other
  nodes'. When every heartbeat is late, the watcher's own among them, the host or its transport stalled; a peer
  whose heartbeats alone stop, while the others' and the watcher's own keep arriving, is lost.

So a whole-host stall (every process stopped together, a swap storm) of any length adds at most ``max_gap`` to a
peer's counted silence, and a node that really stopped or hung is lost after ``timeout`` of counted silence, at the
rate the watcher runs: on a loaded host whose watcher still runs every ``max_gap`` or sooner, that is ``timeout``
of wall time. When several peers are silent at a check, the one silent longest comes first (it stopped first; the
others may only have fallen behind it).

**A peer starved of CPU is not a lost node either.** A peer on this host whose process is running but waits for a
CPU (a niced recorder beside a CPU hog and a loaded host: seen here, silent for 2.05 s under a load of 15) is
late, not hung. Its threads' time in the kernel's run queue (``/proc/<pid>/task/*/schedstat``) says which: a hung
or deadlocked process sleeps (its threads wait on a lock, not for a CPU), a starved one is runnable and waits in
the queue. :class:`RunQueueWatch` measures that wait from the moment a local peer has been silent for half its
timeout; the watcher does not count the part of the silence the peer spent waiting for a CPU, up to
``STARVED_CAP`` timeouts, after which it is lost whatever the evidence. A stopped process (SIGSTOP, a debugger)
is not runnable and gains nothing; nor does a peer on another host (its process cannot be seen).

**A stopped peer is lost however late the watcher runs.** A peer whose process the watcher sees stopped
(SIGSTOP, a debugger) at two checks in a row was stopped in between: that wall time is charged to it
(:class:`StoppedWatch`), and it is lost once the charge exceeds its timeout, even when the watcher itself ran
late and credited little (a loaded host: a 3-s SIGSTOP seen while the watchers' own heartbeats went 1.9 s apart
was excused as a stall before). A whole-host stall charges nothing: before it the peer was seen running.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

#: The most of a local peer's silence that its wait for a CPU excuses, in units of its ``timeout``.
STARVED_CAP = 5.0


@dataclass
class PeerWatch:
    """Heartbeat bookkeeping for the peers one node watches.

    Attributes:
        peers: Names watched.
        timeout: Counted silence after which a peer is lost (s).
        max_gap: The most credited between two events of the watcher, and after the newest heartbeat heard
            (s; default ``timeout / 4``).
        credit: The credited clock (s): how long this watcher has run and heard the graph.
        last_seen: The credited clock at each peer's newest heartbeat.
    """

    peers: tuple[str, ...]
    timeout: float
    max_gap: float = 0.0
    credit: float = 0.0
    last_seen: dict[str, float] = field(default_factory=dict)
    finished: set[str] = field(default_factory=set)
    excused: dict[str, float] = field(default_factory=dict)
    _t: float | None = None           # monotonic time of the watcher's last event
    _heard: float | None = None       # monotonic time of the newest heartbeat from anyone

    def __post_init__(self) -> None:
        if self.max_gap <= 0.0:
            self.max_gap = 0.25 * self.timeout

    def _advance(self, now: float) -> None:
        if self._t is not None and now > self._t and self._heard is not None:
            until = min(now, self._heard + self.max_gap)
            self.credit += min(max(0.0, until - self._t), self.max_gap)
        if self._t is None or now > self._t:
            self._t = now

    def excuse(self, name: str, seconds: float) -> None:
        """Allow ``name`` ``seconds`` of silence beyond ``timeout`` from now on (0: none)."""
        if seconds > 0.0:
            self.excused[name] = seconds
        else:
            self.excused.pop(name, None)

    def observe(self, name: str, now: float, finished: bool = False) -> None:
        """A heartbeat of ``name`` arrived at ``now`` (s, monotonic); ``finished``: its last. Any node's, the
        watcher's own included, is evidence that heartbeats are delivered; a watched peer's is also its own."""
        self._advance(now)
        self._heard = now
        if name in self.peers:
            self.last_seen[name] = self.credit
            if finished:
                self.finished.add(name)

    def silence(self, name: str) -> float:
        """The counted silence of ``name`` so far (s); 0 before its first heartbeat."""
        return self.credit - self.last_seen[name] if name in self.last_seen else 0.0

    def lost(self, now: float, starved: Callable[[str], float] | None = None) -> list[tuple[str, float]]:
        """Peers whose counted silence exceeds ``timeout`` (plus any excuse): ``(name, silence s)``, the one
        silent longest first. ``starved``: the seconds of a peer's silence it spent waiting for a CPU
        (:class:`RunQueueWatch`), not counted, at most ``STARVED_CAP`` timeouts of them."""
        self._advance(now)
        cap = STARVED_CAP * self.timeout

        def counted(n: str, t: float) -> float:
            silence = self.credit - t
            return silence - min(starved(n), cap) if starved is not None and silence > self.timeout else silence
        out = [(n, self.credit - t) for n, t in self.last_seen.items()
               if n not in self.finished and counted(n, t) > self.timeout + self.excused.get(n, 0.0)]
        return sorted(out, key=lambda nt: -nt[1])


#: What a local peer's process is doing, from ``/proc/<pid>/stat``'s state letter.
_STATES = {'T': 'stopped', 't': 'stopped', 'Z': 'exited', 'X': 'exited'}


def this_host() -> str:
    """This kernel's boot id: heartbeats of a process of this host carry it, so a watcher knows it may look at
    that process ('' where there is none to read)."""
    try:
        return Path('/proc/sys/kernel/random/boot_id').read_text().strip()
    except OSError:
        return ''


def _stat(pid: int | str) -> list[str] | None:
    try:
        text = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    return text[text.rfind(')') + 2:].split()  # the name in parentheses may hold spaces


def process_start(pid: int | str = 'self') -> int:
    """The start time of a process (clock ticks after boot; 0: unknown): with its pid, it names one process."""
    fields = _stat(pid)
    return int(fields[19]) if fields and len(fields) > 19 else 0


def process_state(pid: int, start: int) -> str | None:
    """What the process ``pid`` that started at ``start`` is doing on this host: ``'stopped'`` (SIGSTOP, a
    debugger), ``'exited'``, ``'running'`` (running or waiting: alive, maybe hung), or ``None`` when unknown (no
    pid, or the pid is another process's now, as in another PID namespace)."""
    if pid <= 0 or start <= 0:
        return None
    fields = _stat(pid)
    if fields is None:
        return 'exited'
    if len(fields) <= 19 or int(fields[19]) != start:
        return None if len(fields) <= 19 else 'exited'  # the pid was reused: the one watched is gone
    return _STATES.get(fields[0], 'running')


def run_queue_wait(pid: int) -> int | None:
    """The time every thread of process ``pid`` has waited for a CPU so far (ns, summed over its threads: the
    second field of ``/proc/<pid>/task/<tid>/schedstat``), or ``None`` where it cannot be read."""
    total, seen = 0, False
    try:
        tasks = list(Path(f'/proc/{pid}/task').iterdir())
    except OSError:
        return None
    for task in tasks:
        try:
            total += int((task / 'schedstat').read_text().split()[1])
            seen = True
        except (OSError, IndexError, ValueError):
            continue  # a thread that ended meanwhile
    return total if seen else None


@dataclass
class RunQueueWatch:
    """How long silent peers of this host have waited for a CPU since a baseline (the evidence of starvation).

    Attributes:
        read: The run-queue wait of a pid so far (ns; :func:`run_queue_wait`), injectable for tests.
        clock: Monotonic clock (s).
    """

    read: Callable[[int], int | None] = run_queue_wait
    clock: Callable[[], float] = time.monotonic
    _base: dict[str, tuple[int, float, int]] = field(default_factory=dict)  # peer -> (pid, t, wait ns)

    def start(self, peer: str, pid: int) -> None:
        """Take the baseline of ``peer`` (process ``pid``) now, unless one is held."""
        if peer in self._base:
            return
        wait = self.read(pid)
        if wait is not None:
            self._base[peer] = (pid, self.clock(), wait)

    def clear(self, peer: str) -> None:
        """``peer`` was heard: its next silence starts a new baseline."""
        self._base.pop(peer, None)

    def waited(self, peer: str) -> float:
        """Seconds ``peer``'s process has waited for a CPU since its baseline, at most the time since then (its
        threads' waits add up, and several runnable threads would count the same wall time twice); 0 without
        a baseline."""
        if peer not in self._base:
            return 0.0
        pid, t0, w0 = self._base[peer]
        wait = self.read(pid)
        if wait is None:
            return 0.0
        return max(0.0, min((wait - w0) * 1e-9, self.clock() - t0))


@dataclass
class StoppedWatch:
    """Wall time each local peer was seen stopped at consecutive checks of the watcher (s)."""

    charged: dict[str, float] = field(default_factory=dict)
    _seen: dict[str, float] = field(default_factory=dict)  # peer -> time of the last check that saw it stopped

    def check(self, peer: str, stopped: bool, now: float) -> None:
        """A check at ``now`` (s, monotonic) saw ``peer``'s process stopped, or not."""
        if not stopped:
            self._seen.pop(peer, None)
            return
        if peer in self._seen:
            self.charged[peer] = self.charged.get(peer, 0.0) + max(0.0, now - self._seen[peer])
        self._seen[peer] = now

    def clear(self, peer: str) -> None:
        """``peer`` was heard: nothing is charged to it any more."""
        self.charged.pop(peer, None)
        self._seen.pop(peer, None)
