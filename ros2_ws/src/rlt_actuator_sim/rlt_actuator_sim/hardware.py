"""The one hardware interface of the actuator side: what a backend must offer, and nothing more.

In the spirit of ros2_control's hardware interfaces, a backend has a lifecycle (:meth:`~HardwareInterface.activate`,
:meth:`~HardwareInterface.deactivate`, :meth:`~HardwareInterface.abort`), takes blocks of commands
(:meth:`~HardwareInterface.write`), gives back what was measured (:meth:`~HardwareInterface.read`), and declares
whose clock plays the samples (:attr:`~HardwareInterface.clock`):

* :attr:`HardwareClock.HOST`: the hardware plays what it is given when it is given it: a written block at once
  (accelerated tests), or one sample per :meth:`TickedHardware.step` of the host's 1 kHz clock (real time).
  The simulated actuator and damper (:mod:`rlt_actuator_sim.simulated`) and the UDP bridge's ``stream`` mode are.
* :attr:`HardwareClock.OWN`: the hardware queues written blocks and plays them on a clock of its own once
  :meth:`QueuedHardware.start` was called (a controller that plays uploaded trajectories: the bridge's
  ``upload`` mode); its measurements come back through :meth:`~HardwareInterface.read` as they are made.

How the node plays a stream on either is a driver's business (:mod:`rlt_actuator_sim.driver`); which backend
is built is :mod:`rlt_actuator_sim.backends`'. A bridge to another controller implements this and registers
there; nothing else changes.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from enum import Enum

import numpy as np

from rlt_common.errors import ProtocolError, SafetyError
from rlt_common.stream import Measurements, Setpoints


class HardwareClock(Enum):
    """Whose clock plays the samples of a real-time test."""

    HOST = 'host'  #: the host's: the hardware plays a sample when it is given one
    OWN = 'own'    #: the hardware's own: it plays queued blocks once started


def check_stroke(block: Setpoints, stroke_limit: float) -> None:
    """The check every backend makes before playing or sending a block.

    Raises:
        SafetyError: If a command is not finite or beyond ``stroke_limit`` (m), naming the block.
    """
    cmd = np.asarray(block.command, dtype=float)
    if not np.all(np.isfinite(cmd)):
        raise SafetyError(f'non-finite command in cycle {block.cycle} near sample {block.sample_index}')
    peak = float(np.max(np.abs(cmd))) if len(cmd) else 0.0
    if peak > stroke_limit:
        raise SafetyError(f'command {peak:.6g} m exceeds the stroke limit {stroke_limit:.6g} m '
                          f'(cycle {block.cycle}, sample {block.sample_index})')


def admit(block: Setpoints, active: bool, next_sample: int, stroke_limit: float) -> None:
    """What every backend checks before a block leaves for the specimen: the hardware is active, the block is
    the next in the stream, and its commands pass :func:`check_stroke`.

    Raises:
        SafetyError: naming what is wrong.
    """
    if not active:
        raise SafetyError('actuator is not active')
    if block.sample_index != next_sample:
        raise SafetyError(f'setpoint stream gap: expected sample {next_sample}, got {block.sample_index}')
    check_stroke(block, stroke_limit)


class HardwareInterface(ABC):
    """An actuator loading a specimen.

    Lifecycle: :meth:`activate` (at rest at the initial position, ready to move) -> :meth:`write` and
    :meth:`read` any number of times -> :meth:`deactivate` (leave the specimen at rest). Blocks are written in
    stream order, contiguous.

    Attributes:
        clock: Whose clock plays the samples (a class constant of each backend, or set by its mode).
        stroke_limit: Largest |command| the hardware accepts (m).
    """

    clock: HardwareClock = HardwareClock.HOST
    stroke_limit: float = float('inf')

    @property
    @abstractmethod
    def initial_position(self) -> float:
        """The initial state d_0 the specimen starts and ends at (m)."""

    @property
    @abstractmethod
    def samples_played(self) -> int:
        """Samples written and accepted since activation (the stream index of the next one)."""

    @abstractmethod
    def activate(self) -> None:
        """Become ready to move, at rest at the initial position.

        Raises:
            SafetyError: If it cannot (a controller that is moving, not at rest, or not there).
        """

    @abstractmethod
    def deactivate(self) -> None:
        """Stop; the specimen is left at rest."""

    @abstractmethod
    def write(self, block: Setpoints) -> None:
        """Hand over the next block of commands: a :attr:`HardwareClock.HOST` hardware plays it now, a
        :attr:`HardwareClock.OWN` one queues it (played once started).

        Raises:
            SafetyError: If the block is not the next, a command is not finite or beyond the stroke (nothing
                of it is played then), or the hardware is lost.
        """

    @abstractmethod
    def read(self, timeout: float = 0.0) -> list[Measurements]:
        """The measurements of the blocks played in full since the last call, in stream order.

        Args:
            timeout: Longest wait for the hardware to answer (s); 0: never wait.

        Raises:
            SafetyError: If the hardware is lost or reports an abort.
        """

    def service(self) -> None:  # noqa: B027 - an optional hook: a backend without housekeeping keeps it
        """Housekeeping between blocks, called periodically (a bridge's heartbeats).

        Raises:
            SafetyError: If the hardware is lost (e.g. the controller went silent).
        """

    def abort(self) -> None:  # noqa: B027 - an optional hook: the simulated backend has nothing to tell
        """Make the hardware return to the initial state on its own and stop (a controller that can; the
        simulated backend is returned by the node's own abort ramp instead)."""


class TickedHardware(HardwareInterface):
    """A :attr:`HardwareClock.HOST` hardware that also plays single samples, one per tick of the host's clock."""

    clock = HardwareClock.HOST

    @abstractmethod
    def step(self, command: float) -> tuple[float, float, float]:
        """Play one tick with ``command`` (m, already checked against :attr:`stroke_limit`).

        Returns:
            ``(d, v, f)`` read at this tick, before the command acts (m, m/s, N).
        """


class QueuedHardware(HardwareInterface):
    """A :attr:`HardwareClock.OWN` hardware: written blocks are queued and played on its own clock."""

    clock = HardwareClock.OWN

    @abstractmethod
    def start(self) -> None:
        """Start playing what was written, and what will be, in order (once; a second call does nothing)."""


def play_block(hw: HardwareInterface, block: Setpoints, wait: float = 0.02) -> Measurements:
    """Block-synchronous playback: write ``block`` and wait for its measurements.

    A queued hardware is started first (each block then plays as soon as it is queued). The wait ends with the
    block's measurements, or with the hardware's own error when it is lost (a backend bounds its waits).

    Args:
        wait: Longest single wait for the hardware (s); the loop goes on until the block is measured.

    Raises:
        SafetyError: As :meth:`HardwareInterface.write` and :meth:`HardwareInterface.read`.
        ProtocolError: If the hardware returns measurements of other blocks (it is not used one block at a time).
    """
    if isinstance(hw, QueuedHardware):
        hw.start()
    hw.write(block)
    while not (got := hw.read(wait)):
        pass
    if len(got) != 1 or got[0].setpoints is not block:
        raise ProtocolError(f'{type(hw).__name__} returned {len(got)} blocks for the block at sample '
                            f'{block.sample_index}: it is not played one block at a time')
    return got[0]
