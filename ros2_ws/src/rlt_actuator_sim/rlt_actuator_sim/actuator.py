"""Servo-hydraulic actuator: command -> achieved displacement through

    G(s) = wn^2 / (s^2 + 2 zeta wn s + wn^2)

discretised exactly with a zero-order hold at the sample period Ts. State ``x = [d, v]`` (m, m/s)::

    x_{k+1} = A x_k + B u_k,   A = expm(Ac Ts),   B = Ac^{-1} (A - I) Bc

Measurements are read at each tick before that tick's command acts: sample k reads ``x_k``.

Blocks are propagated with :func:`scipy.signal.lfilter` (zero-state part) plus the free response of the
carried state, both exact up to rounding, so that a block of any length costs a few C-level passes. The filter is
lfilter's own C routine, taken without importing ``scipy.signal`` (:func:`iir_filter`).
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import math
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.linalg import expm

from rlt_common.errors import ConfigError

#: An IIR filter: ``(b, a, x) -> y``, as :func:`scipy.signal.lfilter` along the last axis without initial state.
Filter = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def iir_filter() -> Filter:
    """:func:`scipy.signal.lfilter`, bit for bit, without the cost of importing ``scipy.signal``.

    Importing ``scipy.signal`` costs a process about 1.3 s of CPU (it imports ``scipy.stats``,
    ``scipy.interpolate`` and more), which every actuator node and controller emulator paid at start-up for one
    routine. For a denominator of two or more coefficients and no initial state, ``lfilter(b, a, x)`` is
    ``_sigtools._linear_filter(atleast_1d(b), atleast_1d(a), asarray(x), -1)`` (scipy 1.17's source): that
    compiled module is loaded from scipy's folder on its own. Should it be missing or different (another scipy
    than the pinned one), ``scipy.signal.lfilter`` itself is used; ``tests/unit/test_actuator.py`` checks that
    both give the same bits.
    """
    try:
        name = 'scipy.signal._sigtools'
        module = sys.modules.get(name)
        if module is None:
            import scipy
            folder = Path(scipy.__file__).parent / 'signal'
            path = next(p for p in (folder / f'_sigtools{s}' for s in importlib.machinery.EXTENSION_SUFFIXES)
                        if p.is_file())
            loader = importlib.machinery.ExtensionFileLoader(name, str(path))
            spec = importlib.util.spec_from_loader(name, loader, origin=str(path))
            if spec is None:
                raise ImportError(name)
            module = importlib.util.module_from_spec(spec)
            loader.exec_module(module)
        linear_filter = module._linear_filter
    except (ImportError, AttributeError, OSError, StopIteration):
        from scipy.signal import lfilter
        return lfilter

    def iir(b: np.ndarray, a: np.ndarray, x: np.ndarray) -> np.ndarray:
        return linear_filter(np.atleast_1d(b), np.atleast_1d(a), np.asarray(x), -1)
    return iir


_iir: Filter | None = None


def lfilter(b: np.ndarray | list[float], a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``scipy.signal.lfilter(b, a, x)`` (:func:`iir_filter`, loaded on first use, for ``len(a) >= 2``)."""
    global _iir
    if np.size(a) < 2:  # an FIR filter: lfilter's other path
        from scipy.signal import lfilter as scipy_lfilter
        return scipy_lfilter(b, a, x)
    if _iir is None:
        _iir = iir_filter()
    return _iir(np.asarray(b, dtype=float), a, x)


class SecondOrderActuator:
    """Exact ZOH discretisation of a second-order actuator with unit static gain.

    Args:
        natural_frequency: wn (rad/s), > 0.
        damping_ratio: zeta (-), > 0.
        sample_period: Ts (s), > 0.
        initial_displacement: d at rest at the start (m).
    """

    def __init__(self, natural_frequency: float, damping_ratio: float, sample_period: float,
                 initial_displacement: float = 0.0) -> None:
        for name, value in (('natural_frequency', natural_frequency), ('damping_ratio', damping_ratio),
                            ('sample_period', sample_period)):
            if not (value > 0 and math.isfinite(value)):
                raise ConfigError('actuator', name, f'must be > 0, got {value!r}')
        wn, z = natural_frequency, damping_ratio
        ac = np.array([[0.0, 1.0], [-wn * wn, -2.0 * z * wn]])
        bc = np.array([[0.0], [wn * wn]])
        # Van Loan: expm of the augmented matrix gives A and the ZOH input matrix B in one go.
        aug = np.zeros((3, 3))
        aug[:2, :2] = ac
        aug[:2, 2:] = bc
        e = expm(aug * sample_period)
        self.A = e[:2, :2]
        self.B = e[:2, 2]
        self.sample_period = sample_period
        self.natural_frequency = wn
        self.damping_ratio = z
        # Characteristic polynomial z^2 + a1 z + a2 of A, and numerators of u -> x[c] (strictly proper).
        a1 = -np.trace(self.A)
        a2 = np.linalg.det(self.A)
        self._den = np.array([1.0, a1, a2])
        # (zI - A)^{-1} B = adj(zI - A) B / det: adj = [[z - A11, A01], [A10, z - A00]]
        a00, a01, a10, a11 = self.A[0, 0], self.A[0, 1], self.A[1, 0], self.A[1, 1]
        b0, b1 = self.B
        self._num = (np.array([0.0, b0, a01 * b1 - a11 * b0]),   # d channel
                     np.array([0.0, b1, a10 * b0 - a00 * b1]))   # v channel
        self._i_minus_a_inv_b = np.linalg.solve(np.eye(2) - self.A, self.B)
        self.state = np.array([initial_displacement, 0.0])

    def reset(self, displacement: float = 0.0) -> None:
        """Put the actuator at rest at ``displacement`` (m)."""
        self.state = np.array([displacement, 0.0])

    def respond(self, command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Apply ``command`` (shape ``(n,)``, m), one value per sample.

        Returns:
            ``(d, v)``, each shape ``(n,)``: the state read at each sample's tick (m, m/s). The state after
            the last sample is carried to the next call.
        """
        u = np.asarray(command, dtype=float)
        n = len(u)
        if n == 0:
            return np.empty(0), np.empty(0)
        u_ext = np.empty(n + 1)
        u_ext[:n] = u
        u_ext[n] = 0.0  # never reaches x_0..x_n: the map u -> x is strictly proper
        den = self._den
        x0 = self.state
        ax0 = self.A @ x0
        out = []
        for c in (0, 1):
            # Free response C A^k x0 obeys the homogeneous recurrence; seed it with its first two values.
            seed = np.zeros(n + 1)
            seed[0] = x0[c]
            if n >= 1:
                seed[1] = ax0[c] + den[1] * x0[c]
            out.append(lfilter(self._num[c], den, u_ext) + lfilter([1.0], den, seed))
        d, v = out
        self.state = np.array([d[n], v[n]])
        return d[:n], v[:n]

    def hold(self, command: float, count: int) -> tuple[float, float]:
        """Hold ``command`` (m) for ``count`` >= 1 samples.

        Returns:
            ``(d, v)`` read at the last held sample's tick. Uses ``x_k = x_ss + A^k (x_0 - x_ss)`` with the
            fixed point ``x_ss = (I - A)^{-1} B u`` (exact; O(log count) work).
        """
        if count < 1:
            raise ValueError(f'hold count must be >= 1, got {count}')
        x_ss = self._i_minus_a_inv_b * command
        dev = self.state - x_ss
        ak = np.linalg.matrix_power(self.A, count - 1)
        last = x_ss + ak @ dev
        self.state = x_ss + self.A @ (last - x_ss)
        return float(last[0]), float(last[1])
