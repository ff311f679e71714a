"""Time integrators for hybrid tests of a :class:`~rlt_numerical.models.LinearModel`.

Every integrator has the lock-step interface of the numerical node (see :class:`Integrator`): ``start()``
gives the first target, ``step(R_i)`` takes the force measured at target i and gives target i + 1,
``finish(R_N)`` closes the last step. Targets are the damper deformation ``b . u`` (m).

* :class:`CentralDifferenceMdof`: explicit central difference; conditionally stable. It refuses a ``dt``
  above ``Omega_cr = 2 (sqrt(1 + xi^2) - xi)`` for the model's highest mode (frequency omega_max, damping
  ratio xi): the limit of the central difference method with viscous damping.
* :class:`ChenRicles`: the CR algorithm (Chen & Ricles 2008), explicit in displacement and velocity and
  unconditionally stable for linear elastic and softening structures; for a linear structure it has the
  spectral properties of the constant-average-acceleration (trapezoidal) rule: no numerical damping, period
  error ``omega_bar dt = 2 atan(Omega / 2)``::

      alpha = (M + dt/2 C + dt^2/4 K)^-1 M          (alpha_1 = alpha_2)
      v_{i+1} = v_i + dt alpha a_i
      u_{i+1} = u_i + dt v_i + dt^2 alpha a_i
      M a_i = -M iota ag_i - C v_i - K u_i - b R_i

  ``alpha a_i`` is one solve with the constant matrix ``M + dt/2 C + dt^2/4 K`` (factorised once); the
  acceleration itself (reported per step) is a solve with M.
* :class:`AlphaOS`: the alpha operator-splitting method (Combescure & Pegon 1997; Nakashima's OS for
  alpha = 0), the HHT-alpha method with the experimental force measured at the explicit predictor::

      u~_{n+1} = u_n + dt v_n + dt^2 (1/2 - beta) a_n        (the target)
      v~_{n+1} = v_n + dt (1 - gamma) a_n
      [M + (1+alpha) gamma dt C + (1+alpha) beta dt^2 K] a_{n+1} = (1+alpha) f_{n+1} - alpha f_n
            - (1+alpha) (C v~_{n+1} + K u~_{n+1} + b R~_{n+1}) + alpha (C v_n + K u_n + b R~_n)
      u_{n+1} = u~_{n+1} + beta dt^2 a_{n+1},   v_{n+1} = v~_{n+1} + gamma dt a_{n+1}

  with ``alpha`` in [-1/3, 0], ``beta = (1 - alpha)^2 / 4``, ``gamma = 1/2 - alpha``, ``f = -M iota ag`` and
  R~ the force measured at the predictor. Unconditionally stable for linear structures; numerical damping
  of the high modes grows with -alpha. (OpenSees' ``AlphaOS`` integrator is the same method with
  ``alpha_OpenSees = 1 + alpha``.)

Indexing as in :mod:`rlt_numerical.structure`: ag_0 .. ag_{N-1} give targets 1 .. N; ``finish`` takes
ag_N = 0.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from rlt_common.errors import ConfigError, ModelError
from rlt_numerical.models import LinearModel
from rlt_numerical.structure import check_step

State = tuple[int, float, float, float, float, float]
INTEGRATORS = ('central_difference', 'cr', 'alpha_os')


class Integrator(ABC):
    """Lock-step driver common to all integrators.

    Attributes:
        dt: Time step (s).
        ag: ag_0 .. ag_{N-1} (m/s^2), shape ``(N,)``.
        i: Index of the step whose force is awaited (its target was the last one returned).
        last_state: ``(i, d, v, a, ag, R)`` of the last completed step, interface quantities (m, m/s,
            m/s^2, m/s^2, N), or ``None`` before the first.
        name: Integrator name for logs and the run record.
    """

    name = 'integrator'

    def __init__(self, dt: float, ground_acceleration: np.ndarray, initial_force: float = 0.0) -> None:
        if not (dt > 0 and math.isfinite(dt)):
            raise ConfigError('parameter', 'dt', f'must be > 0 s, got {dt!r}')
        self.dt = float(dt)
        self.ag = np.asarray(ground_acceleration, dtype=float)
        if self.ag.ndim != 1 or len(self.ag) < 1:
            raise ConfigError('parameter', 'ground_acceleration', 'needs at least one sample')
        self.force0 = float(initial_force)
        self.i = 0
        self.last_state: State | None = None

    @property
    def total_steps(self) -> int:
        """N, the number of targets this excitation produces."""
        return len(self.ag)

    def start(self) -> float:
        """Target 1 (m) from the initial state (force R_0)."""
        if self.i != 0:
            raise ModelError('start() called twice')
        target = self._start()
        self.i = 1
        return self._checked(target)

    def step(self, force: float) -> float:
        """Take R_i measured at target i and return target i + 1 (m).

        Raises:
            ModelError: If the record is exhausted, the force or the result is not finite.
        """
        check_step(self.i, len(self.ag), force)
        target = self._step(float(force), float(self.ag[self.i]))
        self.i += 1
        return self._checked(target)

    def finish(self, force: float) -> State:
        """Close step N with its force R_N; returns its state (ag_N taken as 0)."""
        if self.i != len(self.ag):
            raise ModelError(f'finish() at step {self.i}, expected step {len(self.ag)}')
        if not math.isfinite(force):
            raise ModelError(f'restoring force at step {self.i} is not finite: {force!r}')
        self._step(float(force), 0.0)
        self.i += 1
        assert self.last_state is not None
        return self.last_state

    def _checked(self, target: float) -> float:
        if not math.isfinite(target):
            raise ModelError(f'numerical model diverged at step {self.i}: target = {target!r}')
        return target

    @property
    @abstractmethod
    def target_velocity(self) -> float:
        """The integrator's velocity of the damper at the last target returned (m/s): what an ideal
        actuator would impose there (used by the pure-numerical reference)."""

    @abstractmethod
    def _start(self) -> float:
        """Target 1 (m) from the initial state."""

    @abstractmethod
    def _step(self, force: float, ag: float) -> float:
        """Complete step i = ``self.i`` with the force R_i measured at target i and ag_i (m/s^2); return
        target i + 1 (m)."""

    def describe(self) -> dict[str, object]:
        """Facts for the run record."""
        return {'integrator': self.name, 'dt_s': self.dt}


class _LinearIntegrator(Integrator):
    """State vectors and factorisations shared by the linear-model integrators."""

    def __init__(self, model: LinearModel, dt: float, ground_acceleration: np.ndarray,
                 initial_force: float = 0.0) -> None:
        super().__init__(dt, ground_acceleration, initial_force)
        self.model = model
        n = model.n_dof
        self.u = np.zeros(n)
        self.v = np.zeros(n)
        self.a = np.zeros(n)
        self._m_iota = model.mass @ model.iota
        if model.lumped:
            inv = 1.0 / model.mass.diagonal()
            self._solve_m: Callable[[np.ndarray], np.ndarray] = lambda x: inv * x
        else:
            self._solve_m = _factorise(model.mass, model.source, 'M')

    def _force_vector(self, ag: float, force: float) -> np.ndarray:
        """``-M iota ag - b R`` (N), shape ``(n,)``."""
        return np.asarray(-ag * self._m_iota - force * self.model.b)

    def _interface(self, x: np.ndarray) -> float:
        return float(self.model.b @ x)

    def _record(self, i: int, ag: float, force: float) -> None:
        self.last_state = (i, self._interface(self.u), self._interface(self.v), self._interface(self.a), ag, force)

    def describe(self) -> dict[str, object]:
        return {**super().describe(), 'dofs': self.model.n_dof, 'model': self.model.source}


def _factorise(matrix: sp.spmatrix, source: str, what: str) -> Callable[[np.ndarray], np.ndarray]:
    try:
        lu = spla.splu(sp.csc_matrix(matrix))
    except RuntimeError as exc:  # "Factor is exactly singular"
        raise ModelError(f'{source}: {what} is singular ({exc})') from exc
    solve: Callable[[np.ndarray], np.ndarray] = lu.solve
    return solve


def central_difference_limit(model: LinearModel) -> tuple[float, float, float]:
    """``(omega_max, xi, dt_max)``: the highest circular frequency (rad/s), its modal damping ratio (-) and
    the largest stable central-difference step ``2 (sqrt(1 + xi^2) - xi) / omega_max`` (s).

    Exact (LAPACK, or ARPACK to 1e-6) where the eigen-solution converges; for large lumped-mass models whose
    top spectrum is too clustered for ARPACK within its iteration budget, Gershgorin bounds of ``M^-1 K`` and
    ``M^-1 C`` (an upper bound of omega_max and an estimate of xi from above: a limit on the safe side).
    """
    try:
        omega, phi = model.eigen('highest', 1)
        w = float(omega[-1])
        xi = float(model.modal_damping_ratio(omega, phi)[-1])
    except ModelError:
        if not model.lumped:
            raise
        m = model.mass.diagonal()
        w = math.sqrt(float(np.max(np.asarray(abs(model.stiffness).sum(axis=1)).ravel() / m)))
        xi = float(np.max(np.asarray(abs(model.damping).sum(axis=1)).ravel() / m)) / (2.0 * w)
    return w, xi, 2.0 * (math.sqrt(1.0 + xi * xi) - xi) / w


class CentralDifferenceMdof(_LinearIntegrator):
    """Explicit central difference of a linear MDOF model (the SDOF formulas of
    :class:`~rlt_numerical.structure.CentralDifference` in matrix form).

    Raises:
        ConfigError: If ``dt`` is not below the stability limit of the model's highest mode.
    """

    name = 'central_difference'

    def __init__(self, model: LinearModel, dt: float, ground_acceleration: np.ndarray,
                 initial_force: float = 0.0) -> None:
        super().__init__(model, dt, ground_acceleration, initial_force)
        w, xi, limit = central_difference_limit(model)
        self.omega_max = w
        if dt >= limit:
            raise ConfigError('parameter', 'dt', f'{dt!r} s is above the central-difference stability limit '
                              f'{limit:.6g} s of {model.source} (highest mode {w:.6g} rad/s = '
                              f'{w / (2 * math.pi):.6g} Hz, damping {xi:.3g}; Omega = {w * dt:.4g} > '
                              f'{w * limit:.4g}): use integrator cr or alpha_os')
        m, c, k = model.mass, model.damping, model.stiffness
        self._k1 = _factorise(m / dt**2 + c / (2 * dt), model.source, 'M/dt^2 + C/(2 dt)')
        self._k2 = sp.csc_matrix(k - 2 * m / dt**2)
        self._k3 = sp.csc_matrix(m / dt**2 - c / (2 * dt))
        self._u_prev = np.zeros(model.n_dof)

    def _start(self) -> float:
        dt = self.dt
        self.a = self._solve_m(self._force_vector(float(self.ag[0]), self.force0))
        self._u_prev = self.u - dt * self.v + 0.5 * dt**2 * self.a
        return self._advance(self.force0, float(self.ag[0]))

    def _step(self, force: float, ag: float) -> float:
        return self._advance(force, ag)

    def _advance(self, force: float, ag: float) -> float:
        dt = self.dt
        u_next = self._k1(self._force_vector(ag, force) - self._k2 @ self.u - self._k3 @ self._u_prev)
        self.v = (u_next - self._u_prev) / (2 * dt)
        self.a = (u_next - 2 * self.u + self._u_prev) / dt**2
        self._record(self.i, ag, force)
        self._u_prev, self.u = self.u, u_next
        return self._interface(u_next)

    @property
    def target_velocity(self) -> float:
        # Backward difference: the central one needs the next displacement, unknown at the target.
        return self._interface(self.u - self._u_prev) / self.dt

    def describe(self) -> dict[str, object]:
        return {**super().describe(), 'omega_max_rad_s': self.omega_max, 'Omega_max': self.omega_max * self.dt}


class ChenRicles(_LinearIntegrator):
    """The CR algorithm (Chen & Ricles 2008) for a linear MDOF model; see the module docstring."""

    name = 'cr'

    def __init__(self, model: LinearModel, dt: float, ground_acceleration: np.ndarray,
                 initial_force: float = 0.0) -> None:
        super().__init__(model, dt, ground_acceleration, initial_force)
        m, c, k = model.mass, model.damping, model.stiffness
        self._alpha_solve = _factorise(m + 0.5 * dt * c + 0.25 * dt**2 * k, model.source, 'M + dt/2 C + dt^2/4 K')

    def _start(self) -> float:
        return self._advance(self.force0, float(self.ag[0]))

    def _step(self, force: float, ag: float) -> float:
        return self._advance(force, ag)

    def _advance(self, force: float, ag: float) -> float:
        dt = self.dt
        model = self.model
        rhs = self._force_vector(ag, force) - model.damping @ self.v - model.stiffness @ self.u  # = M a_i
        self.a = self._solve_m(rhs)
        self._record(self.i, ag, force)
        alpha_a = self._alpha_solve(rhs)  # alpha a_i = (M + dt/2 C + dt^2/4 K)^-1 M a_i
        self.u = self.u + dt * self.v + dt**2 * alpha_a
        self.v = self.v + dt * alpha_a
        return self._interface(self.u)

    @property
    def target_velocity(self) -> float:
        return self._interface(self.v)


class AlphaOS(_LinearIntegrator):
    """The alpha-OS method for a linear numerical model with the damper's force measured at the
    predictor; see the module docstring.

    Args:
        alpha: HHT parameter in [-1/3, 0].
    """

    name = 'alpha_os'

    def __init__(self, model: LinearModel, dt: float, ground_acceleration: np.ndarray,
                 initial_force: float = 0.0, alpha: float = -0.05) -> None:
        super().__init__(model, dt, ground_acceleration, initial_force)
        if not -1.0 / 3.0 - 1e-12 <= alpha <= 0.0:
            raise ConfigError('parameter', 'alpha', f'must be in [-1/3, 0], got {alpha!r}')
        self.alpha = alpha
        self.beta = (1.0 - alpha) ** 2 / 4.0
        self.gamma = 0.5 - alpha
        m, c, k = model.mass, model.damping, model.stiffness
        self._eff = _factorise(m + (1 + alpha) * self.gamma * dt * c + (1 + alpha) * self.beta * dt**2 * k,
                               model.source, 'the alpha-OS effective mass')
        self._u_pred = self.u.copy()
        self._v_pred = self.v.copy()
        self._force_prev = self.force0
        self._ag_prev = 0.0

    def _start(self) -> float:
        ag0 = float(self.ag[0])
        self.a = self._solve_m(self._force_vector(ag0, self.force0) - self.model.damping @ self.v
                               - self.model.stiffness @ self.u)
        self._record(0, ag0, self.force0)
        self._ag_prev = ag0
        return self._predict()

    def _predict(self) -> float:
        dt = self.dt
        self._u_pred = self.u + dt * self.v + dt**2 * (0.5 - self.beta) * self.a
        self._v_pred = self.v + dt * (1.0 - self.gamma) * self.a
        return self._interface(self._u_pred)

    def _step(self, force: float, ag: float) -> float:
        # Correct step i (= self.i) with R~_i measured at its predictor; ag is ag_i.
        dt, al = self.dt, self.alpha
        c, k, b = self.model.damping, self.model.stiffness, self.model.b
        rhs = (al * self._ag_prev - (1 + al) * ag) * self._m_iota \
            - (1 + al) * (c @ self._v_pred + k @ self._u_pred + b * force) \
            + al * (c @ self.v + k @ self.u + b * self._force_prev)
        self.a = self._eff(rhs)
        self.u = self._u_pred + self.beta * dt**2 * self.a
        self.v = self._v_pred + self.gamma * dt * self.a
        self._record(self.i, ag, force)
        self._force_prev, self._ag_prev = force, ag
        return self._predict()

    @property
    def target_velocity(self) -> float:
        return self._interface(self._v_pred)

    def describe(self) -> dict[str, object]:
        return {**super().describe(), 'alpha': self.alpha, 'beta': self.beta, 'gamma': self.gamma}


def linear_integrator(name: str, model: LinearModel, dt: float, ground_acceleration: np.ndarray,
                      alpha: float = -0.05) -> _LinearIntegrator:
    """The integrator called ``name`` (one of :data:`INTEGRATORS`) for ``model``."""
    if name == 'central_difference':
        return CentralDifferenceMdof(model, dt, ground_acceleration)
    if name == 'cr':
        return ChenRicles(model, dt, ground_acceleration)
    if name == 'alpha_os':
        return AlphaOS(model, dt, ground_acceleration, alpha=alpha)
    raise ConfigError('parameter', 'integrator', f'unknown integrator {name!r} (known: {", ".join(INTEGRATORS)})')
