"""MDOF models and the RTHS integrators (CR, alpha-OS, central difference): model building, modal
superposition and scipy references, amplification properties, stability limits."""

import math

import numpy as np
import pytest
import scipy.signal
import scipy.sparse as sp

from rlt_common.errors import ConfigError
from rlt_numerical.integrators import AlphaOS, CentralDifferenceMdof, ChenRicles, central_difference_limit
from rlt_numerical.models import (
    LinearModel,
    lattice_model,
    load_matrices,
    save_model_npz,
    shear_building,
    uniform_shear_building_for_mode,
)
from rlt_numerical.structure import CentralDifference, SdofFrame
from rlt_numerical.substructure import sdof_model

FRAME = SdofFrame(1.62e6, 2.879e5, 3.2e7)
W1 = math.sqrt(3.2e7 / 1.62e6)


def building(stories: int = 5, ratio: float = 0.02) -> LinearModel:
    m, k = uniform_shear_building_for_mode(W1, 1.62e6, stories)
    return shear_building(m, k, damping_ratio=ratio)


def drive(integ, forces=None) -> np.ndarray:
    """Targets 0..N of an integrator driven with the given forces (default zero)."""
    n = integ.total_steps
    f = np.zeros(n + 1) if forces is None else forces
    out = [0.0, integ.start()]
    for i in range(1, n):
        out.append(integ.step(f[i]))
    integ.finish(f[n])
    return np.array(out)


def states(integ, n_steps: int) -> np.ndarray:
    """All DOFs' displacements u_1..u_N, shape (N, n). CR and CD compute u_{i+1} when given R_i; alpha-OS
    corrects u_i when given R~_i (its targets are predictors), so its u_N comes from finish()."""
    rows = []
    integ.start()
    if not isinstance(integ, AlphaOS):
        rows.append(integ.u.copy())
    for _ in range(1, n_steps):
        integ.step(0.0)
        rows.append(integ.u.copy())
    if isinstance(integ, AlphaOS):
        integ.finish(0.0)
        rows.append(integ.u.copy())
    return np.array(rows)


