"""Stopping on signals and on the supervisor's death (pure Python: no rclpy).

Every process of a run handles the stop signals itself, instead of letting rclpy's default handler shut the
ROS context down under the node (which made the controlled stop fail to publish):

* the **first** SIGINT, SIGTERM or SIGHUP asks for a controlled stop: the node returns the specimen to rest,
  publishes and records that return, says ABORTED with the signal as its cause, and only then shuts its
  context down;
* a **second** changes nothing (the return to rest is never skipped), it is only acknowledged;
* a **third**, or SIGUSR1 (what ``rlt`` sends on its own third signal), exits at once: the hardware is told
  to return to rest on its own (a controller does so on its own clock) and nothing more is waited for.

A process started by ``rlt`` also stops when ``rlt`` dies (:func:`watch_supervisor`): the kernel sends it
:data:`ORPHAN_SIGNAL` (``PR_SET_PDEATHSIG``), a controlled stop like the first signal above. It is a signal of
its own because the kernel sends it again each time the child is handed on to another dying thread of the
supervisor (a multi-threaded ``rlt`` killed by SIGKILL made its children count two or three SIGTERMs, hence
exit at once); however often it comes, it counts once. ``rlt`` starts its children with the stop signals
blocked (:func:`stop_signals_blocked`), so a signal that arrives while a child is still importing is held
until the child has installed its handlers, never lost and never fatal.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

#: Signals that ask for a controlled stop (counted).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: Signal that asks for an immediate exit (what the supervisor sends on its third stop signal).
EXIT_NOW_SIGNAL = signal.SIGUSR1
#: Signal that makes a process write every thread's stack to its stderr (its log) and go on: what the
#: supervisor sends a process that has not exited long after its end, before it kills it.
STACKS_SIGNAL = signal.SIGQUIT
#: Signal by which the supervisor tells the recorder that every node process of the graph has exited.
GRAPH_ENDED_SIGNAL = signal.SIGUSR2
#: Signal the kernel sends a child of ``rlt`` when ``rlt`` dies (a real-time signal: none of the usual ones).
ORPHAN_SIGNAL: int = signal.SIGRTMIN + 1
#: How a stop caused by the supervisor's death is named.
ORPHANED = 'the death of rlt (its supervisor)'
#: The restart node's RUNNING status when its controlled stop begins starts so, followed by the cause: the
#: actuator then names that cause when it has played the streamed return to rest to its end.
ABORTING = 'aborting: '
#: An ABORTED status that only followed the restart node's controlled stop (the node played or took the
#: streamed return to its end) starts so: a consequence, never the cause the run reports.
FOLLOWED = "followed the restart node's stop"


#: The source :func:`root_abort` gives a signal that stopped several processes at once.
GROUP = 'the graph'


def group_signal(aborts: list[tuple[str, str]]) -> tuple[str, list[str]] | None:
    """A signal that two or more processes say stopped them, each in its own words (``<name> stopped by SIGINT``):
    sent to the whole graph (a terminal's Ctrl-C to a process group, ``ros2 launch`` passing its SIGINT to every
    process). ``(signal name, the processes)``; ``None`` when no signal stopped two."""
    by: dict[str, list[str]] = {}
    for src, msg in aborts:
        head = f'{src} stopped by '
        if msg.startswith(head):
            sig = msg[len(head):].split(maxsplit=1)[0].rstrip(':;,')
            if sig.startswith('SIG') and src not in by.setdefault(sig, []):
                by[sig].append(src)
    groups = [(sig, srcs) for sig, srcs in by.items() if len(srcs) >= 2]
    return groups[0] if groups else None


def root_abort(aborts: list[tuple[str, str]], names: set[str]) -> tuple[str, str]:
    """The abort that stopped the test, of ``(source, message)`` in the order they came (non-empty): a signal that
    stopped two or more of the processes at once (:func:`group_signal`: the signal, source :data:`GROUP`, not
    whichever process said so first), else the first abort that is not another's consequence (a node that
    followed the restart node's stop, or says ``<name> aborted`` of another of ``names``, the graph's processes)."""
    group = group_signal(aborts)
    if group is not None:
        sig, srcs = group
        return GROUP, f'stopped by {sig}, sent to the whole graph ({", ".join(sorted(srcs))} were stopped by it)'
    names = names | {s for s, _m in aborts}
    for src, msg in aborts:
        if msg.startswith(FOLLOWED) or any(msg.startswith(f'{n} aborted') for n in names - {src}):
            continue
        return src, msg
    return aborts[0]


#: Environment variable holding the supervisor's pid (set by ``rlt run`` for its children).
SUPERVISOR_ENV = 'RLT_SUPERVISOR_PID'
#: Environment variable holding a niceness the process applies to itself (the recorder's, set by ``rlt``).
NICE_ENV = 'RLT_NICE'
#: Signals after which a process exits at once.
EXIT_NOW_AFTER = 3

_PR_SET_PDEATHSIG = 1


@dataclass
class StopSignals:
    """The stop signals received so far by this process.

    Python runs signal handlers in the main thread between bytecodes, so the handlers here only count; the
    main loop reads :attr:`count` and :attr:`exit_now` and acts (a node spins with a short timeout for it).

    Attributes:
        count: Stop signals received (SIGINT, SIGTERM, SIGHUP).
        names: Their names, in order of arrival.
        exit_now: A third stop signal or SIGUSR1 arrived: exit without waiting.
        graph_ended: SIGUSR2 arrived (the recorder: every node process has exited).
        prog: Name used in the acknowledgement printed on stderr.
        interrupt_after: Raise ``KeyboardInterrupt`` from the handler once this many stop signals have arrived
            (0: never). ``rlt`` uses 1 before the graph runs (nothing moves yet), 0 while it runs (the stop is
            controlled), and 3 while it writes the results (a third signal skips them).
    """

    prog: str = ''
    interrupt_after: int = 0
    count: int = 0
    names: list[str] = field(default_factory=list)
    exit_now: bool = False
    graph_ended: bool = False
    orphaned: bool = False
    quiet: bool = False

    @property
    def first(self) -> str:
        """What asked for the stop first: a signal's name, or :data:`ORPHANED` (``''`` if nothing)."""
        return self.names[0] if self.names else ''

    @property
    def requested(self) -> bool:
        """A stop was asked for (a signal, SIGUSR1, or the supervisor's death)."""
        return bool(self.count) or self.exit_now or self.orphaned

    def install(self, graph_ended: bool = False) -> StopSignals:
        """Install the handlers (main thread only); returns ``self``. Unblocks the signals afterwards, so
        one held since the process started is delivered now, to these handlers.

        Args:
            graph_ended: Also handle SIGUSR2 (the recorder).
        """
        import faulthandler
        try:  # in C: answers even while the GIL is held; to fd 2, the process's log
            faulthandler.register(STACKS_SIGNAL, file=sys.__stderr__ or sys.stderr, all_threads=True)
        except (AttributeError, OSError, ValueError):
            pass  # no stderr with a file descriptor (an embedding): the stacks cannot be written anywhere
        for s in STOP_SIGNALS:
            signal.signal(s, self._on_stop)
        signal.signal(EXIT_NOW_SIGNAL, self._on_exit_now)
        signal.signal(ORPHAN_SIGNAL, self._on_orphaned)
        handled = set(STOP_SIGNALS) | {EXIT_NOW_SIGNAL, ORPHAN_SIGNAL}
        if graph_ended:
            signal.signal(GRAPH_ENDED_SIGNAL, self._on_graph_ended)
            handled.add(GRAPH_ENDED_SIGNAL)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, handled)
        return self

    def _on_stop(self, signum: int, _frame: object) -> None:
        name = signal.Signals(signum).name
        self.count += 1
        self.names.append(name)
        if self.count >= EXIT_NOW_AFTER:
            self.exit_now = True
        if self.interrupt_after and self.count >= self.interrupt_after:
            raise KeyboardInterrupt
        if self.quiet or self.count == 1:
            return
        # Only write(2) here: a handler may interrupt a print of the main thread.
        what = ('exiting at once' if self.exit_now else
                'the controlled stop goes on (the specimen is returned to rest and the record closed first); a '
                'third signal exits at once')
        _say(f'{self.prog}: {name} again ({self.count}): {what}')

    def _on_exit_now(self, signum: int, _frame: object) -> None:
        self.exit_now = True
        self.names.append(signal.Signals(signum).name)
        if self.interrupt_after:
            raise KeyboardInterrupt

    def _on_graph_ended(self, _signum: int, _frame: object) -> None:
        self.graph_ended = True

    def _on_orphaned(self, _signum: int, _frame: object) -> None:
        if not self.orphaned:
            self.orphaned = True
            self.names.append(ORPHANED)


