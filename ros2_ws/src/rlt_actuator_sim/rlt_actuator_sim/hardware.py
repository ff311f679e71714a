"""The one hardware interface of the actuator side, and its simulated backend (the UDP bridge to an
external controller is :mod:`rlt_actuator_sim.udp_bridge`).

The restart-loading node never talks to hardware directly: it streams :class:`~rlt_common.stream.Setpoints`
blocks, and whatever implements :class:`HardwareInterface` plays them and returns
:class:`~rlt_common.stream.Measurements`. A backend is chosen by the ``hardware`` parameter
(:mod:`rlt_actuator_sim.backends`); a bridge to a real controller registers itself there and nothing else
changes (as in ros2_control, where one hardware interface is simulated or real by configuration).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from rlt_actuator_sim.actuator import SecondOrderActuator
from rlt_actuator_sim.specimen import ViscousDamper
from rlt_common.errors import SafetyError
from rlt_common.stream import Measurements, Setpoints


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
    """An actuator loading a specimen, sample by sample.

    Lifecycle: ``activate()`` (at rest at the initial position, ready to move) -> ``apply()`` any number of
    times -> ``deactivate()`` (leave the specimen at rest). ``apply`` must be called with contiguous blocks.

    Two ways to load: ``apply`` plays a whole block at once (accelerated tests, where the sample index is
    the only clock); in real time the actuator node's player first ``check``s each block when it arrives,
    then calls ``play`` once per tick of its 1 kHz clock with the command of that tick.
    """

    @abstractmethod
    def activate(self) -> None:
        """Become ready to move, at rest at the initial position."""

    @abstractmethod
    def apply(self, block: Setpoints) -> Measurements:
        """Play ``block`` and return what was measured at each of its samples.

        Raises:
            SafetyError: If a command is not finite or outside the stroke; nothing is applied then.
        """

    @abstractmethod
    def check(self, block: Setpoints) -> None:
        """Refuse a block that must not be played (not finite, beyond the stroke).

        Raises:
            SafetyError: naming the block and the value.
        """

    @abstractmethod
    def play(self, command: float) -> tuple[float, float, float]:
        """Play one tick with ``command`` (m, already checked).

        Returns:
            ``(d, v, f)`` read at this tick, before the command acts (m, m/s, N).
        """

    @property
    @abstractmethod
    def initial_position(self) -> float:
        """The initial state d_0 the specimen starts and ends at (m)."""

    @abstractmethod
    def deactivate(self) -> None:
        """Stop; the specimen is left at rest."""

    @property
    @abstractmethod
    def samples_played(self) -> int:
        """Samples applied since activation."""

    def service(self) -> None:  # noqa: B027 - an optional hook: a backend without housekeeping keeps it
        """Housekeeping between blocks, called periodically by the node (a bridge's heartbeats).

        Raises:
            SafetyError: If the hardware is lost (e.g. the controller went silent).
        """

    def abort(self) -> None:  # noqa: B027 - an optional hook: the simulated backend has nothing to tell
        """Make the hardware return to the initial state on its own and stop (a controller that can; the
        simulated backend is returned by the node's own abort ramp instead)."""

    # -- hardware with a clock of its own (a controller that plays queued trajectories) ---------------
    @property
    def plays_on_own_clock(self) -> bool:
        """True when, in real time, the hardware plays queued blocks on its own clock: the node then
        forwards blocks (:meth:`submit`, :meth:`start`) and collects measurements (:meth:`poll`) instead of
        calling :meth:`play` every tick."""
        return False

    def submit(self, block: Setpoints) -> None:
        """Queue a checked block on the hardware's clock (only when :attr:`plays_on_own_clock`)."""
        raise NotImplementedError(f'{type(self).__name__} does not play on a clock of its own')

    def start(self) -> None:
        """Start playing what was submitted, and what will be, in order."""
        raise NotImplementedError(f'{type(self).__name__} does not play on a clock of its own')

    def poll(self) -> list[Measurements]:
        """Measurements of the blocks played in full since the last call, in stream order (never waits)."""
        raise NotImplementedError(f'{type(self).__name__} does not play on a clock of its own')

    @property
    def uploaded_ahead(self) -> int:
        """Samples submitted and not yet measured (the hardware's look-ahead, at most)."""
        return 0


class SimulatedHardware(HardwareInterface):
    """The paper's loading system in software: a second-order actuator driving a viscous damper.

    The damper's velocity is the actuator's velocity state (not a derivative of measured displacement).
    Optional Gaussian noise on the measured displacement and force emulates transducers.

    Args:
        actuator: The actuator model.
        damper: The specimen model.
        stroke_limit: Largest |command| accepted (m).
        displacement_noise: Standard deviation of displacement measurement noise (m).
        force_noise: Standard deviation of force measurement noise (N).
        noise_seed: Seed of the noise generator (runs are repeatable).
    """

    def __init__(self, actuator: SecondOrderActuator, damper: ViscousDamper, stroke_limit: float,
                 displacement_noise: float = 0.0, force_noise: float = 0.0, noise_seed: int = 0) -> None:
        self.actuator = actuator
        self.damper = damper
        self.stroke_limit = stroke_limit
        self.displacement_noise = displacement_noise
        self.force_noise = force_noise
        self._rng = np.random.default_rng(noise_seed)
        self._next_sample = 0
        self._active = False
        self._initial = float(actuator.state[0])
        self._coef = tuple(float(x) for x in (*actuator.A.ravel(), *actuator.B))

    @property
    def initial_position(self) -> float:
        return self._initial

    def activate(self) -> None:
        self.actuator.reset(self._initial)
        self._next_sample = 0
        self._active = True

    def deactivate(self) -> None:
        self._active = False

    @property
    def samples_played(self) -> int:
        return self._next_sample

    def apply(self, block: Setpoints) -> Measurements:
        admit(block, self._active, self._next_sample, self.stroke_limit)
        cmd = np.asarray(block.command, dtype=float)
        if block.held:
            d1, v1 = self.actuator.hold(float(cmd[0]), block.count)
            d, v = np.array([d1]), np.array([v1])
        else:
            d, v = self.actuator.respond(cmd)
        f = self.damper.force(v)
        if self.displacement_noise > 0:
            d = d + self._rng.normal(0.0, self.displacement_noise, d.shape)
        if self.force_noise > 0:
            f = f + self._rng.normal(0.0, self.force_noise, f.shape)
        self._next_sample += block.count
        return Measurements(setpoints=block, displacement=d, velocity=v, force=f)

    def check(self, block: Setpoints) -> None:
        check_stroke(block, self.stroke_limit)

    def play(self, command: float) -> tuple[float, float, float]:
        if not self._active:
            raise SafetyError('actuator is not active')
        # x_{k+1} = A x_k + B u_k on Python floats (no array allocation per tick); equal to respond() to
        # rounding. The state lives in the model, so block and tick playback can be mixed.
        a00, a01, a10, a11, b0, b1 = self._coef
        d, v = float(self.actuator.state[0]), float(self.actuator.state[1])
        self.actuator.state[0] = a00 * d + a01 * v + b0 * command
        self.actuator.state[1] = a10 * d + a11 * v + b1 * command
        f = self.damper.force_scalar(v)
        if self.displacement_noise > 0:
            d += float(self._rng.normal(0.0, self.displacement_noise))
        if self.force_noise > 0:
            f += float(self._rng.normal(0.0, self.force_noise))
        self._next_sample += 1
        return d, v, f
