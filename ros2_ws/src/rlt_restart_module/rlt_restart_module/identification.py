"""Identification of the loading system from a test's own records, pure Python (scipy least squares).

The model is the actuator's: the second-order system ``wn^2 / (s^2 + 2 zeta wn s + wn^2)`` behind a pure delay tau,
discretised exactly with a zero-order hold at Ts, started at rest (every restart load starts at rest at d_0). The
fit is the output error: the parameters theta = (wn, zeta, tau) minimise ``sum (x_k - x_hat_k(theta))^2`` over the
recorded command u and measured displacement x, with :func:`scipy.optimize.least_squares` (trust-region
reflective, bounded). The delay is exact for the held command, a whole number of samples or not
(:func:`simulate`).

The uncertainty is the classical one of nonlinear least squares: ``cov = s^2 (J^T J)^-1`` with
``s^2 = SSR / (N - 3)`` and J the Jacobian at the optimum; it is meaningful for white measurement noise. The
fit is *confident* when each parameter's standard deviation is within ``relative`` of its value (the delay within
``delay_std`` s), and it is never confident with fewer than ``min_samples`` samples or without motion.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from rlt_restart_module.compensation import ActuatorModel

#: Bounds of the fit: wn (rad/s), zeta (-), tau (s).
LOWER = (1.0, 0.02, 0.0)
UPPER = (1.0e4, 5.0, 0.05)


@dataclass(frozen=True)
class ModelFit:
    """One identification.

    Attributes:
        model: The fitted model.
        natural_frequency_std: Standard deviation of wn (rad/s).
        damping_ratio_std: Of zeta (-).
        delay_std: Of tau (s).
        residual_rms: RMS of x - x_hat at the optimum (m).
        samples: Samples fitted.
        confident: Within the confidence bounds (see the module's text).
        seconds: Wall time of the fit (s).
    """

    model: ActuatorModel
    natural_frequency_std: float
    damping_ratio_std: float
    delay_std: float
    residual_rms: float
    samples: int
    confident: bool
    seconds: float = 0.0


def simulate(model: ActuatorModel, command: np.ndarray, sample_period: float, x0: float) -> np.ndarray:
    """The model's displacement at each sample, read before that sample's command acts, from rest at ``x0``.

    The delay is exact for a zero-order-hold command: with tau = (m + eps) Ts, over each sample interval the plant
    sees the command of m + 1 samples back for eps Ts, then that of m samples back, so
    ``x_{k+1} = A x_k + G((1 - eps) Ts) u_{k-m} + e^{A (1 - eps) Ts} G(eps Ts) u_{k-m-1}`` with
    ``G(t) = int_0^t e^{A s} ds B``. The output is continuously differentiable in tau (a fit has no kinks at whole
    samples, where interpolating the command would put them).

    Args:
        command: u, shape ``(m,)`` (m); before the first sample the command was ``x0``.

    Returns:
        Shape ``(m,)`` (m).
    """
    u = np.asarray(command, dtype=float) - x0
    wn, z, ts = model.natural_frequency, model.damping_ratio, sample_period
    lag = model.delay / ts
    m = int(math.floor(lag + 1e-12))
    eps = min(max(lag - m, 0.0), 1.0)
    phi_late, b_now = _zoh(wn, z, (1.0 - eps) * ts)
    b_prev = phi_late @ _zoh(wn, z, eps * ts)[1] if eps else np.zeros(2)
    full = _zoh(wn, z, ts)[0]
    # d_k from w = u delayed m samples through (zI - A)^-1 (b_now + b_prev z^-1), first row; from rest
    den = np.array([1.0, -np.trace(full), np.linalg.det(full)])
    a01, a11 = full[0, 1], full[1, 1]
    num = np.array([0.0, b_now[0], a01 * b_now[1] - a11 * b_now[0] + b_prev[0], a01 * b_prev[1] - a11 * b_prev[0]])
    w = np.concatenate((np.zeros(m), u[:len(u) - m])) if m else u
    from scipy.signal import lfilter
    return x0 + lfilter(num, den, w)


def _zoh(wn: float, zeta: float, t: float) -> tuple[np.ndarray, np.ndarray]:
    """``e^{A t}`` and ``int_0^t e^{A s} ds B`` of the second-order actuator (Van Loan's augmented exponential)."""
    aug = np.zeros((3, 3))
    aug[0, 1] = 1.0
    aug[1, 0], aug[1, 1], aug[1, 2] = -wn * wn, -2.0 * zeta * wn, wn * wn
    from scipy.linalg import expm
    e = expm(aug * t)
    return e[:2, :2], e[:2, 2]


def identify(command: np.ndarray, measured: np.ndarray, sample_period: float, initial: ActuatorModel,
             x0: float | None = None, relative: float = 0.01, delay_std: float = 2e-4, min_samples: int = 200,
             max_samples: int = 6000) -> ModelFit | None:
    """Fit (wn, zeta, tau) to a load that started at rest at ``measured[0]``.

    Args:
        command: u, shape ``(m,)`` (m).
        measured: x, shape ``(m,)`` (m), sample k read before u_k acts.
        sample_period: Ts (s).
        initial: The starting point of the search (the model in use).
        x0: The rest position the load started from (m); default ``measured[0]``.
        relative: Largest relative standard deviation of wn and zeta for a confident fit.
        delay_std: Largest standard deviation of tau for a confident fit (s).
        min_samples: Fewer samples are not fitted (``None``).
        max_samples: Only the first ``max_samples`` are fitted (the cost of a fit is linear in them).

    Returns:
        The fit, or ``None`` when there is too little data or no motion to fit.

    Raises:
        ValueError: If the arrays differ in shape.
    """
    u = np.asarray(command, dtype=float)
    x = np.asarray(measured, dtype=float)
    if u.shape != x.shape or u.ndim != 1:
        raise ValueError(f'command {u.shape} and measured {x.shape} must be of one shape (m,)')
    u, x = u[:max_samples], x[:max_samples]
    if len(u) < min_samples or not np.all(np.isfinite(u)) or not np.all(np.isfinite(x)):
        return None
    x0 = float(x[0]) if x0 is None else float(x0)
    motion = float(np.sqrt(np.mean((x - x0) ** 2)))
    if motion == 0.0:
        return None
    t0 = time.perf_counter()
    scale = np.array([initial.natural_frequency, initial.damping_ratio, max(initial.delay, sample_period)])

    def residual(theta: np.ndarray) -> np.ndarray:
        wn, z, tau = theta * scale
        return (simulate(ActuatorModel(wn, z, tau), u, sample_period, x0) - x) / motion

    start = np.clip(np.array([initial.natural_frequency, initial.damping_ratio, initial.delay]),
                    np.array(LOWER) + 1e-12, np.array(UPPER) - 1e-12) / scale
    from scipy.optimize import least_squares
    sol = least_squares(residual, start, bounds=(np.array(LOWER) / scale, np.array(UPPER) / scale),
                        x_scale='jac', xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200)
    theta = sol.x * scale
    dof = max(len(u) - 3, 1)
    s2 = 2.0 * float(sol.cost) / dof * motion**2  # back in m^2
    jac = sol.jac * motion / scale  # d x_hat / d theta (m per unit of each parameter)
    try:
        cov = s2 * np.linalg.inv(jac.T @ jac)
        std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        std = np.full(3, math.inf)
    model = ActuatorModel(float(theta[0]), float(theta[1]), float(theta[2]))
    confident = bool(np.all(np.isfinite(std)) and std[0] <= relative * theta[0] and std[1] <= relative * theta[1]
                     and std[2] <= delay_std)
    return ModelFit(model, float(std[0]), float(std[1]), float(std[2]), math.sqrt(s2 * dof / len(u)), len(u),
                    confident, time.perf_counter() - t0)


def excitation(duration: float, amplitude: float, max_frequency: float, sample_period: float,
               min_frequency: float = 0.5) -> np.ndarray:
    """A pre-test identification run's motion about d_0 = 0: a linear chirp from ``min_frequency`` to
    ``max_frequency`` (Hz) of ``amplitude`` (m), faded in and out over a tenth of ``duration`` (s) each with
    ``sin^2`` envelopes, so that it starts and ends at rest with no velocity or acceleration step.

    Returns:
        Shape ``(round(duration / Ts),)`` (m); add d_0.
    """
    n = max(2, round(duration / sample_period))
    t = np.arange(n) * sample_period
    T = n * sample_period
    rate = (max_frequency - min_frequency) / T
    phase = 2.0 * np.pi * (min_frequency * t + 0.5 * rate * t * t)
    fade = np.clip(np.minimum(t, T - t) / (0.1 * T), 0.0, 1.0)
    return amplitude * np.sin(0.5 * np.pi * fade) ** 2 * np.sin(phase)


class PretestRun:
    """A pre-test identification run: its commands (:func:`excitation` about d_0) and the measured displacement
    as it comes back.

    Args:
        duration, amplitude, max_frequency: Of :func:`excitation` (s, m, Hz).
        sample_period: Ts (s).
        initial_displacement: d_0 (m).
    """

    def __init__(self, duration: float, amplitude: float, max_frequency: float, sample_period: float,
                 initial_displacement: float) -> None:
        self.command = initial_displacement + excitation(duration, amplitude, max_frequency, sample_period)
        self.measured = np.full(len(self.command), math.nan)
        self._filled = 0

    def take(self, first: int, displacement: np.ndarray) -> bool:
        """Measured samples ``first ..`` of the run (m); True once the whole run is measured."""
        self.measured[first:first + len(displacement)] = displacement
        self._filled += len(displacement)
        return self._filled >= len(self.command)
