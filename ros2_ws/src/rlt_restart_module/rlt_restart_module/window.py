"""Restart from a short window (pure Python): the run-up from rest, the window's indexing, its check.

A windowed cycle for target d_i does not reload the whole history. It starts at rest at d_0, runs up over
``T_run`` to the state of the command at the window's start, ``i dt - W``, then plays the last ``W`` s of the
history in real time up to d_i. A specimen with a short memory (a viscous damper) gives the same force at d_i
as after a full restart; one with a longer memory does not, which the window check finds (a longer loading
at the first windowed cycle and every K-th after it; on disagreement the window is doubled).

The run-up is the quintic that starts with zero velocity and acceleration at d_0 and ends with the position,
velocity and acceleration of the command at the window's start (on the linear interpolation between targets:
the velocity of the step that follows, zero acceleration), so the command has no step in any of them::

    p(tau) = d_0 + X h(tau) + V T g(tau),   tau = t / T,
    h = 10 tau^3 - 15 tau^4 + 6 tau^5,   g = -4 tau^3 + 7 tau^4 - 3 tau^5,

with X = x - d_0 and V the end velocity; h(1) = 1, g(1) = 0, h'(1) = 0, g'(1) = 1, h''(1) = g''(1) = 0.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from rlt_common.errors import ConfigError

#: Relative slack when a duration must be a whole number of samples or steps.
_WHOLE = 1e-9


@dataclass(frozen=True)
class WindowConfig:
    """Settings of the restart window.

    Attributes:
        window: W (s); 0 restarts from t = 0 (the paper). A whole multiple of dt.
        runup_duration: T_run (s), > 0 when W > 0; a whole multiple of the sample period.
        check_every: K: the window is checked at the first windowed cycle and every K-th windowed cycle
            after it (>= 1).
        velocity_limit: The actuator's command velocity limit (m/s): no run-up may exceed it.
        acceleration_limit: Its command acceleration limit (m/s^2).
    """

    window: float = 0.0
    runup_duration: float = 0.5
    check_every: int = 100
    velocity_limit: float = math.inf
    acceleration_limit: float = math.inf

    @property
    def enabled(self) -> bool:
        return self.window > 0.0

    def validate(self, dt: float, sample_period: float, source: str = 'restart_node') -> None:
        """Refuse a window that cannot be played, naming the parameter.

        Raises:
            ConfigError: W < 0 or not a whole multiple of dt, a run-up <= 0 or not a whole number of samples,
                K < 1.
        """
        w = self.window
        if not (math.isfinite(w) and w >= 0.0):
            raise ConfigError(source, 'restart_window', f'must be >= 0 s, got {w!r}')
        if w > 0.0 and abs(w / dt - round(w / dt)) > _WHOLE * max(1.0, w / dt):
            raise ConfigError(source, 'restart_window', f'{w!r} s is not a whole multiple of dt = {dt!r} s')
        if self.check_every < 1:
            raise ConfigError(source, 'window_check_every', f'must be >= 1 cycle, got {self.check_every!r}')
        if not w:
            return
        r = self.runup_duration
        if not (math.isfinite(r) and r > 0.0):
            raise ConfigError(source, 'runup_duration', f'must be > 0 s with a window, got {r!r}')
        if abs(r / sample_period - round(r / sample_period)) > _WHOLE * max(1.0, r / sample_period):
            raise ConfigError(source, 'runup_duration',
                              f'{r!r} s is not a whole number of samples of {sample_period!r} s')


def runup(d0: float, x: float, v: float, samples: int, sample_period: float) -> np.ndarray:
    """The run-up's commands at t = j Ts, j = 0 .. samples - 1 (the window's first sample follows at T).

    Args:
        d0: Start, at rest (m).
        x: Position at the window's start (m).
        v: Velocity there (m/s); the acceleration there is zero (linear interpolation).
        samples: T_run / Ts, >= 1.
        sample_period: Ts (s).

    Returns:
        Shape ``(samples,)`` (m); the first is exactly d0.
    """
    h, g = _runup_shapes(samples)
    return d0 + (x - d0) * h + v * samples * sample_period * g


@functools.lru_cache(maxsize=8)
def _runup_shapes(samples: int) -> tuple[np.ndarray, np.ndarray]:
    """h and g at tau = j / samples, j = 0 .. samples - 1, read-only: every windowed cycle's run-up uses them."""
    tau = np.arange(samples) / samples
    h, g = quintic_rise(tau), _g(tau)
    h.flags.writeable = g.flags.writeable = False
    return h, g


