"""The numerical substructure: the paper's single-degree-of-freedom frame, integrated with the explicit
central difference method, and the pure-numerical reference response.

Equation of motion at step i (Eq. 1 of the paper)::

    M a_i + C v_i + K d_i = -M ag_i - R_i

with R_i the experimental substructure's restoring force at d_i. Central difference uses
``v_i = (d_{i+1} - d_{i-1}) / (2 dt)`` and ``a_i = (d_{i+1} - 2 d_i + d_{i-1}) / dt^2``, so that with R_i
*measured* the next displacement is explicit::

    (M/dt^2 + C/(2 dt)) d_{i+1} = -M ag_i - R_i - (K - 2 M/dt^2) d_i - (M/dt^2 - C/(2 dt)) d_{i-1}

Indexing: d_0 is the initial state, d_{i+1} is computed from d_i, d_{i-1}, ag_i and R_i, so an excitation
of N samples ag_0 .. ag_{N-1} yields the N targets d_1 .. d_N.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from rlt_common.errors import ConfigError, ModelError


def check_step(i: int, n: int, force: float) -> None:
    """The lock-step rule of every integrator's ``step(R_i)``: after ``start()``, before step N, a finite force.

    Raises:
        ModelError: naming the step.
    """
    if i < 1:
        raise ModelError('step() before start()')
    if i >= n:
        raise ModelError(f'no excitation left after step {i}')
    if not math.isfinite(force):
        raise ModelError(f'restoring force at step {i} is not finite: {force!r}')


@dataclass(frozen=True)
class SdofFrame:
    """Linear single-degree-of-freedom frame.

    Attributes:
        mass: M (kg), > 0.
        damping: C (N s/m), >= 0.
        stiffness: K (N/m), > 0.
    """

    mass: float
    damping: float
    stiffness: float

    def __post_init__(self) -> None:
        for name, value, positive in (('mass', self.mass, True), ('damping', self.damping, False),
                                      ('stiffness', self.stiffness, True)):
            if not math.isfinite(value) or (value <= 0 if positive else value < 0):
                raise ConfigError('frame', name, f'must be {">" if positive else ">="} 0, got {value!r}')

    @property
    def omega(self) -> float:
        """Undamped natural circular frequency (rad/s)."""
        return math.sqrt(self.stiffness / self.mass)

    @property
    def damping_ratio(self) -> float:
        """Viscous damping ratio of the frame alone (-)."""
        return self.damping / (2.0 * math.sqrt(self.stiffness * self.mass))


class CentralDifference:
    """Explicit central-difference integrator of an :class:`SdofFrame` under ground acceleration.

    Usage: ``d1 = cd.start()``, then for i = 1..N-1 ``d_next = cd.step(R_i)``, and finally
    ``cd.finish(R_N)`` to obtain the state at step N (it extends the record with ag_N = 0).

    Args:
        frame: The frame.
        dt: Time step (s).
        ground_acceleration: ag_0 .. ag_{N-1} (m/s^2), shape ``(N,)``.
        initial_displacement: d_0 (m).
        initial_velocity: v_0 (m/s).
        initial_force: R_0, the specimen's force at the initial state (N).

    Raises:
        ConfigError: If ``dt`` is not positive or exceeds the stability limit ``omega * dt < 2``.
    """

    def __init__(self, frame: SdofFrame, dt: float, ground_acceleration: np.ndarray,
                 initial_displacement: float = 0.0, initial_velocity: float = 0.0,
                 initial_force: float = 0.0) -> None:
        if not (dt > 0 and math.isfinite(dt)):
            raise ConfigError('parameter', 'dt', f'must be > 0 s, got {dt!r}')
        if frame.omega * dt >= 2.0:
            raise ConfigError('parameter', 'dt', f'{dt!r} s is above the central-difference stability limit '
                              f'2/omega = {2.0 / frame.omega:.6g} s for this frame')
        self.frame = frame
        self.dt = dt
        self.ag = np.asarray(ground_acceleration, dtype=float)
        if self.ag.ndim != 1 or len(self.ag) < 1:
            raise ConfigError('parameter', 'ground_acceleration', 'needs at least one sample')
        m, c, k = frame.mass, frame.damping, frame.stiffness
        self._k1 = m / dt**2 + c / (2 * dt)
        self._k2 = k - 2 * m / dt**2
        self._k3 = m / dt**2 - c / (2 * dt)
        self.d0 = initial_displacement
        a0 = (-m * self.ag[0] - initial_force - c * initial_velocity - k * initial_displacement) / m
        self._d_prev = initial_displacement - dt * initial_velocity + 0.5 * dt**2 * a0
        self._d = initial_displacement
        self._force0 = initial_force
        self.i = 0  # index of the current step d_i
        self.last_state: tuple[int, float, float, float, float, float] | None = None

    @property
    def total_steps(self) -> int:
        """N, the number of targets this excitation produces."""
        return len(self.ag)

    @property
    def displacement(self) -> float:
        """d_i at the current step (m)."""
        return self._d

    def _advance(self, force: float, ag: float) -> float:
        d_next = (-self.frame.mass * ag - force - self._k2 * self._d - self._k3 * self._d_prev) / self._k1
        if not math.isfinite(d_next):
            raise ModelError(f'numerical model diverged at step {self.i + 1}: d = {d_next!r}')
        dt = self.dt
        v = (d_next - self._d_prev) / (2 * dt)
        a = (d_next - 2 * self._d + self._d_prev) / dt**2
        self.last_state = (self.i, self._d, v, a, ag, force)
        self._d_prev, self._d = self._d, d_next
        self.i += 1
        return float(d_next)

    def start(self) -> float:
        """Compute d_1 from the initial state (force R_0). Returns d_1 (m)."""
        if self.i != 0:
            raise ModelError('start() called twice')
        return self._advance(self._force0, float(self.ag[0]))

    def step(self, force: float) -> float:
        """Take R_i measured at d_i and return d_{i+1} (m).

        Raises:
            ModelError: If the record is exhausted or the result is not finite.
        """
        check_step(self.i, len(self.ag), force)
        return self._advance(force, float(self.ag[self.i]))

    def finish(self, force: float) -> tuple[int, float, float, float, float, float]:
        """Close step N with its force R_N; returns its state ``(i, d, v, a, ag, R)`` (ag_N taken as 0)."""
        if self.i != len(self.ag):
            raise ModelError(f'finish() at step {self.i}, expected step {len(self.ag)}')
        self._advance(force, 0.0)
        assert self.last_state is not None
        return self.last_state


VelocityMethod = Literal['implicit', 'backward']


def brent_root(f: Callable[[float], float], a: float, b: float, xtol: float = 1e-18,
               rtol: float = 4 * 2.220446049250313e-16, maxiter: int = 200) -> float:
    """A root of ``f`` in ``[a, b]`` by Brent's method (inverse quadratic interpolation, secant and bisection).

    The same method and stopping rule as ``scipy.optimize.brentq`` (converged once the bracket's half width is
    under ``(xtol + rtol |x|) / 2``), here because importing ``scipy.optimize`` costs 0.5 s of CPU at every
    ``rlt`` start, which needs the reference and nothing else of it.

    Args:
        f: The function; ``f(a)`` and ``f(b)`` must differ in sign (or one be 0).
        a, b: The bracket.
        xtol, rtol: Absolute and relative tolerance on the root (its unit).
        maxiter: Iterations before :class:`ModelError`.

    Returns:
        The root, to the tolerance.
    """
    fa, fb = f(a), f(b)
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    if (fa > 0) == (fb > 0):
        raise ModelError(f'no sign change of the reference step equation in [{a!r}, {b!r}]')
    c, fc = b, fb
    d = e = b - a
    for _ in range(maxiter):
        if (fb > 0) == (fc > 0):  # the root lies between a and b: c takes a's side
            c, fc = a, fa
            d = e = b - a
        if abs(fc) < abs(fb):  # b is the best estimate so far
            a, b, c = b, c, b
            fa, fb, fc = fb, fc, fb
        tol = 0.5 * (xtol + rtol * abs(b))
        m = 0.5 * (c - b)
        if abs(m) <= tol or fb == 0.0:
            return b
        if abs(e) >= tol and abs(fa) > abs(fb):
            s = fb / fa
            if a == c:  # secant
                p, q = 2.0 * m * s, 1.0 - s
            else:  # inverse quadratic interpolation
                q, r = fa / fc, fb / fc
                p = s * (2.0 * m * q * (q - r) - (b - a) * (r - 1.0))
                q = (q - 1.0) * (r - 1.0) * (s - 1.0)
            if p > 0:
                q = -q
            else:
                p = -p
            if 2.0 * p < min(3.0 * m * q - abs(tol * q), abs(e * q)):
                e, d = d, p / q  # the interpolation is accepted
            else:
                d = e = m  # it would leave the bracket or converge too slowly: bisect
        else:
            d = e = m
        a, fa = b, fb
        b += d if abs(d) > tol else math.copysign(tol, m)
        fb = f(b)
    raise ModelError(f'the reference step equation did not converge in {maxiter} iterations near {b!r}')


def pure_numerical_reference(frame: SdofFrame, dt: float, ground_acceleration: np.ndarray,
                             damper_force: Callable[[float], float],
                             velocity: VelocityMethod = 'implicit') -> tuple[np.ndarray, np.ndarray]:
    """Reference response: the frame with the damper model inside the numerical model, no actuator.

    Args:
        frame: The frame.
        dt: Time step (s).
        ground_acceleration: ag_0 .. ag_{N-1} (m/s^2), shape ``(N,)``.
        damper_force: R(v) (N) for velocity v (m/s); must be non-decreasing in v.
        velocity: ``implicit``: the damper sees the central-difference velocity
            ``v_i = (d_{i+1} - d_{i-1}) / (2 dt)`` and the step's nonlinear scalar equation is solved for
            d_{i+1} (Brent's method, to rounding); ``backward``: ``v_i = (d_i - d_{i-1}) / dt`` (explicit).

    Returns:
        ``(d, R)``, each of shape ``(N + 1,)``: d_0 .. d_N (m) and R_0 .. R_N (N). For R_N the record is
        extended with ag_N = 0.
    """
    ag = np.append(np.asarray(ground_acceleration, dtype=float), 0.0)
    n = len(ag) - 1
    m, c, k = frame.mass, frame.damping, frame.stiffness
    k1, k2, k3 = m / dt**2 + c / (2 * dt), k - 2 * m / dt**2, m / dt**2 - c / (2 * dt)
    d = np.zeros(n + 2)
    r = np.zeros(n + 1)
    # d_{-1} from the initial state at rest (v_0 = 0, R_0 = R(0)).
    r0 = damper_force(0.0)
    d_prev = 0.5 * dt**2 * (-m * ag[0] - r0) / m
    for i in range(n + 1):
        d_im1 = d_prev if i == 0 else d[i - 1]
        rhs = -m * ag[i] - k2 * d[i] - k3 * d_im1
        if i == 0 or velocity == 'backward':
            # Step 0 uses the initial state's force R(v_0 = 0), as the hybrid test does.
            r[i] = damper_force((d[i] - d_im1) / dt) if i > 0 else r0
            d[i + 1] = (rhs - r[i]) / k1
            continue

        def g(x: float, rhs: float = rhs, d_im1: float = d_im1) -> float:
            return k1 * x - rhs + damper_force((x - d_im1) / (2 * dt))

        x0 = rhs / k1
        g0 = g(x0)
        if g0 == 0.0:
            d[i + 1] = x0
        else:
            # g is strictly increasing in x; walk away from x0 against the sign of g until it changes.
            h = max(abs(g0) / k1, 1e-12)
            x1 = x0 - math.copysign(h, g0)
            while math.copysign(1.0, g(x1)) == math.copysign(1.0, g0):
                h *= 2.0
                x1 = x0 - math.copysign(h, g0)
            lo, hi = (x1, x0) if x1 < x0 else (x0, x1)
            d[i + 1] = brent_root(g, lo, hi)
        r[i] = damper_force((d[i + 1] - d_im1) / (2 * dt))
    return d[: n + 1], r
