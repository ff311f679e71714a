"""The conventional RTHT's causal lag compensators, pure Python: polynomial extrapolation and the adaptive time
series (ATS) compensator. A conventional test knows only the targets so far, so both predict; restart loading's
non-causal ones are in :mod:`rlt_restart_module.compensation`.

Each ramps target d_k over the step's n samples as :meth:`CycleBuilder.ramp
<rlt_restart_module.cycle_builder.CycleBuilder.ramp>` does (sample j = 1 .. n at t_{k-1} + j Ts, the last at d_k)
and compensates that ramp x^t:

* **polynomial extrapolation** (Horiuchi et al. 1999): the command at t is the cubic through the last four targets
  evaluated one lag ahead, ``u(t) = P_k(t + lead)`` (fewer targets at the start: the polynomial through those);
* **ATS** (Chae, Kazemibidokhti & Ricles 2013): ``u = a0 x^t + a1 v^t + a2 a^t`` with the target's velocity and
  acceleration by backward differences of the targets, ``v^t = (d_k - d_{k-1}) / dt`` and
  ``a^t = (d_k - 2 d_{k-1} + d_{k-2}) / dt^2``. The coefficients are re-estimated by least squares over a moving
  window of the last ``window`` seconds of commands u and measured displacement x_m: the command that produced the
  measured motion, ``u = a0 x_m + a1 x_m' + a2 x_m''``, with both signals through the same 6th-order 20-Hz
  Butterworth low-pass (so the relation is kept while the derivatives' noise is cut) and the derivatives by
  central differences. An estimate is taken only while the window's motion exceeds ``threshold``; each coefficient
  is bounded (a0 in [0.7, 1.3], a1 in [0, 0.08] s, a2 in [0, 0.0032] s^2) and its change limited to (2, 0.05 s,
  0.001 s^2) per second, the paper's Table 1 values as its authors' published script uses them. They start at
  ``a0 = 1, a1 = lead, a2 = lead^2 / 2``.

``lead`` is the model's lag, ``2 zeta / wn + tau``, plus half a sample of zero-order hold.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from rlt_restart_module.compensation import ActuatorModel

#: ATS bounds of (a0, a1, a2) and their largest change per second (Chae et al. 2013, Table 1).
ATS_BOUNDS = ((0.7, 1.3), (0.0, 0.08), (0.0, 0.0032))
ATS_RATE = (2.0, 0.05, 0.001)
#: The ATS filter: order and corner (Hz).
ATS_FILTER = (6, 20.0)


def lead_of(model: ActuatorModel, sample_period: float) -> float:
    """The lag to predict over (s): the model's ``2 zeta / wn + tau`` plus half a sample."""
    return model.lag + 0.5 * sample_period


class PolynomialExtrapolation:
    """Horiuchi's polynomial extrapolation of the targets one lag ahead.

    Args:
        lead: How far ahead (s).
        dt: The integration step (s).
        samples_per_step: n.
        initial_displacement: d_0 (m).
        order: The polynomial's degree (3: through the last four targets).
    """

    def __init__(self, lead: float, dt: float, samples_per_step: int, initial_displacement: float,
                 order: int = 3) -> None:
        self.lead, self.dt, self.n, self.order = lead, dt, samples_per_step, order
        self._d = deque([initial_displacement], maxlen=order + 1)

    def ramp(self, d_to: float) -> np.ndarray:
        """The commands of the next step's ramp to ``d_to`` (m), shape ``(n,)``."""
        self._d.append(float(d_to))
        d = np.array(self._d)
        m = len(d)
        tk = (np.arange(m) - (m - 1)) * self.dt  # the targets' times, the newest at 0
        t = (np.arange(1, self.n + 1) / self.n - 1.0) * self.dt + self.lead  # the ramp's samples, one lead on
        coef = np.polyfit(tk, d, m - 1) if m > 1 else d
        return np.polyval(coef, t)


class AdaptiveTimeSeries:
    """The ATS compensator (see the module's text).

    Args:
        lead: The initial lag estimate (s).
        dt: The integration step (s).
        samples_per_step: n.
        sample_period: Ts (s).
        initial_displacement: d_0 (m).
        window: The moving window (s).
        threshold: Least peak-to-peak measured motion in the window for an estimate (m).
    """

    def __init__(self, lead: float, dt: float, samples_per_step: int, sample_period: float,
                 initial_displacement: float, window: float = 1.0, threshold: float = 1e-4) -> None:
        self.dt, self.n, self.ts, self.d0 = dt, samples_per_step, sample_period, initial_displacement
        self.coefficients = np.array([1.0, lead, 0.5 * lead * lead])
        self.window = max(8, round(window / sample_period))
        self.threshold = threshold
        self._d = deque([initial_displacement] * 3, maxlen=3)
        from scipy.signal import butter, sosfilt, sosfilt_zi
        self._sosfilt = sosfilt
        self._sos = butter(ATS_FILTER[0], ATS_FILTER[1], fs=1.0 / sample_period, output='sos')
        zi = sosfilt_zi(self._sos)
        self._zu, self._zx = zi * initial_displacement, zi * initial_displacement
        self._u: deque[float] = deque(maxlen=self.window)
        self._x: deque[float] = deque(maxlen=self.window)
        self.history: list[tuple[int, float, float, float]] = []  # (sample, a0, a1, a2) after each update
        self._samples = 0

    def ramp(self, d_to: float) -> np.ndarray:
        """The commands of the next step's ramp to ``d_to`` (m), shape ``(n,)``."""
        prev2, prev = self._d[-2], self._d[-1]
        self._d.append(float(d_to))
        x = prev + (d_to - prev) * np.arange(1, self.n + 1) / self.n
        v = (d_to - prev) / self.dt
        a = (d_to - 2.0 * prev + prev2) / (self.dt * self.dt)
        a0, a1, a2 = self.coefficients
        return a0 * (x - self.d0) + self.d0 + a1 * v + a2 * a

    def observe(self, command: np.ndarray, measured: np.ndarray) -> None:
        """Take a ramp's commands and measured displacement (each shape ``(n,)``, m) and re-estimate."""
        uf, self._zu = self._sosfilt(self._sos, np.asarray(command, dtype=float), zi=self._zu)
        xf, self._zx = self._sosfilt(self._sos, np.asarray(measured, dtype=float), zi=self._zx)
        self._u.extend(uf)
        self._x.extend(xf)
        elapsed = len(command) * self.ts
        self._samples += len(command)
        if len(self._x) < self.window:
            return
        x = np.array(self._x)
        if float(x.max() - x.min()) < self.threshold:
            return
        u = np.array(self._u)
        dx = np.gradient(x, self.ts)
        ddx = np.gradient(dx, self.ts)
        cut = slice(2, -2)  # the differences at the window's ends are one-sided
        basis = np.column_stack((x[cut] - self.d0, dx[cut], ddx[cut]))
        est, *_ = np.linalg.lstsq(basis, u[cut] - self.d0, rcond=None)
        if not np.all(np.isfinite(est)):
            return
        for k, ((lo, hi), rate) in enumerate(zip(ATS_BOUNDS, ATS_RATE)):
            step = float(np.clip(est[k] - self.coefficients[k], -rate * elapsed, rate * elapsed))
            self.coefficients[k] = min(max(self.coefficients[k] + step, lo), hi)
        a0, a1, a2 = (float(c) for c in self.coefficients)
        self.history.append((self._samples, a0, a1, a2))