def runup_state(d0: float, x: float, v: float, duration: float,
                tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position (m), velocity (m/s) and acceleration (m/s^2) of the continuous run-up at ``tau`` in [0, 1]
    (any shape; the results have its shape)."""
    T, X = duration, x - d0
    h = (quintic_rise(tau), (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T,
         (60 * tau - 180 * tau**2 + 120 * tau**3) / T**2)
    g = (_g(tau), (-12 * tau**2 + 28 * tau**3 - 15 * tau**4) / T,
         (-24 * tau + 84 * tau**2 - 60 * tau**3) / T**2)
    return d0 + X * h[0] + v * T * g[0], X * h[1] + v * T * g[1], X * h[2] + v * T * g[2]


def runup_peaks(d0: float, x: float, v: float, duration: float) -> tuple[float, float]:
    """Largest |velocity| (m/s) and |acceleration| (m/s^2) of the continuous run-up, exactly: the velocity is a
    quartic in tau and the acceleration a cubic, so their extrema lie at the end points or where the next
    derivative vanishes (the acceleration is tau times a quadratic, the jerk a quadratic)."""
    X, vT = x - d0, v * duration
    # acceleration T^2 = tau (a0 + a1 tau + a2 tau^2); jerk T^3 = b0 + b1 tau + b2 tau^2
    acc_roots = _roots_in_unit(60 * X - 24 * vT, -180 * X + 84 * vT, 120 * X - 60 * vT)
    jerk_roots = _roots_in_unit(60 * X - 24 * vT, -360 * X + 168 * vT, 360 * X - 180 * vT)
    T = duration
    # runup_state's velocity and acceleration, in floats: this runs once per windowed cycle
    vel = max(abs(X * (30 * t**2 - 60 * t**3 + 30 * t**4) / T + vT * (-12 * t**2 + 28 * t**3 - 15 * t**4) / T)
              for t in (0.0, 1.0, *acc_roots))
    acc = max(abs(X * (60 * t - 180 * t**2 + 120 * t**3) / T**2 + vT * (-24 * t + 84 * t**2 - 60 * t**3) / T**2)
              for t in (0.0, 1.0, *jerk_roots))
    return vel, acc


def runup_refusal(d0: float, history: np.ndarray, span: LoadSpan, samples_per_step: int, dt: float,
                  config: WindowConfig) -> tuple[float, float, str]:
    """The peaks of a windowed load's run-up and why it cannot be played.

    Args:
        d0: The initial state (m).
        history: d_1 .. d_i, shape ``(i,)`` (m).
        span: The load's span (a run-up: ``span.offset > 0``).
        samples_per_step: n.
        dt: The integration step (s).
        config: The window's settings (its run-up duration and the actuator's limits).

    Returns:
        Its largest |velocity| (m/s) and |acceleration| (m/s^2), and ``''`` or the reason it is over the limits.
    """
    k0 = span.start // samples_per_step
    x = float(history[k0 - 1])
    v = float(history[k0] - x) / dt
    w = config
    vmax, amax = runup_peaks(d0, x, v, w.runup_duration)
    if vmax <= w.velocity_limit and amax <= w.acceleration_limit:
        return vmax, amax, ''
    return vmax, amax, (f'the run-up to the window\'s start (d = {x:.6g} m, v = {v:.6g} m/s in {w.runup_duration:g} s) '
                        f'needs {vmax:.4g} m/s and {amax:.4g} m/s^2, over the limits {w.velocity_limit:g} m/s, '
                        f'{w.acceleration_limit:g} m/s^2: lengthen runup_duration')


def _roots_in_unit(c0: float, c1: float, c2: float) -> list[float]:
    """Real roots of c0 + c1 t + c2 t^2 in [0, 1]."""
    scale = max(abs(c0), abs(c1), abs(c2))
    if scale == 0.0:
        return []
    if abs(c2) <= 1e-12 * scale:
        roots = [-c0 / c1] if abs(c1) > 1e-12 * scale else []
    else:
        disc = c1 * c1 - 4 * c2 * c0
        if disc < 0:
            return []
        q = -0.5 * (c1 + math.copysign(math.sqrt(disc), c1))  # the stable form of the quadratic formula
        roots = [q / c2] + ([c0 / q] if q != 0.0 else [])
    return [r for r in roots if 0.0 <= r <= 1.0]


def quintic_rise(tau: np.ndarray) -> np.ndarray:
    """h(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5: from 0 to 1 with no velocity or acceleration at either end."""
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def _g(tau: np.ndarray) -> np.ndarray:
    return tau**3 * (-4.0 + 7.0 * tau - 3.0 * tau**2)


@dataclass(frozen=True)
class LoadSpan:
    """Where a load's samples sit in the test's history.

    Attributes:
        offset: Index in the load of the first sample on the history (the run-up's length; 0 for a full
            restart).
        start: Its index on the history, counted in samples from d_0 at t = 0 (0 for a full restart).
        end: The history index of the load's last sample, d_i: ``n i``.
    """

    offset: int
    start: int
    end: int

    def slice_of(self, lo: int, hi: int) -> slice:
        """The load's samples for history indices lo .. hi (inclusive)."""
        return slice(self.offset + lo - self.start, self.offset + hi - self.start + 1)


def shared(current: LoadSpan, previous: LoadSpan) -> tuple[slice, slice] | None:
    """The samples two loads share on the history, compared by the repeatability check: slices of the current
    and of the previous load, of equal length; ``None`` when they share none.

    Run-ups are never compared. Nor is the first half of a windowed current load: two windows start one step
    apart, each from its own run-up, and the loading system's transient after the run-up (``exp(-zeta wn t)``,
    80/s for the paper's actuator) would be counted as the specimen's non-repeatability. Over full restarts
    this is the paper's shared history 0 .. n (i-1).
    """
    lo, hi = max(current.start, previous.start), min(current.end, previous.end)
    if current.offset:
        lo = max(lo, current.start + (current.end - current.start) // 2)
    if hi < lo:
        return None
    return current.slice_of(lo, hi), previous.slice_of(lo, hi)


def window_check_error(force: float, check_force: float, force_floor: float) -> float:
    """|F_window - F_check| / max(|F_check|, F_floor): the check's disagreement at d_i (-)."""
    return abs(force - check_force) / max(abs(check_force), force_floor)
