"""Command generation for one restart cycle (the paper's vector A').

A cycle for the newest target d_i has three stages, each at the sample period Ts (1 ms):

* **load**: from the initial state through the whole history d_0 .. d_i in real time, linear within each
  step: ``u[n (k-1) + j] = d_{k-1} + (j / n) (d_k - d_{k-1})`` for j = 0 .. n-1 with n = dt / Ts samples per
  step, and finally ``u[n i] = d_i``: ``n i + 1`` samples, the last one at the newest target;
* **reset**: statically back to the initial state along a :class:`ResetProfile`, ``N_r`` samples, the last
  one exactly at d_0;
* **wait**: hold at d_0 until the next target is there and, with a fixed cycle period P, until the period
  has elapsed (see :func:`fixed_period_wait`).

The whole load trajectory is known before the cycle starts; feed-forward compensation or a shortened
restart window can transform it here without touching the stream or the judgment.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from rlt_common.errors import ConfigError
from rlt_restart_module.window import LoadSpan, quintic_rise, runup


class ResetProfile(Protocol):
    """Shape of the reset: maps normalised time ``tau`` in (0, 1] to the fraction of the way *remaining*
    (1 at the start, 0 at the end)."""

    def __call__(self, tau: np.ndarray) -> np.ndarray: ...


def quadratic_reset(tau: np.ndarray) -> np.ndarray:
    """The paper's quadratic reset ``(1 - tau)^2``: it arrives at the initial state with zero velocity."""
    return (1.0 - tau) ** 2


def smooth_reset(tau: np.ndarray) -> np.ndarray:
    """The position part of the smooth reset, ``1 - h(tau)`` with the run-up's quintic h: no velocity or
    acceleration at either end; the end velocity of the load is carried by :func:`smooth_reset_velocity`."""
    return 1.0 - quintic_rise(tau)


def smooth_reset_velocity(tau: np.ndarray) -> np.ndarray:
    """``k(tau) = tau - 6 tau^3 + 8 tau^4 - 3 tau^5``: k'(0) = 1, and k, k', k'' vanish at 1 (k''(0) = 0):
    the reset leaves the load's last sample with its velocity V (the term ``V T k``) and arrives at rest."""
    return tau - 6.0 * tau**3 + 8.0 * tau**4 - 3.0 * tau**5


RESET_PROFILES: dict[str, Callable[[np.ndarray], np.ndarray]] = {'quadratic': quadratic_reset,
                                                                  'smooth': smooth_reset}


