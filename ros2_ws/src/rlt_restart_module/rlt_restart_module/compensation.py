"""Compensation of the loading system's lag in a restart cycle, pure Python (numpy/scipy).

A restart cycle's whole load trajectory is known before it starts, and the next cycle replays it plus one step.
Two compensators use that (the conventional RTHT's causal ones are in :mod:`rlt_restart_module.rtht_compensation`):

* **inverse** (feedforward, non-causal): the desired path p(t) is a C^2 cubic spline through the targets (a window's
  run-up is a quintic from rest matching p, p' and p'' at the window's start) and the command is the inverse of a
  second-order model with a pure delay,

      u_j = p(t_j + Ts/2 + tau) + Q[(2 zeta / wn) p' + p'' / wn^2](t_j + Ts/2 + tau),

  where the half sample is the zero-order hold's lag and Q a zero-phase low-pass (second-order Butterworth run
  forwards and backwards) that bounds the inverse's gain at high frequency;
* **ilc** (iterative learning across restarts): on top of the inverse, a learned correction c per history sample,
  ``c <- Q(c + gamma L e)`` after each load, with e = p - x the measured tracking error over the history the load
  played and L the model's inverse (so the learning converges for model errors well beyond 20 % with gamma < 1,
  Bristow, Tharayil & Alleyne 2006). A new tail has no correction yet: it comes from the inverse. The error is
  watched over the history two successive loads share: growth for ``divergence_cycles`` loads in a row is
  divergence, and the compensator falls back to the inverse for the rest of the test.

Times: load sample j is at load time ``j Ts``; a load's history part starts at load sample ``span.offset``, which is
history sample ``span.start`` (:class:`~rlt_restart_module.window.LoadSpan`). The measured displacement of sample k
is read before command k acts (the actuator model's convention), so it answers the commands before it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from rlt_common.errors import ConfigError
from rlt_common.safety import first_breach
from rlt_restart_module.window import LoadSpan, runup_state

#: Knots of the targets before a window's start that its spline is fitted through: a cubic spline's
#: dependence on a knot decays by 2 - sqrt(3) = 0.27 per knot, so 24 knots back change the window by < 1e-13.
SPLINE_KNOTS_BEFORE = 24


def preload_scipy() -> None:
    """Import the parts of scipy that compensation and identification use, before a test that needs them.

    They are imported where they are used, not with this module: ``scipy.signal`` alone costs a node about
    1.3 s of CPU at start-up (it imports ``scipy.stats``), and most runs compensate nothing. A run that does
    compensate imports them while it is built, so its first load does not wait for them.
    """
    import scipy.interpolate  # noqa: F401
    import scipy.linalg  # noqa: F401
    import scipy.optimize  # noqa: F401
    import scipy.signal  # noqa: F401


class Compensation(StrEnum):
    """How the restart node compensates the loading system's lag (``compensation`` parameter)."""

    NONE = 'none'  #: the targets' linear interpolation is the command (the paper)
    INVERSE = 'inverse'  #: feedforward inverse of the actuator model on a smooth path (restart loading)
    ILC = 'ilc'  #: the inverse plus iterative learning across restart cycles (restart loading)
    POLYNOMIAL = 'polynomial'  #: cubic extrapolation of the targets one lag ahead (conventional RTHT)
    ATS = 'ats'  #: the adaptive time series compensator of Chae et al. 2013 (conventional RTHT)


#: The compensators of each method; ``none`` is the paper's for both.
RLT_COMPENSATION = (Compensation.NONE, Compensation.INVERSE, Compensation.ILC)
RTHT_COMPENSATION = (Compensation.NONE, Compensation.POLYNOMIAL, Compensation.ATS)


@dataclass(frozen=True)
class ActuatorModel:
    """The loading system's model: ``G(s) = wn^2 e^(-s tau) / (s^2 + 2 zeta wn s + wn^2)``.

    Attributes:
        natural_frequency: wn (rad/s), > 0.
        damping_ratio: zeta (-), > 0.
        delay: tau, a pure delay (s), >= 0.
    """

    natural_frequency: float
    damping_ratio: float
    delay: float = 0.0

    def __post_init__(self) -> None:
        for name, value, low in (('compensator_natural_frequency', self.natural_frequency, 0.0),
                                 ('compensator_damping_ratio', self.damping_ratio, 0.0)):
            if not (math.isfinite(value) and value > low):
                raise ConfigError('restart_node', name, f'must be > 0, got {value!r}')
        if not (math.isfinite(self.delay) and self.delay >= 0.0):
            raise ConfigError('restart_node', 'compensator_delay', f'must be >= 0 s, got {self.delay!r}')

    @property
    def lag(self) -> float:
        """The low-frequency lag 2 zeta / wn + tau (s)."""
        return 2.0 * self.damping_ratio / self.natural_frequency + self.delay

    def frequency_response(self, omega: np.ndarray) -> np.ndarray:
        """G(j omega) at ``omega`` (rad/s, any shape); complex, the same shape."""
        s = 1j * np.asarray(omega, dtype=float)
        wn, z = self.natural_frequency, self.damping_ratio
        return wn * wn * np.exp(-s * self.delay) / (s * s + 2 * z * wn * s + wn * wn)


