"""Physics of the engine: constraints, energy balance, Euler buckling load, linear mode dynamics."""
import numpy as np
import pytest

from conftest import noise_state
from warp_filament.diagnostics import elastic_energy, end_error, nodes
from warp_filament.engine import simulate
from warp_filament.options import Kernel, Numerics, Physics, RunParams, SaveAt, split
from warp_filament.reference import dissipation, euler_load, rates

N = 30
H = 1.0 / N


@pytest.mark.parametrize("bu, a, clamp", [(10.0, 0.5, 1.0), (1.0, 1.0, 0.0), (300.0, 0.0, 100.0)])
def test_end_positions_follow_the_drive_to_round_off(device, bu, a, clamp):
    """With the update test (accept on the last correction) the end constraint holds to round-off;
    the default carried test accepts iterates whose end constraint is off by up to the Newton
    tolerance (measured 4e-13 .. 1.3e-12 L here), so it is pinned."""
    th, x1 = noise_state(seed=3)
    r = simulate(th, x1, RunParams(bu, a, clamp, 0.5, 0.9 / bu),
                 numerics=Numerics(steps=500, growth_m=16, newton_test="update"),
                 save=SaveAt(times=51), device=device)
    assert r.status[0] == 0
    err = end_error(r.q[0], r.t[0], bu, a)
    assert err.max() < 2e-13, err.max()


def test_energy_balance_and_contact_forces():
    """dE/dt = f_0 . v_0 + f_N . v_N - D with D >= 0, checked with an independent assembly:
    the engine's forces match the dense reference solve at every recorded state, D >= 0 there,
    and the elastic energy change over the run equals the integrated power balance."""
    bu, a, clamp, gamma = 10.0, 0.3, 1.0, 0.5
    th, x1 = noise_state(seed=5)
    r = simulate(th, x1, RunParams(bu, a, clamp, gamma, 0.9 / bu), numerics=Numerics(steps=2000),
                 save=SaveAt(times=401), device="cpu")
    assert r.status[0] == 0
    q, f, t = r.q[0], r.forces[0], r.t[0]
    diss = np.empty(len(t))
    for j in range(len(t)):
        qdot, fref = rates(q[j], N, gamma, bu, a, clamp)
        if j > 0:
            np.testing.assert_allclose(f[j], fref, rtol=1e-7, atol=1e-7 * np.abs(fref).max())
        diss[j] = dissipation(q[j], qdot, N, gamma)
    assert diss[1:].min() >= 0.0
    power = f[:, 0] * (1 - a) * bu - f[:, 2] * (1 + a) * bu      # f_0 . v_0 + f_N . v_N (v_y = 0)
    e = elastic_energy(q, clamp)
    lhs = e[-1] - e[20]
    dt = t[1] - t[0]
    rhs = np.trapezoid(power[20:] - diss[20:], dx=dt)
    scale = np.trapezoid(np.abs(power[20:]), dx=dt)
    assert abs(lhs - rhs) < 2e-3 * scale, (lhs, rhs, scale)


@pytest.mark.parametrize("clamp", [0.0, 100.0])
def test_compressive_force_approaches_euler_load_at_low_bu(clamp):
    pc = euler_load(N, clamp)
    assert abs(pc - (np.pi**2 if clamp == 0 else 20.42)) < (0.02 if clamp == 0 else 0.05)
    th, x1 = noise_state()
    excess = []
    for bu, t_final in [(1e-3, 1.0), (1e-4, 10.0)]:        # same end displacement 2e-3
        r = simulate(th, x1, RunParams(bu, 0.0, clamp, 0.5, t_final), numerics=Numerics(steps=400, growth_m=16),
                     physics=Physics(clamp_on=clamp > 0), save=SaveAt(times=11), device="cpu")
        assert r.status[0] == 0
        ratio = r.forces[0, -1, 0] / pc
        excess.append(ratio - 1.0)
    assert 0.0 < excess[1] < 3e-3           # within 0.3 % of the discrete Euler load, from above
    assert excess[1] < 0.5 * excess[0]      # and closer as Bu -> 0 (quasi-static limit)


def test_small_amplitude_mode_follows_linear_theory():
    """The antisymmetric sine mode k = 2 of the curvature, not forced by the symmetric mode 1,
    decays at the linear rate lambda_2 = (2 pi)^2 (P - (2 pi)^2) under the measured load P(t)."""
    th, x1 = noise_state()
    r = simulate(th, x1, RunParams(1e-3, 0.0, 0.0, 0.5, 0.2), numerics=Numerics(steps=2000), save=SaveAt(times=201),
                 device="cpu")
    assert r.status[0] == 0
    t, p = r.t[0], r.forces[0, :, 0]
    s = np.arange(1, N) * H
    a2 = np.abs(2.0 * r.q[0, :, 3:] @ np.sin(2 * np.pi * s))
    i0, i1 = np.searchsorted(t, [0.040 - 1e-9, 0.046 - 1e-9])
    assert a2[i1] < 1e-2 * a2[i0] and a2[i0] < 1e-4           # small amplitude, strong decay
    measured = np.log(a2[i1] / a2[i0])
    k2 = (2 * np.pi) ** 2
    predicted = np.trapezoid(k2 * (p[i0:i1 + 1] - k2), t[i0:i1 + 1])
    assert measured == pytest.approx(predicted, rel=0.01)


