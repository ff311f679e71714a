"""How the actuator node plays the setpoint stream on its hardware: the driver interface, and what the two
real-time drivers share (a loop thread of their own, fed through an inbox).

One driver per way of playing, each owning its one loop and its timing statistics:

* :class:`~rlt_actuator_sim.block_driver.BlockDriver`: accelerated tests, a block at a time as it arrives
  (the sample index is the only clock);
* :class:`~rlt_actuator_sim.clocked_driver.ClockedDriver`: real time on the host's 1 kHz clock, a look-ahead
  buffer played one sample per tick;
* :class:`~rlt_actuator_sim.forward_driver.ForwardDriver`: real time on a controller's clock, blocks forwarded
  as they arrive and the feedback collected.

:func:`~rlt_actuator_sim.drivers.make_driver` picks one from the clock mode and the hardware's declared clock.
The node hands a driver blocks (:meth:`Driver.push`), abort requests (:meth:`Driver.abort`) and housekeeping
(:meth:`Driver.service`); the driver checks every block and measurement against the interlocks, publishes the
measurements through the node's ``emit``, and says how the test ended in :attr:`Driver.outcome`. The node acts on
that from its executor (status, the abort record, the exit code).
"""

from __future__ import annotations

import threading
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable

from rlt_actuator_sim.hardware import HardwareInterface
from rlt_actuator_sim.params import ActuatorParams
from rlt_common.diagnostics import ERROR, OK, WARN
from rlt_common.errors import RltError
from rlt_common.looptiming import LoopStats
from rlt_common.safety import LimitChecker, ReturnToRest
from rlt_common.stream import Measurements, Setpoints

#: Publishes one block's measurements on ``rlt/measurements`` (called from the driver's loop).
Emit = Callable[[Measurements], None]
#: ``(level, message, values)`` of the driver's ``/diagnostics`` status (levels of :mod:`rlt_common.diagnostics`).
Diagnosis = tuple[int, str, dict[str, float | int | str]]

__all__ = ['ERROR', 'OK', 'WARN', 'Diagnosis', 'Driver', 'Emit', 'ThreadedDriver']


class Driver(ABC):
    """One way of playing the setpoint stream on one active hardware interface.

    Args:
        hw: The hardware, active.
        limits: The interlocks, continued across blocks.
        rest: The bounded return to the initial state after an abort.
        p: The actuator node's parameters.
        emit: Publishes a block's measurements.
        cause: The restart node's reason for its own controlled stop, once its status told it ('' before).

    Attributes:
        outcome: ``(ok, message)`` once the driver's part of the test has ended, else None.
        abort_block: The return to rest after an abort (commands and what was measured), for the record.
    """

    def __init__(self, hw: HardwareInterface, limits: LimitChecker, rest: ReturnToRest, p: ActuatorParams,
                 emit: Emit, cause: Callable[[], str]) -> None:
        self.hw = hw
        self.limits = limits
        self.rest = rest
        self.p = p
        self.Ts = p.sample_period
        self.emit = emit
        self.cause = cause
        self.outcome: tuple[bool, str] | None = None
        self.abort_block: Measurements | None = None

    def begin(self) -> None:  # noqa: B027 - a driver without a loop of its own has nothing to start
        """Start playing (the node has armed the hardware)."""

    @abstractmethod
    def push(self, sp: Setpoints) -> None:
        """A block arrived from the stream."""

    @abstractmethod
    def abort(self, reason: str) -> None:
        """Return the specimen from where it is to the initial state, then end ABORTED with ``reason`` (the
        first reason wins)."""

    def service(self) -> None:
        """Hardware housekeeping (a bridge's heartbeats), from the executor; a lost hardware ends the test."""
        try:
            self.hw.service()
        except RltError as exc:
            self.hw.abort()  # it can no longer be commanded: it returns to rest on its own
            self.hardware_lost(str(exc))

    @abstractmethod
    def hardware_lost(self, why: str) -> None:
        """The hardware can no longer be commanded (it was told to return to rest on its own)."""

    def wait(self, timeout: float) -> None:  # noqa: B027 - a driver without a loop returns at once
        """Wait up to ``timeout`` s for the driver's loop to end, then stop it."""

    def stop_now(self) -> None:  # noqa: B027 - a driver without a loop has nothing to stop
        """Stop the driver's loop without waiting (the process exits at once)."""

    def diagnostics(self) -> Diagnosis | None:
        """The driver's ``/diagnostics`` status, or None when it has none (accelerated)."""
        return None


class ThreadedDriver(Driver):
    """A driver whose loop runs on a thread of its own, on deadlines.

    The loop thread alone owns the playback state. The executor hands it blocks through a deque (append and
    popleft are atomic) and abort requests through one attribute: no lock, so a loop running late, tick after
    tick, cannot keep the executor waiting for one (Python's locks are not fair).
    """

    thread_name = 'rlt-playback'

    def __init__(self, hw: HardwareInterface, limits: LimitChecker, rest: ReturnToRest, p: ActuatorParams,
                 emit: Emit, cause: Callable[[], str]) -> None:
        super().__init__(hw, limits, rest, p, emit, cause)
        self.inbox: deque[Setpoints] = deque()
        self.abort_request = ''
        self.hw_failed = ''
        self.loop_stats = LoopStats(self.Ts, window=max(10, round(p.diagnostics_period / self.Ts)))  # one report
        self.t_start = 0.0     # when the loop's clock started (monotonic s; 0 before)
        self.thread_cpu = 0.0  # the loop thread's CPU time, as it last sampled it (s)
        self.first_block = threading.Event()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.loop, name=self.thread_name, daemon=True)

    def begin(self) -> None:
        self.thread.start()

    def push(self, sp: Setpoints) -> None:
        self.inbox.append(sp)
        self.first_block.set()

    def abort(self, reason: str) -> None:
        """Ask the loop to abort (it acts at its next tick); the first reason wins."""
        if not self.abort_request:
            self.abort_request = reason
        self.first_block.set()  # a loop that never started stops at once

    def wait(self, timeout: float) -> None:
        if self.thread.is_alive():
            self.thread.join(timeout=timeout)
        self.stop.set()
        if self.thread.is_alive():
            self.thread.join(timeout=1.0)

    def stop_now(self) -> None:
        self.stop.set()

    @abstractmethod
    def loop(self) -> None:
        """The driver's deadline loop (the thread's target); sets :attr:`outcome` when it ends."""