@dataclass(frozen=True)
class CompensationConfig:
    """Settings of the restart compensators.

    Attributes:
        mode: :class:`Compensation` (restart loading: none, inverse or ilc).
        model: The model the test starts with (the identified one replaces it once the fit is confident).
        q_cutoff: Corner frequency of the zero-phase Q-filter (Hz), > 0 and below the Nyquist frequency.
        learning_gain: gamma of the ILC update, in (0, 2): < 1 is robust to model error.
        divergence_cycles: Loads in a row whose error over the shared history grew by more than
            ``divergence_growth`` before the ILC falls back to the inverse.
        divergence_growth: Their growth factor (> 1).
        error_floor: Tracking errors below this RMS (m) never count as growth (the noise floor).
    """

    mode: Compensation = Compensation.NONE
    model: ActuatorModel = field(default_factory=lambda: ActuatorModel(100.0, 0.8))
    q_cutoff: float = 40.0
    learning_gain: float = 0.8
    divergence_cycles: int = 3
    divergence_growth: float = 1.2
    error_floor: float = 1e-7

    def validate(self, sample_period: float, source: str = 'restart_node') -> None:
        """Refuse settings the compensators cannot run with, naming the parameter.

        Raises:
            ConfigError: a Q cutoff at or above Nyquist, a learning gain outside (0, 2), bad divergence settings.
        """
        nyquist = 0.5 / sample_period
        if not (math.isfinite(self.q_cutoff) and 0.0 < self.q_cutoff < nyquist):
            raise ConfigError(source, 'compensator_q_cutoff',
                              f'{self.q_cutoff!r} Hz must be > 0 and below the Nyquist frequency {nyquist:g} Hz')
        if not (0.0 < self.learning_gain < 2.0):
            raise ConfigError(source, 'ilc_gain', f'must be in (0, 2), got {self.learning_gain!r}')
        if self.divergence_cycles < 1:
            raise ConfigError('CompensationConfig', 'divergence_cycles',
                              f'must be >= 1, got {self.divergence_cycles!r}')
        if not self.divergence_growth > 1.0:
            raise ConfigError('CompensationConfig', 'divergence_growth', f'must be > 1, got {self.divergence_growth!r}')