def test_segment_geometry_is_consistent():
    th, x1 = noise_state()
    r = simulate(th, x1, RunParams(10.0, 0.0, 0.0, 0.5, 0.09), numerics=Numerics(steps=200, growth_m=8),
                 save=SaveAt(times=3), device="cpu")
    x = nodes(r.q[0])
    seg = np.linalg.norm(np.diff(x, axis=-2), axis=-1)
    np.testing.assert_allclose(seg, H, rtol=1e-13)


def test_closed_form_jacobian_matches_tangent_passes():
    """The one-pass closed-form drag Jacobian and the N tangent passes (each checked against finite
    differences when written) drive Newton to the same trajectories, clamp and asymmetry included."""
    th, x1 = noise_state(n=12, seed=2)
    p = RunParams(50.0, 0.3, 1.0, 0.7, 0.018)
    kw = dict(numerics=Numerics(steps=300, growth_m=8, reuse_jacobian=False, solver="dense"),
              physics=Physics(clamp_on=True), save=SaveAt(times=4), device="cpu")
    a = simulate(th, x1, p, kernel=Kernel(closed_jacobian=True), **kw)
    b = simulate(th, x1, p, kernel=Kernel(closed_jacobian=False), **kw)
    assert a.status[0] == 0 and b.status[0] == 0
    np.testing.assert_array_equal(a.newton_max, b.newton_max)
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-10)


@pytest.mark.parametrize("n, bu, a, c, protocol", [(3, 10.0, 0.0, None, "constant"), (9, 3e3, 1.0, 100.0, "ramp")])
def test_fused_rate_sweep_matches_rate_solve(n, bu, a, c, protocol):
    """The fused variants' rate solve in four passes (``chain.rate_sweep``: init's contact force, the
    records' forces) gives the unfused kernels' (``newton.rate_solve``: trig, drag, chain_factor and
    two chain_solve sweeps) to round-off, from the paper's noise through buckling, with the clamp,
    a = 1 (proximal end at rest) and a ramped drive; the trajectories too (init's force seeds the
    Newton predictor of lam; fused and unfused Newton iterates already differed by 1.6e-11 at N = 3
    with the unfused rate solve in both, summation order)."""
    th, x1 = noise_state(n=n, seed=4)
    kw = dict(steps=300, growth_m=16, times=7, clamp_on=c is not None, protocol=protocol,
              protocol_time=None if protocol == "constant" else 0.2)
    u, f = (simulate(th, x1, RunParams(bu, a, c, 0.5, 0.6 / bu), **split(variant=v, **kw), device="cpu")
            for v in ("unfused", "global"))
    assert f.info["fused"] and not u.info["fused"] and u.status[0] == 0 and f.status[0] == 0
    assert np.abs(u.forces[0, -1]).max() > 1.0           # buckled: the end forces are not the noise's
    np.testing.assert_allclose(f.forces, u.forces, rtol=0, atol=1e-12 * np.abs(u.forces).max())
    np.testing.assert_allclose(f.q, u.q, rtol=0, atol=1e-10)


@pytest.mark.parametrize("bu, a, c, gamma, n", [(50.0, 0.3, 1.0, 0.7, 12), (2.0, 1.0, None, 0.5, 12),
                                                (1e3, 0.0, 100.0, 0.5, 30)])
def test_chain_solver_matches_dense_lu(bu, a, c, gamma, n):
    """The O(N) link-by-link elimination solves the same Newton system as the dense LU with
    pivoting: with full Newton the iteration counts are identical and the trajectories and recorded
    forces agree to round-off, from the paper's noise through buckling; so does the fused three-pass
    iteration (the CUDA default beyond the on-chip range, ``Kernel(variant="global")``), with full and
    with simplified Newton."""
    th, x1 = noise_state(n=n, seed=3)
    t_end = 0.9 / bu
    p = RunParams(bu, a, c, gamma, t_end)
    # iterate for iterate: the same acceptance test for both solvers (their defaults differ)
    kw = dict(steps=300, growth_m=16, times=5, clamp_on=True, reuse_jacobian=False, newton_test="update")
    d = simulate(th, x1, p, **split(solver="dense", **kw), device="cpu")
    k = simulate(th, x1, p, **split(solver="chain", variant="unfused", **kw), device="cpu")
    assert d.status[0] == 0 and k.status[0] == 0
    np.testing.assert_array_equal(d.newton_max, k.newton_max)
    np.testing.assert_allclose(k.q, d.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(k.forces, d.forces, rtol=1e-9, atol=1e-9 * np.abs(d.forces).max())
    f = simulate(th, x1, p, **split(solver="chain", variant="global", **kw), device="cpu")
    assert f.status[0] == 0 and f.info["fused"] and not k.info["fused"]
    np.testing.assert_array_equal(f.newton_max, k.newton_max)
    np.testing.assert_allclose(f.q, k.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(f.forces, k.forces, rtol=1e-9, atol=1e-9 * np.abs(d.forces).max())
    kw["reuse_jacobian"] = True
    ks, fs = (simulate(th, x1, p, **split(solver="chain", variant=v, **kw), device="cpu") for v in ("unfused", "global"))
    assert ks.status[0] == 0 and fs.status[0] == 0
    assert abs(int(fs.newton_max[0]) - int(ks.newton_max[0])) <= 1
    np.testing.assert_allclose(fs.q, ks.q, rtol=0, atol=1e-9)
