"""The simulated backend of the hardware interface: the paper's loading system in software.

A second-order actuator (:class:`~rlt_actuator_sim.actuator.SecondOrderActuator`) drives a viscous damper
(:class:`~rlt_actuator_sim.specimen.ViscousDamper`). It plays on the host's clock: a written block at once, or a
sample per :meth:`SimulatedHardware.step`. The controller emulator runs the same model behind the UDP protocol.
"""

from __future__ import annotations

import numpy as np

from rlt_actuator_sim.actuator import SecondOrderActuator
from rlt_actuator_sim.hardware import TickedHardware, admit
from rlt_actuator_sim.specimen import Specimen
from rlt_common.errors import SafetyError
from rlt_common.stream import Measurements, Setpoints


class SimulatedHardware(TickedHardware):
    """A second-order actuator driving a viscous damper.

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

    def __init__(self, actuator: SecondOrderActuator, damper: Specimen, stroke_limit: float,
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
        self._measured: list[Measurements] = []  # written, not read yet

    @property
    def initial_position(self) -> float:
        return self._initial

    @property
    def samples_played(self) -> int:
        return self._next_sample

    def activate(self) -> None:
        self.actuator.reset(self._initial)
        if self.damper.memory:
            self.damper.reset()  # the specimen is new, at rest, at the start of a test
        self._next_sample = 0
        self._measured.clear()
        self._active = True

    def deactivate(self) -> None:
        self._active = False

    def write(self, block: Setpoints) -> None:
        """Play ``block`` at once; its measurements wait for :meth:`read`."""
        admit(block, self._active, self._next_sample, self.stroke_limit)
        cmd = np.asarray(block.command, dtype=float)
        if block.held and not self.damper.memory:
            d1, v1 = self.actuator.hold(float(cmd[0]), block.count)
            d, v = np.array([d1]), np.array([v1])
            f = self.damper.respond(d, v)
        elif block.held:  # a specimen with a state lives through every sample of the hold
            d, v = self.actuator.respond(np.full(block.count, float(cmd[0])))
            f = self.damper.respond(d, v)
            d, v, f = d[-1:], v[-1:], f[-1:]
        else:
            d, v = self.actuator.respond(cmd)
            f = self.damper.respond(d, v)
        if self.displacement_noise > 0:
            d = d + self._rng.normal(0.0, self.displacement_noise, d.shape)
        if self.force_noise > 0:
            f = f + self._rng.normal(0.0, self.force_noise, f.shape)
        self._next_sample += block.count
        self._measured.append(Measurements(setpoints=block, displacement=d, velocity=v, force=f))

    def read(self, timeout: float = 0.0) -> list[Measurements]:
        """What :meth:`write` measured since the last call (never waits: it was played at once)."""
        out, self._measured = self._measured, []
        return out

    def step(self, command: float) -> tuple[float, float, float]:
        if not self._active:
            raise SafetyError('actuator is not active')
        # x_{k+1} = A x_k + B u_k on Python floats (no array allocation per tick); equal to respond() to
        # rounding. The state lives in the model, so block and tick playback can be mixed.
        a00, a01, a10, a11, b0, b1 = self._coef
        d, v = float(self.actuator.state[0]), float(self.actuator.state[1])
        self.actuator.state[0] = a00 * d + a01 * v + b0 * command
        self.actuator.state[1] = a10 * d + a11 * v + b1 * command
        f = self.damper.force_scalar(v) if not self.damper.memory else \
            float(self.damper.respond(np.array([d]), np.array([v]))[0])
        if self.displacement_noise > 0:
            d += float(self._rng.normal(0.0, self.displacement_noise))
        if self.force_noise > 0:
            f += float(self._rng.normal(0.0, self.force_noise))
        self._next_sample += 1
        return d, v, f

    def apply(self, block: Setpoints) -> Measurements:
        """:func:`~rlt_actuator_sim.hardware.play_block` on this model (the model's own shorthand, used where it
        runs without a node: the offline reference, the controller emulator, the cores' tests)."""
        self.write(block)
        return self.read()[-1]
