"""Fig. 2: the exact static clamped-pinned elastica (elliptic integrals) and the engine at low Bu."""
import time

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from warp_filament import elastica as el


@pytest.mark.parametrize("clamp", [None, 100.0])
@pytest.mark.parametrize("d", [0.05, 0.3, 0.9, 1.3, 1.7])
def test_elliptic_solution_solves_the_elastica_bvp(d, clamp):
    """Integrating theta'' = -P sin(theta - psi) from the clamp (theta(0) = 0, or theta(0) =
    theta'(0) / C for a spring clamp) with the elliptic solution's initial curvature lands on the
    pin: theta'(1) = 0, y(1) = 0, x(1) = 1 - d."""
    st = el.solve(d, clamp)
    p, psi = st.lam ** 2, st.psi
    kappa0 = 2 * np.sqrt(st.m) * st.lam * np.cos(st.u0)
    theta0 = 0.0 if clamp is None else kappa0 / clamp
    rhs = lambda s, y: [y[1], -p * np.sin(y[0] - psi), np.cos(y[0]), np.sin(y[0])]
    sol = solve_ivp(rhs, [0, 1], [theta0, kappa0, 0.0, 0.0], rtol=1e-12, atol=1e-13)
    th, om, x, y = sol.y[:, -1]
    scale = max(1.0, abs(kappa0))
    assert abs(om) < 1e-7 * scale and abs(y) < 1e-8 and abs(x - (1 - d)) < 1e-8
    assert st.f0x == pytest.approx(p * np.cos(psi))
    xy = el.shape(st, 2001)
    np.testing.assert_allclose(xy[-1], [1 - d, 0.0], atol=1e-9)
    assert np.sum(np.hypot(*np.diff(xy, axis=0).T)) == pytest.approx(1.0, abs=1e-5)


def test_static_landmarks():
    """Onset at the clamped-pinned Euler load 20.19 (19.80 for the spring clamp C = 100, pi^2 in the
    pinned limit); f_0x > 0 until d1 = 0.812, < 0 until d2 = 1.358."""
    assert el.solve(1e-6).f0x == pytest.approx(20.1907, abs=1e-3)
    assert el.solve(1e-6, 100.0).f0x == pytest.approx(el.onset_lambda(100.0) ** 2, abs=1e-3)
    assert el.onset_lambda(100.0) ** 2 == pytest.approx(19.797, abs=1e-3)
    assert el.onset_lambda(1e-6) == pytest.approx(np.pi, abs=1e-5)
    lm = el.static_landmarks()
    assert lm["d1"] == pytest.approx(0.8121, abs=1e-3) and lm["d2"] == pytest.approx(1.3578, abs=1e-3)
    assert lm["f_max"] == pytest.approx(23.01, abs=0.01)


def test_engine_follows_static_elastica_at_low_bu():
    """Bu = 0.1, near-ideal clamp C = 1e4: within 4 % (of max(P_c, |f_0x|)) of the exact curve on
    0.05 <= d <= 1.5 at N = 120, zero crossings within 0.01 L, peak force within 1 %; the error
    shrinks from N = 60 to 120 (first order in h); C = 100 within 4 % of the exact spring-clamp
    curve at N = 120; at Bu = 10 the run leaves the static curve."""
    t0 = time.perf_counter()
    static = el.static_curve()
    lm = el.static_landmarks()
    err = {}
    for n in (60, 120):
        d, f, _ = el.engine_curve(0.1, n, 1e4)
        err[n] = el.curve_error(d, f, static, (0.05, 1.5))
    assert err[120] < 0.04, err
    assert err[120] < 0.7 * err[60], err
    got = el.engine_landmarks(d, f)
    assert abs(got["d1"] - lm["d1"]) < 0.01 and abs(got["d2"] - lm["d2"]) < 0.01, (got, lm)
    assert got["f_max"] == pytest.approx(lm["f_max"], rel=0.01)
    spring = el.static_curve(clamp=100.0)                     # the paper's C = 100, exactly
    d100, f100, _ = el.engine_curve(0.1, 120, 100.0)
    assert el.curve_error(d100, f100, spring, (0.05, 1.5)) < 0.04
    d, f, _ = el.engine_curve(10.0, 30, 1e4)
    assert el.curve_error(d, f, static, (0.05, 1.5)) > 0.5
    assert time.perf_counter() - t0 < 60
