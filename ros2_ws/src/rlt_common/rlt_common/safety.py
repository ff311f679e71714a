"""Safety interlocks, pure Python: limits checked on every command and measurement, and the controlled
stop that brings the command back to the initial state with bounded velocity and acceleration.

Nothing here knows about ROS or the hardware: the actuator node checks every block with
:meth:`SafetyLimits.check_commands` before it leaves the software and every measurement with
:meth:`SafetyLimits.check_measurements`; anything that must stop the specimen (the restart core, the
actuator node, its player, the controller emulator) plays :class:`ReturnToRest` from its last two commands.

Velocity and acceleration of a command are its backward differences at the sample period ``Ts``
(``v_k = (u_k - u_{k-1}) / Ts``, ``a_k = (v_k - v_{k-1}) / Ts``), continued across blocks from the last
commands played, so a step between two blocks is caught like one inside a block.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np

from rlt_common.errors import ConfigError, SafetyError
from rlt_common.stream import Setpoints

#: Hold at the initial state after a return to rest (s): the actuator's lag dies out in it, so the record
#: ends at rest there, not still settling.
SETTLE_TIME: Final = 0.2


@dataclass(frozen=True)
class SafetyLimits:
    """Limits of one loading system (all > 0; SI).

    Attributes:
        stroke: Largest |command| and |measured displacement| (m).
        velocity: Largest |command velocity| (m/s).
        acceleration: Largest |command acceleration| (m/s^2).
        jump: Largest |change| between consecutive setpoints, whatever the time between them (m).
        force: Largest |measured force| (N).
        sample_period: Ts (s).
    """

    stroke: float
    velocity: float
    acceleration: float
    jump: float
    force: float
    sample_period: float

    def __post_init__(self) -> None:
        for name in ('stroke', 'velocity', 'acceleration', 'jump', 'force', 'sample_period'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError('safety', name, f'must be a finite number > 0, got {v!r}')


@dataclass(frozen=True)
class Breach:
    """The first limit a run of commands breaks (:func:`first_breach`).

    Attributes:
        what: ``command``, ``setpoint jump``, ``command velocity`` or ``command acceleration``.
        value: Its value (signed; m, m, m/s or m/s^2).
        unit: Its unit.
        limit_name: ``stroke``, ``jump``, ``velocity`` or ``acceleration``.
        limit: The limit (same unit).
        index: The command in the run where it happens.
    """

    what: str
    value: float
    unit: str
    limit_name: str
    limit: float
    index: int


def first_breach(command: np.ndarray, before: np.ndarray | tuple[float, float], sample_period: float, stroke: float,
                 velocity: float, acceleration: float, jump: float) -> Breach | None:
    """The first of the stroke, jump, velocity and acceleration limits that ``command`` (shape ``(m,)``, m, finite)
    breaks after the two commands ``before`` it, by backward differences at ``sample_period``; ``None``: none.
    The one rule of the actuator's interlocks (:class:`LimitChecker`) and of the restart node's checks of the loads
    it plans."""
    u = np.asarray(command, dtype=float)
    seq = np.concatenate((np.asarray(before, dtype=float), u))
    if len(u) and np.abs(u).max() > stroke:
        j = int(np.argmax(np.abs(u)))
        return Breach('command', float(u[j]), 'm', 'stroke', stroke, j)
    du = np.diff(seq[1:])
    if len(du) and np.abs(du).max() > jump:
        j = int(np.argmax(np.abs(du)))
        return Breach('setpoint jump', float(du[j]), 'm', 'jump', jump, j)
    v = np.diff(seq) / sample_period
    if len(v) > 1 and np.abs(v[1:]).max() > velocity:
        j = int(np.argmax(np.abs(v[1:])))
        return Breach('command velocity', float(v[1 + j]), 'm/s', 'velocity', velocity, j)
    a = np.diff(v) / sample_period
    if len(a) and np.abs(a).max() > acceleration:
        j = int(np.argmax(np.abs(a)))
        return Breach('command acceleration', float(a[j]), 'm/s^2', 'acceleration', acceleration, j)
    return None


class LimitChecker:
    """Checks a stream of commands and measurements against :class:`SafetyLimits`, carrying the last two
    commands across blocks.

    Args:
        limits: The limits.
        initial_position: d_0 (m): the stream starts at rest there.
    """

    def __init__(self, limits: SafetyLimits, initial_position: float) -> None:
        self.limits = limits
        self._prev = np.array([initial_position, initial_position])  # u_{k-2}, u_{k-1}

    def check_commands(self, command: np.ndarray, count: int, held: bool, where: str) -> None:
        """Refuse commands that are not finite or break a limit; nothing is changed then.

        Args:
            command: Shape ``(count,)``, or ``(1,)`` when ``held`` (m).
            count: Samples covered.
            held: One value kept for ``count`` samples.
            where: Names the block in the message (cycle, sample).

        Raises:
            SafetyError: naming the limit, the value and the sample.
        """
        lim = self.limits
        u = np.asarray(command, dtype=float).reshape(-1)
        if not np.all(np.isfinite(u)):
            raise SafetyError(f'non-finite command ({where})')
        if held and count > 1:
            u = np.array([u[0], u[0]])  # a hold: the step onto it, then no motion
        b = first_breach(u, self._prev, lim.sample_period, lim.stroke, lim.velocity, lim.acceleration, lim.jump)
        if b is not None:
            raise SafetyError(f'{b.what} {b.value:.6g} {b.unit} exceeds the {b.limit_name} limit {b.limit:.6g} '
                              f'{b.unit} ({where}, +{b.index})')
        self._prev = np.concatenate((self._prev, u))[-2:]

    def check_setpoints(self, sp: Setpoints) -> None:
        """:meth:`check_commands` for a setpoint block, named by its cycle and first sample."""
        self.check_commands(sp.command, sp.count, sp.held, f'cycle {sp.cycle}, sample {sp.sample_index}')

    def check_measurements(self, displacement: np.ndarray, force: np.ndarray, where: str) -> None:
        """Refuse measurements that are not finite or beyond the stroke or the force limit.

        Raises:
            SafetyError: naming the limit, the value and the sample.
        """
        lim = self.limits
        d = np.asarray(displacement, dtype=float)
        f = np.asarray(force, dtype=float)
        if not (np.all(np.isfinite(d)) and np.all(np.isfinite(f))):
            raise SafetyError(f'non-finite measurement ({where})')
        if len(d) and np.abs(d).max() > lim.stroke:
            j = int(np.argmax(np.abs(d)))
            raise SafetyError(f'measured displacement {d[j]:.6g} m exceeds the stroke limit {lim.stroke:.6g} m '
                              f'({where}, +{j})')
        if len(f) and np.abs(f).max() > lim.force:
            j = int(np.argmax(np.abs(f)))
            raise SafetyError(f'measured force {f[j]:.6g} N exceeds the force limit {lim.force:.6g} N ({where}, +{j})')

    @property
    def last_command(self) -> float:
        return float(self._prev[1])

    @property
    def before_last_command(self) -> float:
        """The command played before :attr:`last_command` (m)."""
        return float(self._prev[0])

    @property
    def last_velocity(self) -> float:
        return float((self._prev[1] - self._prev[0]) / self.limits.sample_period)


def command_before_last(command: np.ndarray, count: int, last: float) -> float:
    """The next-to-last command once a block has been played (m): the one before its last sample.

    Args:
        command: The block's commands, shape ``(count,)``, or ``(1,)`` when held.
        count: Samples the block covers.
        last: The last command before the block (m).
    """
    if len(command) >= 2:
        return float(command[-2])
    return float(last) if count == 1 else float(command[-1])  # one sample after ``last``, or a hold


def stop_profile(position: float, velocity: float, target: float, max_velocity: float, max_acceleration: float,
                 sample_period: float, max_samples: int = 100_000_000) -> np.ndarray:
    """Commands that bring a moving command to rest at ``target`` with bounded velocity and acceleration.

    The continuous profile first brakes to a stop at ``max_acceleration`` (the motion under way is never
    carried on), then travels rest to rest to ``target``: a trapezoid (accelerate, cruise at
    ``max_velocity``, decelerate) or, for a short distance, a triangle. It is sampled every ``Ts``. Its
    acceleration is piecewise constant and bounded and its velocity continuous, so the sampled commands'
    second differences are bounded by ``max_acceleration`` too (each is an average of the acceleration), and
    their first differences by ``max(max_velocity, |velocity|)``.

    Args:
        position: Last command u_k (m).
        velocity: Its velocity (u_k - u_{k-1}) / Ts (m/s).
        target: Where to stop (m), the initial state.
        max_velocity: Speed bound of the return (m/s), > 0.
        max_acceleration: Acceleration bound (m/s^2), > 0.
        sample_period: Ts (s), > 0.
        max_samples: Refuse (ValueError) a longer profile.

    Returns:
        Shape ``(n,)``, n >= 1: the commands u_{k+1} .. u_{k+n}, the last exactly ``target`` and at rest.
    """
    for name, x in (('max_velocity', max_velocity), ('max_acceleration', max_acceleration),
                    ('sample_period', sample_period)):
        if not (math.isfinite(x) and x > 0):
            raise ValueError(f'stop_profile: {name} must be finite and > 0, got {x!r}')
    A, V, Ts = max_acceleration, max_velocity, sample_period
    p0, v0 = float(position), float(velocity)
    segments: list[tuple[float, float]] = []  # (duration s, acceleration m/s^2)
    if v0:
        segments.append((abs(v0) / A, -math.copysign(A, v0)))
    p1 = p0 + v0 * abs(v0) / (2.0 * A)  # where the braking ends
    dist = target - p1
    if dist:
        sgn = math.copysign(1.0, dist)
        if abs(dist) >= V * V / A:
            t_a, t_c = V / A, (abs(dist) - V * V / A) / V
        else:
            t_a, t_c = math.sqrt(abs(dist) / A), 0.0
        segments += [(t_a, sgn * A), (t_c, 0.0), (t_a, -sgn * A)]
    total = sum(t for t, _ in segments)
    n = max(1, math.ceil(total / Ts - 1e-9))
    if n > max_samples:
        raise ValueError(f'stop profile from {position} m at {velocity} m/s needs {n} samples (> {max_samples})')
    t = np.arange(1, n + 1) * Ts
    u = np.full(n, float(target))
    ts, ps, vs = 0.0, p0, v0
    for dur, acc in segments:
        inside = (t > ts) & (t <= ts + dur)
        tau = t[inside] - ts
        u[inside] = ps + vs * tau + 0.5 * acc * tau * tau
        ps, vs, ts = ps + vs * dur + 0.5 * acc * dur * dur, vs + acc * dur, ts + dur
    u[-1] = target
    return u


@dataclass(frozen=True)
class ReturnToRest:
    """The return to rest of one loading system, the only one in the project: :func:`stop_profile` to
    ``target`` from the last two commands, then ``settle_time`` held there.

    Called as ``rest(last, before)`` it gives the whole return (profile and hold); :meth:`profile` and
    :meth:`hold` give its two parts, for a player that plays the hold once it has stopped.

    Attributes:
        target: d_0, where the specimen rests (m).
        max_velocity: Speed bound of the return (m/s), > 0.
        max_acceleration: Acceleration bound (m/s^2), > 0.
        sample_period: Ts (s), > 0.
        settle_time: Hold at ``target`` after the profile (s), >= 0; at least one sample when > 0.
    """

    target: float
    max_velocity: float
    max_acceleration: float
    sample_period: float
    settle_time: float = SETTLE_TIME

    def __post_init__(self) -> None:
        for name in ('max_velocity', 'max_acceleration', 'sample_period'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError('safety', name, f'must be a finite number > 0, got {v!r}')
        if not (math.isfinite(self.settle_time) and self.settle_time >= 0):
            raise ConfigError('safety', 'settle_time', f'must be a finite number >= 0, got {self.settle_time!r}')

    @property
    def settle_samples(self) -> int:
        """Samples of the hold: ``settle_time / Ts`` rounded, at least 1 when ``settle_time`` > 0."""
        return max(1, round(self.settle_time / self.sample_period)) if self.settle_time > 0 else 0

    def profile(self, last: float, before: float) -> np.ndarray:
        """The bounded commands to rest at ``target``, shape ``(n,)`` with n >= 1, the last exactly ``target``.

        Args:
            last: The last command played, u_k (m).
            before: The one before it, u_{k-1} (m): the motion under way is ``(last - before) / Ts``.
        """
        return stop_profile(last, (last - before) / self.sample_period, self.target, self.max_velocity,
                            self.max_acceleration, self.sample_period)

    def hold(self) -> np.ndarray:
        """The settle hold: ``target`` repeated :attr:`settle_samples` times (m)."""
        return np.full(self.settle_samples, float(self.target))

    def __call__(self, last: float, before: float) -> np.ndarray:
        """The whole return: :meth:`profile` then :meth:`hold` (m), shape ``(n + settle_samples,)``."""
        return np.concatenate((self.profile(last, before), self.hold()))