class CycleBuilder:
    """Builds load and reset commands.

    Args:
        samples_per_step: n = dt / Ts (10 in the paper).
        reset_samples: N_r, the reset length in samples (1000 = 1 s in the paper), >= 1.
        initial_displacement: d_0, the initial state (m).
        reset_profile: Name in :data:`RESET_PROFILES`.
    """

    def __init__(self, samples_per_step: int, reset_samples: int, initial_displacement: float = 0.0,
                 reset_profile: str = 'quadratic') -> None:
        if samples_per_step < 1:
            raise ConfigError('restart_node', 'dt', f'gives {samples_per_step} samples per step; needs >= 1')
        if reset_samples < 1:
            raise ConfigError('restart_node', 'reset_duration', f'gives {reset_samples} samples; needs >= 1')
        if reset_profile not in RESET_PROFILES:
            raise ConfigError('restart_node', 'reset_profile', f'unknown profile {reset_profile!r}')
        self.samples_per_step = samples_per_step
        self.reset_samples = reset_samples
        self.initial_displacement = initial_displacement
        self._profile = RESET_PROFILES[reset_profile]
        n = samples_per_step
        self._frac = np.arange(n) / n  # j / n for j = 0 .. n-1
        tau = np.arange(1, reset_samples + 1) / reset_samples
        self._shape = self._profile(tau)  # the reset's shapes, the same every cycle
        self._velocity_shape = smooth_reset_velocity(tau) if self._profile is smooth_reset else None
        # The loads of successive cycles share their history: the last full load is kept and extended.
        self._load_targets = np.empty(0)  # d_1 .. d_m it was built through
        self._load_buf = np.empty(0)  # its n m + 1 samples first (grown by doubling)

    def load_length(self, step: int) -> int:
        """Samples in the load stage of the cycle for target d_step: ``n * step + 1``."""
        return self.samples_per_step * step + 1

    def load(self, targets: np.ndarray) -> np.ndarray:
        """Load command through ``targets`` = d_1 .. d_i (shape ``(i,)``, m) from d_0.

        Returns:
            Shape ``(n i + 1,)`` (m), read-only: a view of the load kept for the next cycle, whose history
            extends this one (each step's samples depend only on its two targets, so the new samples are
            computed and the shared ones kept; a history that differs is built again).
        """
        d = np.asarray(targets, dtype=float)
        i, m, n = len(d), len(self._load_targets), self.samples_per_step
        end = n * i + 1
        if i <= m and np.array_equal(d, self._load_targets[:i]):  # a repeat, or a shorter history
            return self._view(end)
        if not np.array_equal(d[:m], self._load_targets):  # another history: never write over a load handed out
            m = 0
            self._load_buf = np.empty(0)
        if len(self._load_buf) < end:  # a new buffer; the loads handed out keep theirs
            buf = np.empty(max(end, 2 * len(self._load_buf)))
            buf[:n * m + 1] = self._load_buf[:n * m + 1] if m else self.initial_displacement
            self._load_buf = buf
        # Sample n m is d_m again (d_m + 0 (d_m+1 - d_m)): the loads handed out read the same value there.
        prev = self._load_targets[-1] if m else self.initial_displacement
        self._load_buf[n * m:end] = self._through(np.concatenate(([prev], d[m:])))
        self._load_targets = d.copy()
        return self._view(end)

    def _view(self, end: int) -> np.ndarray:
        view = self._load_buf[:end]
        view.flags.writeable = False
        return view

    def _through(self, d: np.ndarray) -> np.ndarray:
        """The linear interpolation through d[0] .. d[-1] at n samples per step, ending on d[-1]."""
        start = d[:-1, None]
        delta = (d[1:] - d[:-1])[:, None]
        u = np.empty(self.samples_per_step * (len(d) - 1) + 1)
        u[:-1] = (start + delta * self._frac[None, :]).ravel()
        u[-1] = d[-1]
        return u

    def windowed_load(self, targets: np.ndarray, window_steps: int, runup_samples: int,
                      sample_period: float) -> tuple[np.ndarray, LoadSpan]:
        """Load command for d_i = ``targets[-1]`` from a window of the last ``window_steps`` steps.

        A cycle whose history (i steps) is shorter than the window plus the run-up, in samples, is a full
        restart (:meth:`load`). Otherwise the load is the run-up (:func:`~rlt_restart_module.window.runup`,
        ``runup_samples`` samples from rest at d_0 to the command's state at step ``i - window_steps``) and then
        the full load's samples from that step on: ``runup_samples + n window_steps + 1`` samples.

        Args:
            targets: d_1 .. d_i, shape ``(i,)`` (m).
            window_steps: W / dt, >= 1.
            runup_samples: T_run / Ts, >= 1.
            sample_period: Ts (s).

        Returns:
            The commands (m) and where they sit on the history.
        """
        i, n = len(targets), self.samples_per_step
        if n * i < n * window_steps + runup_samples:
            load = self.load(targets)
            return load, LoadSpan(0, 0, n * i)
        d = np.asarray(targets, dtype=float)
        k0 = i - window_steps  # the window starts at d_k0 (k0 >= 1 here: the run-up is at least one sample)
        x = float(d[k0 - 1])  # d_k0 (d[j] is d_{j+1})
        v = float(d[k0] - x) / (n * sample_period)  # the velocity of the step from d_k0 to d_k0+1
        tail = self._through(d[k0 - 1:])
        head = runup(self.initial_displacement, x, v, runup_samples, sample_period)
        return np.concatenate((head, tail)), LoadSpan(runup_samples, n * k0, n * i)

    def ramp(self, d_from: float, d_to: float) -> np.ndarray:
        """One step's ramp for conventional RTHT: samples j = 1 .. n of the linear interpolation (the last
        one at ``d_to``); shape ``(n,)``, m."""
        j = np.arange(1, self.samples_per_step + 1) / self.samples_per_step
        u = d_from + (d_to - d_from) * j
        u[-1] = d_to
        return u

    def reset(self, d_from: float, v_from: float = 0.0, sample_period: float = 0.001) -> np.ndarray:
        """Reset command from ``d_from`` (m) back to d_0: shape ``(N_r,)``, the last sample exactly d_0.

        Args:
            d_from: The load's last command (m).
            v_from: Its velocity, the last step's (m/s): the smooth profile starts with it (the paper's
                quadratic ignores it, and keeps the velocity step at the end of the load).
            sample_period: Ts (s), for the smooth profile's duration N_r Ts.
        """
        d0 = self.initial_displacement
        u = d0 + (d_from - d0) * self._shape
        if self._velocity_shape is not None:
            u += v_from * self.reset_samples * sample_period * self._velocity_shape
        u[-1] = d0
        return u


def fixed_period_wait(cycle_samples_used: int, period_samples: int) -> int:
    """Wait samples needed to fill a fixed cycle period.

    Args:
        cycle_samples_used: Samples of the cycle so far (load + reset).
        period_samples: P in samples; 0 means no fixed period.

    Returns:
        ``max(0, P - used)``. A cycle that is already longer than P is not shortened; :func:`check_period`
        refuses such configurations up front.
    """
    if period_samples <= 0:
        return 0
    return max(0, period_samples - cycle_samples_used)


def check_period(period: float, total_steps: int, dt: float, reset_duration: float, source: str) -> None:
    """Refuse a fixed cycle period shorter than the last cycle's load + reset.

    The last cycle loads ``total_steps * dt`` seconds of history then resets for ``reset_duration``; its
    span must fit in ``period`` (the paper: 3700 x 0.01 s + 1 s = 38 s).

    Raises:
        ConfigError: naming ``cycle_period`` and the durations.
    """
    if period <= 0:
        return
    need = total_steps * dt + reset_duration
    if period + 1e-9 < need:
        raise ConfigError(source, 'cycle_period',
                          f'{period!r} s is shorter than the last cycle\'s load + reset '
                          f'({total_steps} x {dt!r} s + {reset_duration!r} s = {need:.6g} s)')
