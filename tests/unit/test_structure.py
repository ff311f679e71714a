"""Central difference against closed-form responses of a damped SDOF frame."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from rlt_common.errors import ConfigError, ModelError
from rlt_numerical.structure import CentralDifference, SdofFrame, brent_root, pure_numerical_reference

FRAME = SdofFrame(1.62e6, 2.879e5, 3.2e7)


def run(cd: CentralDifference, n: int) -> np.ndarray:
    d = [cd.d0, cd.start()]
    for _ in range(n - 1):
        d.append(cd.step(0.0))
    return np.array(d)


def test_free_vibration_matches_closed_form():
    dt, n = 0.01, 1000
    d0 = 0.01
    cd = CentralDifference(FRAME, dt, np.zeros(n), initial_displacement=d0)
    d = run(cd, n)
    w, z = FRAME.omega, FRAME.damping_ratio
    wd = w * math.sqrt(1 - z * z)
    t = np.arange(n + 1) * dt
    exact = d0 * np.exp(-z * w * t) * (np.cos(wd * t) + z * w / wd * np.sin(wd * t))
    # Central difference: period error ~ (w dt)^2 / 24 per cycle; 7 cycles at w dt = 0.044 -> ~0.5 % of d0.
    assert np.max(np.abs(d - exact)) < 0.01 * d0
    assert abs(d[-1] - exact[-1]) < 0.01 * d0


def test_harmonic_load_matches_closed_form():
    dt, n = 0.001, 20000
    f0, wf = 1.0e5, 3.0  # N, rad/s
    t = np.arange(n) * dt
    ag = -(f0 / FRAME.mass) * np.sin(wf * t)  # -M ag = f0 sin(wf t)
    d = run(CentralDifference(FRAME, dt, ag), n)
    m, c, k = FRAME.mass, FRAME.damping, FRAME.stiffness
    w, z = FRAME.omega, FRAME.damping_ratio
    wd = w * math.sqrt(1 - z * z)
    den = (k - m * wf**2) ** 2 + (c * wf) ** 2
    a_s, a_c = f0 * (k - m * wf**2) / den, -f0 * c * wf / den  # particular: a_s sin + a_c cos
    tt = np.arange(n + 1) * dt
    # Homogeneous part fixes d(0) = 0, v(0) = 0.
    b1 = -a_c
    b2 = (-a_s * wf + z * w * b1) / wd
    exact = (a_s * np.sin(wf * tt) + a_c * np.cos(wf * tt)
             + np.exp(-z * w * tt) * (b1 * np.cos(wd * tt) + b2 * np.sin(wd * tt)))
    peak = np.max(np.abs(exact))
    assert np.max(np.abs(d - exact)) < 2e-3 * peak


def test_stability_limit_is_refused():
    stiff = SdofFrame(1.0, 0.0, 1.0e6)  # omega = 1000 rad/s: limit dt = 2 ms
    with pytest.raises(ConfigError, match='stability limit'):
        CentralDifference(stiff, 0.01, np.zeros(10))


@pytest.mark.parametrize('bad', [dict(mass=0.0), dict(stiffness=-1.0), dict(damping=-5.0), dict(mass=math.nan)])
def test_bad_frame_parameters(bad):
    kw = dict(mass=1.0, damping=0.0, stiffness=1.0) | bad
    with pytest.raises(ConfigError, match=next(iter(bad))):
        SdofFrame(**kw)


def test_non_finite_force_is_refused():
    cd = CentralDifference(FRAME, 0.01, np.zeros(10))
    cd.start()
    with pytest.raises(ModelError, match='not finite'):
        cd.step(math.nan)


def test_reference_implicit_matches_linear_damper_exactly():
    # A linear damper c v inside the reference equals the frame with damping C + c.
    n, dt, c = 500, 0.01, 1.0e5
    rng = np.random.default_rng(1)
    ag = rng.normal(0, 0.3, n)
    d_ref, r_ref = pure_numerical_reference(FRAME, dt, ag, lambda v: c * v, 'implicit')
    cd = CentralDifference(SdofFrame(FRAME.mass, FRAME.damping + c, FRAME.stiffness), dt, ag)
    d = run_forced(cd, ag)
    assert np.allclose(d_ref, d, rtol=1e-9, atol=1e-15)
    assert r_ref[0] == 0.0


def run_forced(cd, ag):
    d = [cd.d0, cd.start()]
    for _ in range(len(ag) - 1):
        d.append(cd.step(0.0))
    return np.array(d)


@settings(max_examples=300, deadline=None)
@given(st.floats(1e3, 1e9), st.floats(-1e3, 1e3), st.floats(1e2, 1e7), st.floats(0.05, 1.5),
       st.floats(1e-4, 1e-1), st.floats(-1.0, 1.0))
def test_brent_root_finds_the_root_scipy_finds(k, rhs, cdamp, alpha, dt, d_im1):
    """The reference's own Brent method stops where scipy's brentq does, to its tolerance, on the step
    equation it solves: k x - rhs + C sgn(v)|v|^alpha = 0, v = (x - d_{i-1}) / (2 dt), increasing in x."""
    from scipy.optimize import brentq

    def g(x: float) -> float:
        v = (x - d_im1) / (2 * dt)
        return k * x - rhs + cdamp * math.copysign(abs(v) ** alpha, v)

    x0 = rhs / k
    lo, hi = x0 - 1.0 - 2 * abs(x0) - abs(d_im1), x0 + 1.0 + 2 * abs(x0) + abs(d_im1)
    assume(g(lo) < 0 < g(hi))
    tol = 1e-18 + 4 * np.finfo(float).eps * abs(x0)
    ours, theirs = brent_root(g, lo, hi), brentq(g, lo, hi, xtol=1e-18, rtol=4 * np.finfo(float).eps, maxiter=200)
    # each is within its tolerance of the true root, so of each other within twice it (and a few ulps)
    assert abs(ours - theirs) <= 2 * tol + 8 * np.spacing(max(abs(ours), abs(theirs))), (ours, theirs)


def test_brent_root_refuses_a_bracket_without_a_sign_change():
    with pytest.raises(ModelError, match='no sign change'):
        brent_root(lambda x: x * x + 1.0, -1.0, 1.0)
    assert brent_root(lambda x: x - 0.25, 0.25, 1.0) == 0.25