def quintic_runup(d0: float, x: float, v: float, a: float, duration: float,
                  t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The run-up from rest at d0 (t = 0) to position x, velocity v and acceleration a at t = ``duration``.

    ``p = d0 + X h + V T g + A T^2 k`` with ``k = tau^3 (1 - tau)^2 / 2`` added to the window's shapes h and g
    (:mod:`rlt_restart_module.window`): k and k' vanish at both ends, k''(1) = 1, k''(0) = 0.

    Args:
        t: Times (s), any shape; clipped to [0, duration] (held at the ends' states outside).

    Returns:
        p (m), p' (m/s), p'' (m/s^2), each the shape of ``t``.
    """
    T = duration
    tau = np.clip(np.asarray(t, dtype=float) / T, 0.0, 1.0)
    p, dp, ddp = runup_state(d0, x, v, T, tau)  # the window's run-up, to (x, v) with no acceleration
    t2, t3 = tau * tau, tau**3
    p = p + a * T * T * 0.5 * t3 * (1 - tau) ** 2
    dp = dp + a * T * 0.5 * (3 * t2 - 8 * t3 + 5 * t2 * t2)
    ddp = ddp + a * 0.5 * (6 * tau - 24 * t2 + 20 * t3)
    return p, dp, ddp


class DesiredPath:
    """The desired displacement of one load, p(t) in load time, with its first two derivatives.

    Args:
        d0: The initial state (m).
        history: d_1 .. d_i, shape ``(i,)`` (m).
        dt: The integration step (s).
        span: Where the load sits on the history.
        samples_per_step: n = dt / Ts.
        sample_period: Ts (s).
    """

    def __init__(self, d0: float, history: np.ndarray, dt: float, span: LoadSpan, samples_per_step: int,
                 sample_period: float) -> None:
        i, n = len(history), samples_per_step
        self.sample_period = sample_period
        self.offset = span.offset
        self.runup_time = span.offset * sample_period
        # load time = history time - shift
        self.shift = (span.start - span.offset) * sample_period
        k_first = 0 if not span.offset else max(0, span.start // n - SPLINE_KNOTS_BEFORE)
        knots = np.concatenate(([d0], np.asarray(history, dtype=float)))[k_first:]
        tk = (np.arange(k_first, i + 1)) * dt
        if len(knots) < 2:
            raise ValueError('a load needs at least one target')
        if len(knots) == 2:  # one step from rest: the parabola with zero slope at d_0 (constant acceleration)
            knots = np.array([knots[0], 0.75 * knots[0] + 0.25 * knots[1], knots[1]])
            tk = np.array([tk[0], 0.5 * (tk[0] + tk[1]), tk[1]])
        # From rest at t = 0 the slope is known (zero); a window's spline starts well before it (not-a-knot there)
        start_bc: tuple[int, float] | str = (1, 0.0) if k_first == 0 else 'not-a-knot'
        from scipy.interpolate import CubicSpline
        self._spline = CubicSpline(tk, knots, bc_type=(start_bc, 'not-a-knot'), extrapolate=True)
        self._d = self._spline.derivative(1)
        self._dd = self._spline.derivative(2)
        self._d0 = d0
        if span.offset:
            h0 = span.start * sample_period
            self._join = (float(self._spline(h0)), float(self._d(h0)), float(self._dd(h0)))
        self.length = n * i + 1 - span.start + span.offset

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """p (m), p' (m/s), p'' (m/s^2) at load times ``t`` (s, shape ``(m,)``, increasing)."""
        t = np.asarray(t, dtype=float)
        p, dp, ddp = np.empty_like(t), np.empty_like(t), np.empty_like(t)
        run = t < self.runup_time if self.offset else np.zeros(t.shape, dtype=bool)
        if run.any():
            x, v, a = self._join
            p[run], dp[run], ddp[run] = quintic_runup(self._d0, x, v, a, self.runup_time, t[run])
        rest = ~run
        h = t[rest] + self.shift
        p[rest], dp[rest], ddp[rest] = self._spline(h), self._d(h), self._dd(h)
        return p, dp, ddp

    def samples(self) -> np.ndarray:
        """p at the load's samples, shape ``(length,)`` (m)."""
        return self(np.arange(self.length) * self.sample_period)[0]


class QFilter:
    """The zero-phase low-pass Q: a second-order Butterworth at ``cutoff`` Hz run forwards and backwards (its
    gain is ``1 / (1 + (f / fc)^4)``, no phase), with odd extension at the ends so a linear trend passes intact."""

    def __init__(self, cutoff: float, sample_period: float) -> None:
        from scipy.signal import butter, sosfiltfilt
        self._sos = butter(2, cutoff, fs=1.0 / sample_period, output='sos')
        self._sosfiltfilt = sosfiltfilt
        self.cutoff = cutoff

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Filtered ``x`` (shape ``(m,)``); a signal shorter than the filter's padding passes unfiltered."""
        x = np.asarray(x, dtype=float)
        pad = 3 * (2 * len(self._sos) + 1)
        if len(x) <= pad:
            return x.copy()
        return self._sosfiltfilt(self._sos, x, padtype='odd', padlen=min(len(x) - 1, 200))


def inverse_terms(model: ActuatorModel, dp: np.ndarray, ddp: np.ndarray) -> np.ndarray:
    """The inverse's correction to the path: ``(2 zeta / wn) p' + p'' / wn^2`` (m), the shape of ``dp``."""
    wn = model.natural_frequency
    return (2.0 * model.damping_ratio / wn) * dp + ddp / (wn * wn)


def inverse_command(path: DesiredPath, model: ActuatorModel, q: QFilter) -> np.ndarray:
    """The feedforward inverse's commands for ``path``, shape ``(path.length,)`` (m)."""
    ts = path.sample_period
    t = np.arange(path.length) * ts + 0.5 * ts + model.delay
    p, dp, ddp = path(t)
    return p + q(inverse_terms(model, dp, ddp))


def model_inverse(model: ActuatorModel, e: np.ndarray, sample_period: float) -> np.ndarray:
    """L e: the model's inverse applied to a sampled signal e (shape ``(m,)``, m), advanced by half a sample and
    the delay (linear interpolation, the ends held): the command change that moves the output by e."""
    e = np.asarray(e, dtype=float)
    if len(e) < 3:
        return e.copy()
    de = np.gradient(e, sample_period)
    dde = np.gradient(de, sample_period)
    y = e + inverse_terms(model, de, dde)
    k = np.arange(len(e), dtype=float)
    return np.interp(k + 0.5 + model.delay / sample_period, k, y)


def limit_violation(command: np.ndarray, d0: float, sample_period: float, stroke: float, velocity: float,
                    acceleration: float, jump: float, before: tuple[float, float] | None = None) -> str:
    """The first limit a load's commands would break, from rest at ``d0``, by the actuator's own rule
    (:func:`rlt_common.safety.first_breach`); ``''`` when none.

    Args:
        command: Shape ``(m,)`` (m).
        stroke, velocity, acceleration, jump: The limits (m, m/s, m/s^2, m).
        before: The two commands before the first (m); default: at rest at ``d0``.
    """
    u = np.asarray(command, dtype=float)
    if not np.all(np.isfinite(u)):
        return f'a non-finite command at load sample {int(np.argmin(np.isfinite(u)))}'
    b = first_breach(u, before if before is not None else (d0, d0), sample_period, stroke, velocity, acceleration,
                     jump)
    if b is None:
        return ''
    return (f'{b.what} {b.value:.6g} {b.unit} at load sample {b.index} exceeds the {b.limit_name} limit '
            f'{b.limit:.6g} {b.unit}')
