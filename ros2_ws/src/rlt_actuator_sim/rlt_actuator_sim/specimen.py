"""Experimental substructure models, pure Python: the paper's viscous damper ``R = c sgn(v) |v|^alpha`` (Eq. 2),
and two specimens with a memory: a Maxwell viscoelastic damper (for restart windows, which it makes fail when too
short) and a Bouc-Wen hysteretic specimen (whose state a restart does not reset: the judgment must flag it).

Each answers :meth:`Specimen.respond` for a block of measured displacement and velocity; one with
:attr:`Specimen.memory` is played through every sample of a hold and reset when the hardware is activated.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from rlt_common.errors import ConfigError


class Specimen(Protocol):
    """What the simulated hardware needs of a specimen model."""

    #: The force depends on the motion's past (a state): the hardware plays every held sample through it.
    memory: bool

    def respond(self, displacement: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """Force (N) for one block's measured displacement (m) and velocity (m/s), shape ``(k,)``, in order."""
        ...

    def force_scalar(self, velocity: float) -> float:
        """Force (N) of a specimen without memory for one velocity (m/s)."""
        ...

    def reset(self) -> None:
        """Back to the virgin state, at rest (a new specimen)."""
        ...


class ViscousDamper:
    """Nonlinear viscous damper.

    Args:
        coefficient: c (N (s/m)^alpha), >= 0.
        exponent: alpha (-), > 0 (0.5 in the paper; 1 is a linear dashpot).
    """

    #: The force depends on the current velocity only: a hold needs only its last sample.
    memory = False

    def __init__(self, coefficient: float, exponent: float) -> None:
        if not (coefficient >= 0 and math.isfinite(coefficient)):
            raise ConfigError('specimen', 'damper_coefficient', f'must be >= 0, got {coefficient!r}')
        if not (exponent > 0 and math.isfinite(exponent)):
            raise ConfigError('specimen', 'damper_exponent', f'must be > 0, got {exponent!r}')
        self.coefficient = coefficient
        self.exponent = exponent

    def force(self, velocity: np.ndarray) -> np.ndarray:
        """Restoring force (N) for velocity (m/s); any shape, elementwise."""
        v = np.asarray(velocity, dtype=float)
        return self.coefficient * np.sign(v) * np.abs(v) ** self.exponent

    def force_scalar(self, velocity: float) -> float:
        """Restoring force (N) for one velocity (m/s)."""
        return math.copysign(self.coefficient * abs(velocity) ** self.exponent, velocity) if velocity else 0.0

    def respond(self, displacement: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """Force (N) for a block's measured displacement (m) and velocity (m/s), shape ``(k,)``."""
        return self.force(velocity)

    def reset(self) -> None:
        """Nothing to reset: the force is the velocity's."""


class MaxwellDamper:
    """A spring k_d in series with the nonlinear dashpot ``F = c sgn(v_d)|v_d|^alpha`` (a viscoelastic damper).

    The force obeys ``dF/dt = k_d (v - v_d(F))``, ``v_d(F) = sgn(F) (|F| / c)^(1/alpha)``: it remembers the
    motion over a few relaxation times ``tau = c / k_d`` (exact for alpha = 1; for other exponents the local
    relaxation time at velocity v is ``alpha c |v|^(alpha-1) / k_d``), so a restart window is valid only for W
    well above tau. The state lives through every sample, holds included (:attr:`memory`), and starts at rest.

    Numerics: for alpha = 1 the exact discretisation for a velocity held over each sample,
    ``F_{k+1} = e^{-Ts/tau} F_k + c (1 - e^{-Ts/tau}) v_k``; otherwise one implicit-Euler step per sample,
    solved by Newton's method on the monotone residual (unconditionally stable, first order in Ts).

    Args:
        coefficient: c (N (s/m)^alpha), > 0.
        exponent: alpha (-), > 0.
        relaxation_time: tau = c / k_d (s), > 0: sets k_d.
        sample_period: Ts (s).
    """

    memory = True

    def __init__(self, coefficient: float, exponent: float, relaxation_time: float, sample_period: float) -> None:
        if not (coefficient > 0 and math.isfinite(coefficient)):
            raise ConfigError('specimen', 'damper_coefficient',
                              f'must be > 0 for a Maxwell damper, got {coefficient!r}')
        if not (exponent > 0 and math.isfinite(exponent)):
            raise ConfigError('specimen', 'damper_exponent', f'must be > 0, got {exponent!r}')
        if not (relaxation_time > 0 and math.isfinite(relaxation_time)):
            raise ConfigError('specimen', 'relaxation_time', f'must be > 0 s, got {relaxation_time!r}')
        self.coefficient, self.exponent, self.relaxation_time = coefficient, exponent, relaxation_time
        self.stiffness = coefficient / relaxation_time  # k_d (N/m when alpha = 1)
        self.ts = sample_period
        self._decay = math.exp(-sample_period / relaxation_time)
        self.state = 0.0  # F (N)

    def reset(self) -> None:
        self.state = 0.0

    def force_scalar(self, velocity: float) -> float:
        raise NotImplementedError('a Maxwell damper answers respond(), sample by sample')

    def respond(self, displacement: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        v = np.asarray(velocity, dtype=float)
        out = np.empty(v.shape)
        f = self.state
        if self.exponent == 1.0:
            a, b = self._decay, self.coefficient * (1.0 - self._decay)
            for k, vk in enumerate(v.tolist()):
                f = a * f + b * vk
                out[k] = f
        else:
            h, c, p = self.ts * self.stiffness, self.coefficient, 1.0 / self.exponent
            for k, vk in enumerate(v.tolist()):
                f = self._implicit_step(f, vk, h, c, p)
                out[k] = f
        self.state = f
        return out

    @staticmethod
    def _implicit_step(f0: float, v: float, h: float, c: float, p: float) -> float:
        """Solve ``g(F) = F - f0 - h v + h sgn(F)(|F|/c)^p = 0`` (g increasing): Newton from the explicit guess,
        kept inside the bracket that the sign change gives."""
        lo, hi = min(f0 + h * v, 0.0) - abs(f0) - abs(c), max(f0 + h * v, 0.0) + abs(f0) + abs(c)
        f = f0
        for _ in range(50):
            r = abs(f) / c
            g = f - f0 - h * v + h * math.copysign(r ** p, f)
            if abs(g) <= 1e-12 * (abs(f) + abs(f0) + 1.0):
                return f
            if g > 0:
                hi = f
            else:
                lo = f
            dg = 1.0 + h * p * r ** (p - 1.0) / c if r > 0 else math.inf
            step = f - g / dg
            f = step if lo < step < hi else 0.5 * (lo + hi)
        return f


class BoucWenSpecimen:
    """A hysteretic specimen (Bouc-Wen): ``F = a k x + (1 - a) k z``, with the hysteretic displacement z,

        dz/dt = A v - beta |v| |z|^(n-1) z - gamma v |z|^n,

    x measured from the initial position. Its state z is what a plastic specimen keeps: a restart brings x back
    to d_0 but not z, so the same loading gives another force in the next cycle, and the repeatability check
    must see it (the paper warns that restart loading does not suit such specimens). Integrated per sample by
    the midpoint rule in z for the measured velocity (Ts = 1 ms is far below the model's time scales).

    Args:
        stiffness: k (N/m), > 0.
        post_yield_ratio: a (-), in [0, 1).
        A, beta, gamma: Loop shape (A > 0; beta + gamma > 0 for a bounded loop), 1/m for beta and gamma.
        n: Smoothness (-), >= 1.
        sample_period: Ts (s).
        initial_position: x = 0 here (m).
    """

    memory = True

    def __init__(self, stiffness: float, post_yield_ratio: float, A: float, beta: float, gamma: float, n: float,
                 sample_period: float, initial_position: float = 0.0) -> None:
        for key, value, ok in (('bouc_wen_stiffness', stiffness, stiffness > 0),
                               ('bouc_wen_post_yield_ratio', post_yield_ratio, 0 <= post_yield_ratio < 1),
                               ('bouc_wen_A', A, A > 0), ('bouc_wen_beta', beta + gamma, beta + gamma > 0),
                               ('bouc_wen_n', n, n >= 1)):
            if not (ok and math.isfinite(value)):
                raise ConfigError('specimen', key, f'out of range: {value!r}')
        self.k, self.a, self.A, self.beta, self.gamma, self.n = stiffness, post_yield_ratio, A, beta, gamma, n
        self.ts, self.x0 = sample_period, initial_position
        self.z = 0.0

    def reset(self) -> None:
        self.z = 0.0

    def force_scalar(self, velocity: float) -> float:
        raise NotImplementedError('a Bouc-Wen specimen answers respond(), sample by sample')

    def _dz(self, z: float, v: float) -> float:
        az = abs(z)
        return self.A * v - self.beta * abs(v) * az ** (self.n - 1.0) * z - self.gamma * v * az ** self.n

    def respond(self, displacement: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        d = np.asarray(displacement, dtype=float)
        v = np.asarray(velocity, dtype=float)
        out = np.empty(v.shape)
        z, h = self.z, self.ts
        for k, vk in enumerate(v.tolist()):
            z = z + h * self._dz(z + 0.5 * h * self._dz(z, vk), vk)
            out[k] = self.a * self.k * (float(d[k]) - self.x0) + (1.0 - self.a) * self.k * z
        self.z = z
        return out