def record(n: int, seed: int = 3) -> np.ndarray:
    """A smooth random ground acceleration (m/s^2), shape (n,), starting at 0."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    ag = sum(rng.normal() * np.sin(w * t + rng.uniform(0, 6)) for w in (3.0, 7.0, 13.0, 21.0))
    return 0.3 * ag * np.minimum(t / 0.5, 1.0)


# -- models ---------------------------------------------------------------------------------------------
def test_shear_building_matrices_and_first_mode():
    mdl = shear_building([1.0, 2.0, 3.0], [10.0, 20.0, 30.0], damping_ratio=0.05)
    assert np.array_equal(mdl.stiffness.toarray(), [[30, -20, 0], [-20, 50, -30], [0, -30, 30]])
    assert np.array_equal(mdl.mass.toarray(), np.diag([1.0, 2.0, 3.0]))
    assert np.array_equal(mdl.b, [1, 0, 0]) and np.array_equal(mdl.iota, [1, 1, 1])
    w, phi = mdl.eigen('lowest', 2)
    assert np.allclose(mdl.modal_damping_ratio(w, phi), 0.05, rtol=1e-12)  # Rayleigh at modes 1 and 2
    five = building()
    w, phi = five.eigen('lowest', 5)
    assert w[0] == pytest.approx(W1, rel=1e-12)  # the closed form of a uniform shear building
    assert five.mass.diagonal().sum() == pytest.approx(FRAME.mass, rel=1e-15)
    # Sparse eigen-solution (ARPACK) of a large model agrees with the closed form too.
    m, k = uniform_shear_building_for_mode(W1, 1.62e6, 1000)
    big = shear_building(m, k, damping_ratio=0.02)
    assert big.eigen('lowest', 2)[0][0] == pytest.approx(W1, rel=1e-8)
    assert big.eigen('highest', 1)[0][0] == pytest.approx(2 * math.sqrt(k[0] / m[0]) * math.sin(1999 * math.pi / 4002),
                                                          rel=1e-8)


def test_damper_between_two_floors_and_bad_dofs():
    mdl = shear_building([1.0] * 3, [1.0] * 3, damper_dof=3, damper_reference_dof=2)
    assert np.array_equal(mdl.b, [0, -1, 1])
    with pytest.raises(ConfigError, match='damper_dof: 4 is not a DOF of this 3-DOF model'):
        shear_building([1.0] * 3, [1.0] * 3, damper_dof=4)
    with pytest.raises(ConfigError, match='damper_reference_dof'):
        shear_building([1.0] * 3, [1.0] * 3, damper_dof=2, damper_reference_dof=2)
    with pytest.raises(ConfigError, match='story_stiffness: must be > 0 N/m, got -1.0'):
        shear_building([1.0] * 2, [1.0, -1.0])


def test_matrices_from_npz_and_matrix_market(tmp_path):
    ref = building()
    dense = tmp_path / 'dense.npz'
    np.savez(dense, M=ref.mass.toarray(), K=ref.stiffness.toarray(), C=ref.damping.toarray())
    sparse = tmp_path / 'sparse.npz'
    save_model_npz(sparse, ref.mass, ref.stiffness, ref.damping, ref.iota)
    stories = tmp_path / 'stories.npz'
    np.savez(stories, story_mass=ref.mass.diagonal(), story_stiffness=np.full(5, 78998640.12593317))
    import scipy.io
    for key, mat in (('K', ref.stiffness), ('M', ref.mass)):
        scipy.io.mmwrite(str(tmp_path / f'frame_{key}.mtx'), mat)
    for path in (dense, sparse, stories, tmp_path / 'frame_K.mtx'):
        mdl = load_matrices(path, damping_ratio=0.02)
        assert abs(mdl.stiffness - ref.stiffness).max() == 0.0
        assert abs(mdl.damping - ref.damping).max() < 1e-9 * abs(ref.damping).max(), path.name  # given or Rayleigh
    bad = tmp_path / 'bad.npz'
    np.savez(bad, M=np.eye(2))
    with pytest.raises(ConfigError, match=r'bad\.npz: K: missing \(keys present: M\)'):
        load_matrices(bad)
    np.savez(bad, M=np.eye(2), K=np.array([[1.0, 2.0], [0.0, 1.0]]))
    with pytest.raises(ConfigError, match='bad.npz: K: is not symmetric'):
        load_matrices(bad)
    np.savez(bad, M=np.diag([1.0, 0.0]), K=np.eye(2))
    with pytest.raises(ConfigError, match='M: DOF 2 has no mass'):
        load_matrices(bad)
    with pytest.raises(ConfigError, match='model file not found'):
        load_matrices(tmp_path / 'none.npz')
    (tmp_path / 'lonely_K.mtx').write_text((tmp_path / 'frame_K.mtx').read_text())
    with pytest.raises(ConfigError, match='M: lonely_M.mtx not found beside it'):
        load_matrices(tmp_path / 'lonely_K.mtx')


# -- equivalence with the SDOF integrator and modal superposition -------------------------------------
def test_mdof_central_difference_of_one_dof_equals_the_sdof_recurrence():
    ag = record(800)
    rng = np.random.default_rng(1)
    forces = rng.normal(0, 1e4, 801)
    mine = drive(CentralDifferenceMdof(sdof_model(FRAME), 0.01, ag), forces)
    cd = CentralDifference(FRAME, 0.01, ag)
    theirs = [0.0, cd.start()] + [cd.step(f) for f in forces[1:800]]
    assert np.max(np.abs(mine - np.array(theirs))) <= 1e-12 * np.max(np.abs(theirs))


def _modal_cr(w: float, xi: float, dt: float, p: np.ndarray) -> np.ndarray:
    """Scalar CR recurrence of one mode q'' + 2 xi w q' + w^2 q = p, q(0) = q'(0) = 0; q_1..q_N."""
    alpha = 1.0 / (1.0 + 0.5 * dt * 2 * xi * w + 0.25 * dt * dt * w * w)
    q = v = 0.0
    out = []
    for pi in p:
        a = pi - 2 * xi * w * v - w * w * q
        q, v = q + dt * v + dt * dt * alpha * a, v + dt * alpha * a
        out.append(q)
    return np.array(out)


def test_mdof_equals_modal_superposition_of_the_same_recurrence():
    """With classical (Rayleigh) damping the modes decouple: CR and CD of the 5-story building equal the sum
    of their scalar recurrences over the modes, to rounding."""
    mdl, dt, n = building(), 0.01, 1500
    ag = record(n)
    w, phi = mdl.eigen('lowest', 5)
    xi = mdl.modal_damping_ratio(w, phi)
    gamma = phi.T @ (mdl.mass @ mdl.iota)  # participation factors (mass-normalised modes)
    q_cr = np.array([_modal_cr(w[j], xi[j], dt, -gamma[j] * ag) for j in range(5)])
    u_cr = states(ChenRicles(mdl, dt, ag), n)
    assert np.max(np.abs(u_cr - (phi @ q_cr).T)) < 1e-10 * np.max(np.abs(u_cr))
    q_cd = []
    for j in range(5):
        one = CentralDifference(SdofFrame(1.0, 2 * xi[j] * w[j], w[j] ** 2), dt, gamma[j] * ag)  # ground accel.
        q_cd.append([one.start()] + [one.step(0.0) for _ in range(n - 1)])
    u_cd = states(CentralDifferenceMdof(mdl, dt, ag), n)
    assert np.max(np.abs(u_cd - (phi @ np.array(q_cd)).T)) < 1e-10 * np.max(np.abs(u_cd))


@pytest.mark.parametrize('make', [lambda m, dt, ag: ChenRicles(m, dt, ag), lambda m, dt, ag: AlphaOS(m, dt, ag, alpha=0.0),
                                  lambda m, dt, ag: CentralDifferenceMdof(m, dt, ag)], ids=['cr', 'alpha_os', 'cd'])
def test_mdof_converges_to_the_exact_response(make):
    """Against scipy's exact state-space solution (first-order hold of the record): second-order convergence;
    the error at dt = 0.01 s is that of the period error ~ (Omega^2 / 12) x omega t (about 1 % over 10 s)."""
    mdl = building()
    n_dof, t_end = mdl.n_dof, 10.0
    m, c, k = mdl.mass.toarray(), mdl.damping.toarray(), mdl.stiffness.toarray()
    minv = np.linalg.inv(m)
    a_ss = np.block([[np.zeros((n_dof, n_dof)), np.eye(n_dof)], [-minv @ k, -minv @ c]])
    b_ss = np.concatenate([np.zeros(n_dof), -mdl.iota])[:, None]
    sys_ = scipy.signal.StateSpace(a_ss, b_ss, np.eye(2 * n_dof)[:n_dof], np.zeros((n_dof, 1)))
    errors = []
    for dt in (0.01, 0.0025):
        n = int(round(t_end / dt))
        t = np.arange(n + 1) * dt
        ag = 0.3 * np.sin(3.0 * t) * np.minimum(t, 1.0) + 0.1 * np.sin(11.0 * t) * np.minimum(t, 1.0)
        _, y, _ = scipy.signal.lsim(sys_, ag, t, interp=True)
        u = states(make(mdl, dt, ag[:n]), n)  # u_1..u_n
        exact = y[1:]
        errors.append(np.sqrt(np.mean((u - exact) ** 2)) / np.sqrt(np.mean(exact ** 2)))
    assert errors[0] < 0.05
    assert errors[0] / errors[1] == pytest.approx(16.0, rel=0.25)  # second order: (0.01 / 0.0025)^2


# -- amplification: period error and numerical damping -------------------------------------------------
def _free_vibration(cls, omega_dt: float, **kw) -> tuple[float, float]:
    """(period ratio T_bar / T, numerical damping ratio) from the free vibration of an undamped SDOF after a
    one-step pulse, fitted by the two-term recurrence x_{k+1} = 2 r cos(theta) x_k - r^2 x_{k-1}."""
    w, dt = 1.0, omega_dt
    mdl = sdof_model(SdofFrame(1.0, 0.0, w * w))
    n = 400
    ag = np.zeros(n)
    ag[0] = 1.0
    x = drive(cls(mdl, dt, ag, **kw))[5:]
    a = np.column_stack([x[1:-1], -x[:-2]])
    (c1, c2), *_ = np.linalg.lstsq(a, x[2:], rcond=None)
    r = math.sqrt(c2)
    theta = math.acos(c1 / (2 * r))
    return omega_dt / theta, -math.log(r) / theta


@pytest.mark.parametrize('omega_dt', [0.05, 0.3, 1.0, 3.0, 10.0])
def test_cr_has_the_trapezoidal_rule_spectral_properties(omega_dt):
    """Chen & Ricles (2008): for linear elastic systems the CR algorithm has the stability and accuracy of the
    constant-average-acceleration method: no numerical damping, omega_bar dt = 2 atan(Omega / 2), at every Omega
    (unconditionally stable)."""
    ratio, xi = _free_vibration(ChenRicles, omega_dt)
    assert abs(xi) < 1e-9
    assert ratio == pytest.approx(omega_dt / (2 * math.atan(omega_dt / 2)), rel=1e-9)


@pytest.mark.parametrize('omega_dt', [0.05, 0.3, 1.0, 1.9])
def test_central_difference_period_error(omega_dt):
    """Central difference: no numerical damping, omega_bar dt = 2 asin(Omega / 2) below Omega = 2."""
    ratio, xi = _free_vibration(CentralDifferenceMdof, omega_dt)
    assert abs(xi) < 1e-9
    assert ratio == pytest.approx(omega_dt / (2 * math.asin(omega_dt / 2)), rel=1e-9)


def _hht_principal_root(alpha: float, omega_dt: float) -> tuple[float, float]:
    """(T_bar / T, xi_bar) of the HHT-alpha method from its amplification matrix, written from the method's
    definition for u'' + w^2 u = 0 (Hilber, Hughes & Taylor 1977)::

        a1 + (1 + alpha) W u1 - alpha W u0 = 0,       W = w^2
        u1 = u0 + dt v0 + dt^2 ((1/2 - beta) a0 + beta a1)
        v1 = v0 + dt ((1 - gamma) a0 + gamma a1)
    """
    beta, gamma, dt, w2 = (1 - alpha) ** 2 / 4, 0.5 - alpha, omega_dt, 1.0
    lhs = np.array([[(1 + alpha) * w2, 0, 1], [1, 0, -beta * dt * dt], [0, 1, -gamma * dt]])
    rhs = np.array([[alpha * w2, 0, 0], [1, dt, (0.5 - beta) * dt * dt], [0, 1, (1 - gamma) * dt]])
    lam = np.linalg.eigvals(np.linalg.solve(lhs, rhs))
    root = lam[np.argmax(np.abs(lam.imag))]
    theta = abs(np.angle(root))
    return omega_dt / theta, -math.log(abs(root)) / theta


@pytest.mark.parametrize('alpha', [0.0, -0.1, -0.3])
def test_alpha_os_damping_and_period(alpha):
    """alpha-OS of a linear system is the HHT-alpha method: its free-vibration period error and numerical
    damping equal the principal roots of the HHT amplification matrix; the damping is third order in Omega
    (the method stays second-order accurate), and at large Omega the spectral radius tends to
    (1 + alpha) / (1 - alpha) (Hilber, Hughes & Taylor 1977)."""
    for omega_dt in (0.02, 0.1, 0.3, 1.0, 3.0):
        ratio, xi = _free_vibration(AlphaOS, omega_dt, alpha=alpha)
        ratio_ref, xi_ref = _hht_principal_root(alpha, omega_dt)
        assert ratio == pytest.approx(ratio_ref, rel=1e-6)
        assert xi == pytest.approx(xi_ref, rel=1e-4, abs=1e-10)  # (fit of a decaying record)
        assert xi >= -1e-10 and ratio >= 1.0  # dissipative (neutral at alpha = 0), period elongation
    if alpha:
        _, xi1 = _free_vibration(AlphaOS, 0.02, alpha=alpha)
        _, xi2 = _free_vibration(AlphaOS, 0.04, alpha=alpha)
        assert xi2 / xi1 == pytest.approx(8.0, rel=0.01)  # O(Omega^3)
    mdl = sdof_model(SdofFrame(1.0, 0.0, 1.0))
    integ = AlphaOS(mdl, 1.0e4, np.zeros(3), alpha=alpha)
    rho = _spectral_radius(integ)
    assert rho == pytest.approx((1 + alpha) / (1 - alpha), abs=1e-3)


def _spectral_radius(integ: AlphaOS) -> float:
    """Largest |eigenvalue| of the one-step map of the state (u, v, a) of an undamped unit SDOF."""
    cols = []
    for e in np.eye(3):
        integ.u, integ.v, integ.a = e[:1].copy(), e[1:2].copy(), e[2:].copy()
        integ.i, integ._force_prev, integ._ag_prev = 1, 0.0, 0.0
        integ._predict()
        integ._step(0.0, 0.0)
        cols.append([integ.u[0], integ.v[0], integ.a[0]])
    return float(np.max(np.abs(np.linalg.eigvals(np.array(cols).T))))


# -- stability limit ----------------------------------------------------------------------------------------
def test_central_difference_is_refused_above_its_stability_limit():
    stiff = shear_building([1.0e3] * 4, [1.0e9] * 4, damping_ratio=0.0)
    w, xi, limit = central_difference_limit(stiff)
    assert xi == pytest.approx(0.0, abs=1e-12)
    assert limit == pytest.approx(2.0 / w, rel=1e-12)
    assert w == pytest.approx(2 * math.sqrt(1e6) * math.sin(7 * math.pi / 18), rel=1e-10)
    CentralDifferenceMdof(stiff, 0.99 * limit, np.zeros(10))  # just below: accepted
    with pytest.raises(ConfigError, match=r'dt: 0\.01 s is above the central-difference stability limit .* use '
                                          r'integrator cr or alpha_os'):
        CentralDifferenceMdof(stiff, 0.01, np.zeros(10))
    # The unconditionally stable integrators run the same model at the same dt and stay bounded.
    for integ in (ChenRicles(stiff, 0.01, record(500)), AlphaOS(stiff, 0.01, record(500))):
        assert np.all(np.isfinite(drive(integ)))
    # Damping lowers the limit: 2 (sqrt(1 + xi^2) - xi) / omega for the highest mode.
    damped = shear_building([1.0e3] * 4, [1.0e9] * 4, damping_ratio=0.1, rayleigh_modes=(1, 4))
    w, xi, limit = central_difference_limit(damped)
    assert xi == pytest.approx(0.1, rel=1e-9)
    assert limit == pytest.approx(2 * (math.sqrt(1.01) - 0.1) / w, rel=1e-12)


def test_cr_on_a_large_sparse_model_matches_a_small_step_solution():
    """A 3-D lattice of 1000 DOFs (sparse LU of a 3-D mesh pattern): CR at dt and at dt/4 agree to the
    second-order error bound, and the damper acts where the model says."""
    mdl = lattice_model(10, 10, 10, node_mass=1.0e3, spring=1.0e6)
    assert mdl.n_dof == 1000 and sp.issparse(mdl.stiffness) and mdl.stiffness.nnz == 1000 + 2 * 2700
    assert np.count_nonzero(mdl.b) == 100 and mdl.b.sum() == pytest.approx(1.0)  # the top layer's mean
    t = np.arange(2001) * 0.0025
    ag = 0.3 * np.sin(2.0 * t) * np.minimum(t, 1.0)
    fine = drive(ChenRicles(mdl, 0.0025, ag[:2000]))[::4]
    coarse = drive(ChenRicles(mdl, 0.01, ag[:2000:4]))
    assert np.max(np.abs(coarse - fine)) < 0.02 * np.max(np.abs(fine))


def test_stability_limit_falls_back_to_a_safe_bound(monkeypatch):
    """When the eigen-solution does not converge, the limit comes from Gershgorin bounds: never above the
    exact limit, and within a factor 2 of it for a shear building."""
    from rlt_common.errors import ModelError
    mdl = shear_building([1.0e3] * 50, [1.0e9] * 50, damping_ratio=0.05, rayleigh_modes=(1, 50))
    w, xi, exact = central_difference_limit(mdl)

    def no_convergence(*_a, **_k):
        raise ModelError('eigenvalue solution did not converge')
    monkeypatch.setattr(LinearModel, 'eigen', no_convergence)
    w_b, xi_b, bound = central_difference_limit(mdl)
    assert w_b >= w and xi_b >= xi * (1 - 1e-12)
    assert 0.5 * exact < bound <= exact