def _say(text: str) -> None:
    try:
        os.write(sys.stderr.fileno(), (text + '\n').encode())
    except (OSError, ValueError):
        pass


@contextmanager
def stop_signals_blocked() -> Iterator[None]:
    """Block the stop signals in this thread for the duration (children forked meanwhile inherit the mask).

    A child then holds a SIGINT/SIGTERM/SIGHUP sent to it (or to the process group) while it starts, until
    :meth:`StopSignals.install` unblocks it: the signal is handled as a controlled stop, not fatal mid-import.
    This process's own signals arriving meanwhile are delivered when the block ends.
    """
    sigs = set(STOP_SIGNALS) | {EXIT_NOW_SIGNAL, GRAPH_ENDED_SIGNAL, ORPHAN_SIGNAL}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def watch_supervisor() -> bool:
    """Stop this process when the supervisor named by ``RLT_SUPERVISOR_PID`` dies.

    Asks the kernel for :data:`ORPHAN_SIGNAL` at the parent's death (``prctl(PR_SET_PDEATHSIG)``), then checks
    that the parent is still the supervisor: if it died before the request, the signal is raised now. Also
    applies the niceness in ``RLT_NICE``. Does nothing for a process not started by ``rlt`` (``ros2 run``).

    Returns:
        True when a supervisor is watched.
    """
    nice = os.environ.get(NICE_ENV, '').strip()
    if nice.lstrip('-').isdigit() and int(nice):
        try:
            os.nice(int(nice))
        except OSError:
            pass
    sup = os.environ.get(SUPERVISOR_ENV, '').strip()
    if not sup.isdigit():
        return False
    if sys.platform.startswith('linux'):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(ORPHAN_SIGNAL), 0, 0, 0)
    if os.getppid() != int(sup):
        os.kill(os.getpid(), ORPHAN_SIGNAL)  # the supervisor is gone already: stop as if told
    return True
