"""The restart compensator's state over a test, pure Python: the model in use, the learned corrections, the
divergence watch and the identification schedule (the numerics are in :mod:`rlt_restart_module.compensation` and
:mod:`rlt_restart_module.identification`).

The stream core asks :meth:`RestartCompensator.command` for each load's commands before the load is queued, and
hands :meth:`RestartCompensator.observe` the load's measured displacement once it is measured. Every mode reports
the load's tracking error against its desired path; with ``none`` the desired path is the command itself (the
targets' linear interpolation), so the figure means the same in every mode.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from rlt_restart_module.compensation import (
    ActuatorModel,
    Compensation,
    CompensationConfig,
    DesiredPath,
    QFilter,
    inverse_command,
    model_inverse,
    preload_scipy,
)
from rlt_restart_module.identification import ModelFit, identify
from rlt_restart_module.window import LoadSpan, shared

#: Steps after a run-up over which the learned correction fades in (a half cosine).
TAPER_STEPS = 3


@dataclass(frozen=True)
class LoadTracking:
    """How one load tracked its desired path.

    Attributes:
        cycle: The cycle.
        attempt: The attempt.
        mode: The compensation the load was commanded with (an ILC that fell back says ``inverse``).
        model: The model its commands used (``None`` without compensation).
        tracking_error: rms(x - p) / rms(p - d_0) over the load's history part (-); NaN without motion.
        tracking_rms: rms(x - p) there (m).
        desired_rms: rms(p - d_0) there (m).
        samples: The history part's samples.
        fit: The identification made from this load, if one was due.
        fallback: Why the learning stopped at this load ('' if it did not).
        seconds: Wall time of the compensator for this load: its commands and its observation (s).
    """

    cycle: int
    attempt: int
    mode: Compensation
    model: ActuatorModel | None
    tracking_error: float
    tracking_rms: float
    desired_rms: float = 0.0
    samples: int = 0
    fit: ModelFit | None = None
    fallback: str = ''
    seconds: float = 0.0


class RestartCompensator:
    """Commands and learning of the restart compensators over one test.

    Args:
        config: The settings (``config.mode`` none, inverse or ilc).
        samples_per_step: n = dt / Ts.
        sample_period: Ts (s).
        dt: The integration step (s).
        initial_displacement: d_0 (m).
        identify_every: Fit the model from the first load long enough for a fit
            (:func:`~rlt_restart_module.identification.identify`'s ``min_samples``) and every K-th load after the
            last fit; 0: never.
        fitting: Fit the pre-test identification run too (a plan, whose measurements are its commands, does not).
    """

    def __init__(self, config: CompensationConfig, samples_per_step: int, sample_period: float, dt: float,
                 initial_displacement: float, identify_every: int = 0, fitting: bool = True) -> None:
        config.validate(sample_period)
        self.config = config
        self.mode = config.mode
        self.model = config.model
        self.n, self.ts, self.dt, self.d0 = samples_per_step, sample_period, dt, initial_displacement
        self.identify_every, self.fitting = identify_every, fitting
        # scipy (its filters, the identification's fit) is imported here, before the test, and only when used
        self.q = QFilter(config.q_cutoff, sample_period) if self.active else None
        if self.active or identify_every:
            preload_scipy()
        self._correction = np.zeros(1024)  # the ILC's learned command change per history sample (m)
        self._learned_end = 0  # history samples below this have been learned
        self._previous: tuple[LoadSpan, np.ndarray] | None = None  # the last load's span and its error
        self._growth = 0
        self._loads = 0
        self._seconds = 0.0
        self.fits: list[tuple[int, ModelFit]] = []  # (cycle, fit) of every identification
        self.fallback = ''

    @property
    def latest_fit(self) -> tuple[int, ModelFit] | None:
        """The latest identification and the cycle whose load gave it."""
        return self.fits[-1] if self.fits else None

    @property
    def active(self) -> bool:
        """Commands differ from the targets' interpolation."""
        return self.mode is not Compensation.NONE

    def command(self, history: np.ndarray, span: LoadSpan, linear: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The load's commands and its desired path.

        Args:
            history: d_1 .. d_i, shape ``(i,)`` (m).
            span: Where the load sits on the history.
            linear: The uncompensated load (the targets' interpolation, a run-up first when windowed), shape
                ``(m,)`` (m).

        Returns:
            ``(commands, desired)``, each shape ``(m,)`` (m); without compensation both are ``linear``.
        """
        if not self.active:
            return linear, linear
        t0 = time.perf_counter()
        path = DesiredPath(self.d0, history, self.dt, span, self.n, self.ts)
        if path.length != len(linear):
            raise AssertionError(f'desired path of {path.length} samples for a load of {len(linear)}')
        assert self.q is not None  # made with the compensator when it is active
        u = inverse_command(path, self.model, self.q)
        if self.mode is Compensation.ILC:
            u[span.offset:] += self._learned(span)
        self._seconds = time.perf_counter() - t0
        return u, path.samples()

    def observe(self, cycle: int, attempt: int, span: LoadSpan, command: np.ndarray, desired: np.ndarray,
                measured: np.ndarray, replay: bool = False) -> LoadTracking:
        """Learn from a measured load.

        Args:
            span: Where it sat on the history.
            command: Its commands, shape ``(m,)`` (m).
            desired: Its desired path, shape ``(m,)`` (m).
            measured: Its measured displacement, shape ``(m,)`` (m).
            replay: The load played the previous load's commands again: it teaches nothing new (learning from it
                would apply the same error twice, doubling the gain) and is not a learning iteration to watch.
        """
        t0 = time.perf_counter()
        model = self.model if self.active else None
        mode = self.mode
        e = np.asarray(desired, dtype=float) - np.asarray(measured, dtype=float)
        part = e[span.offset:]
        rms = math.sqrt(float(np.mean(part * part)))
        scale = math.sqrt(float(np.mean((desired[span.offset:] - self.d0) ** 2)))
        err = rms / scale if scale > 0 else math.nan
        fallback = ''
        if self.mode is Compensation.ILC and not replay:
            fallback = self._watch(span, e)
            if not fallback:
                self._learn(span, e)
            self._previous = (span, e)
        fit = None
        if self.identify_every and (not self.fits or self._loads >= self.identify_every):
            fit = identify(command, measured, self.ts, self.model, x0=self.d0)
            if fit is not None:
                self._loads = 0
                self.fits.append((cycle, fit))
                if fit.confident and self.active:
                    self.model = fit.model
        self._loads += 1  # since the last fit
        seconds = self._seconds + time.perf_counter() - t0
        self._seconds = 0.0
        return LoadTracking(cycle, attempt, mode, model, err, rms, scale, len(part), fit, fallback, seconds)

    def pretest(self, command: np.ndarray, measured: np.ndarray) -> ModelFit | None:
        """Identify the model from a pre-test identification run (commands and measured displacement, each shape
        ``(m,)``, m, from rest at d_0); a confident fit becomes the compensator's model."""
        fit = identify(command, measured, self.ts, self.model, x0=self.d0, max_samples=len(command)) \
            if self.fitting else None
        if fit is not None:
            self.fits.append((0, fit))
            if fit.confident:
                self.model = fit.model
        return fit

    def _watch(self, span: LoadSpan, e: np.ndarray) -> str:
        """Divergence: the error over the history shared with the previous load grew ``divergence_cycles`` times
        in a row by more than ``divergence_growth``; the learning stops and the inverse goes on alone."""
        if self._previous is None:
            return ''
        pspan, pe = self._previous
        both = shared(span, pspan)
        if both is None:
            return ''
        now, before = e[both[0]], pe[both[1]]
        r_now, r_before = math.sqrt(float(np.mean(now * now))), math.sqrt(float(np.mean(before * before)))
        c = self.config
        grew = r_now > c.error_floor and r_now > c.divergence_growth * r_before
        self._growth = self._growth + 1 if grew else 0
        if self._growth < c.divergence_cycles:
            return ''
        self.mode = Compensation.INVERSE
        self._correction[:] = 0.0
        self._learned_end = 0
        self.fallback = (f'the learning diverged: the tracking error over the shared history grew {self._growth} '
                         f'loads in a row (to {r_now:.3g} m RMS); the inverse goes on alone')
        return self.fallback

    def _learn(self, span: LoadSpan, e: np.ndarray) -> None:
        """c <- Q(c + gamma L e) over the history this load played."""
        lo, hi = span.start, span.end + 1
        if hi > len(self._correction):
            grown = np.zeros(max(hi, 2 * len(self._correction)))
            grown[:len(self._correction)] = self._correction
            self._correction = grown
        step = self.config.learning_gain * model_inverse(self.model, e[span.offset:], self.ts)
        assert self.q is not None  # learning is the ILC's, an active compensator
        self._correction[lo:hi] = self.q(self._learned(span) + step)
        self._learned_end = max(self._learned_end, hi)

    def _learned(self, span: LoadSpan) -> np.ndarray:
        """The learned correction over a load's history part, shape ``(span.end - span.start + 1,)`` (m).

        Beyond what has been learned (the new tail) it goes on along the last step's straight line: the correction
        is a smooth filter of the path, and the force is read at the tail's end. After a run-up it fades in over
        :data:`TAPER_STEPS` steps (a half cosine): what was learned there belonged to loads that ran through it, and
        a step in the command would jolt the specimen (a window's first half is never judged).
        """
        lo, hi = span.start, span.end + 1
        c = np.zeros(hi - lo)
        known = min(hi, self._learned_end) - lo
        if known > 0:
            c[:known] = self._correction[lo:lo + known]
            if known < len(c):
                m = min(known, self.n)
                slope = (c[known - 1] - c[known - m]) / (m - 1) if m > 1 else 0.0
                c[known:] = c[known - 1] + slope * np.arange(1, len(c) - known + 1)
        if span.offset:
            fade = min(len(c), TAPER_STEPS * self.n)
            c[:fade] *= 0.5 * (1.0 - np.cos(np.pi * np.arange(fade) / fade))
        return c


def command_change(now: np.ndarray, before: np.ndarray, d0: float) -> float:
    """``rms(now - before) / rms(before - d0)``: how much two loads' commands over the same history differ, relative
    to the motion (-); ``inf`` if ``before`` has no motion but they differ, 0 if neither moves."""
    change = float(np.sqrt(np.mean((now - before) ** 2)))
    motion = float(np.sqrt(np.mean((before - d0) ** 2)))
    return change / motion if motion > 0 else (math.inf if change > 0 else 0.0)


def force_fields(tracking: LoadTracking | None, latest: tuple[int, ModelFit] | None, replays: int,
                 mode: Compensation = Compensation.NONE) -> dict[str, Any]:
    """The compensation fields of an ``rlt_msgs/RestoringForce`` (and of the offline record), by name.

    Args:
        tracking: The tracking of the load that gave the force (``None``: not known, e.g. the conventional RTHT).
        latest: The latest identification so far, with the step whose load gave it.
        replays: Loads of the step played again.
        mode: The compensator, where ``tracking`` is not known.
    """
    nan = math.nan
    model = tracking.model if tracking is not None else None
    out: dict[str, Any] = {
        'compensation': tracking.mode.value if tracking is not None else mode.value,
        'tracking_rms': tracking.tracking_rms if tracking is not None else nan,
        'desired_rms': tracking.desired_rms if tracking is not None else nan,
        'tracking_samples': tracking.samples if tracking is not None else 0,
        'model_natural_frequency': model.natural_frequency if model else nan,
        'model_damping_ratio': model.damping_ratio if model else nan,
        'model_delay': model.delay if model else nan,
        'fit_step': 0, 'fit_natural_frequency': nan, 'fit_natural_frequency_std': nan, 'fit_damping_ratio': nan,
        'fit_damping_ratio_std': nan, 'fit_delay': nan, 'fit_delay_std': nan, 'fit_confident': False,
        'compensator_time': tracking.seconds if tracking is not None else 0.0, 'replays': replays}
    if latest is not None:
        step, fit = latest
        out.update({'fit_step': step, 'fit_natural_frequency': fit.model.natural_frequency,
                    'fit_natural_frequency_std': fit.natural_frequency_std,
                    'fit_damping_ratio': fit.model.damping_ratio, 'fit_damping_ratio_std': fit.damping_ratio_std,
                    'fit_delay': fit.model.delay, 'fit_delay_std': fit.delay_std, 'fit_confident': fit.confident})
    return out
