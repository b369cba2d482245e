"""Physics of the 3D engine (engine3d + kernels/rod3d) on the CPU device: the Newton matrix, the planar
reduction to the 2D engine, constraints, energy balance, convergence order against the independent
scipy reference (reference3d), the Euler and Greenhill buckling loads at low Bu, held twist."""
import numpy as np
import pytest
import warp as wp
from scipy.integrate import simpson

from warp_filament import reference3d as R3
from warp_filament.engine import simulate
from warp_filament.options import RunParams, split
from warp_filament.engine3d import bytes_per_run3d, gaussian_start, simulate3d, start_quaternions
from warp_filament.kernels import rod3d as K3
from warp_filament.reference import euler_load

N = 30


def sim3d(p0, x1, bu, a, clamp, gamma, t_final, *, device=None, progress=None, **kw):
    """simulate3d with flat keywords (n_times: SaveAt.times) sorted into its options by ``split``."""
    kw = dict(kw)
    if "n_times" in kw:
        kw["times"] = kw.pop("n_times")
    return simulate3d(p0, x1, RunParams(bu, a, clamp, gamma, t_final), **split(**kw), device=device,
                      progress=progress)


def two_d(kw):
    """engine.simulate's options from the keywords of a simulate3d call (n_times: SaveAt.times)."""
    kw = dict(kw)
    device = kw.pop("device")
    kw["times"] = kw.pop("n_times")
    return dict(**split(**kw), device=device)


def probe(k, chart, c0, p, pref, bv, lam, mu, prm, tgt):
    """Residual (M,) and matrix (M, M) of the kernel's Newton step (chart = 1) at one state."""
    n, M = len(p), k.unknowns
    V3, V4, pk = k.vec3, k.vec4, k.packs

    def A(x, dt):
        return wp.array(np.ascontiguousarray(x), dtype=dt)

    z = {key: wp.zeros((m, 1), dtype=V3) for key, m in (("om", n), ("tg", n), ("vel", n + 1), ("sfn", n),
                                                          ("lev", n), ("phw", n), ("psp", n))}
    res, x = wp.zeros((M, 1), dtype=wp.float64), wp.zeros((M, 1), dtype=wp.float64)
    jac = wp.zeros((M, M, 1), dtype=wp.float64)
    one = {key: wp.zeros((1, 1), dtype=(pk.M33 if key in ("kv", "km", "kl") else V3) if len(key) == 2 else
                         (wp.mat33f if key[:2] in ("kv", "km", "kl") else wp.vec3f))
           for key in ("kv", "km", "kl", "kc", "k0", "kn", "kv32", "km32", "kl32", "kc32", "k032", "kn32")}
    sc = K3.fill(pk.Scratch3, bv=A(bv[:, None, :], V3), res=res, x=x, jac=jac, piv=wp.zeros((M, 1), dtype=int),
                 **z, **one)
    wp.launch(k.probe, dim=1, device="cpu",
              inputs=[chart, c0, prm.bu, V3(*lam), mu[0], mu[1], prm.clamp, prm.end_moment, prm.gamma,
                      prm.spin_drag, prm.twist_ratio, V3(*tgt), A(p[:, None, :], V4), A(pref[None, :, None, :], V4),
                      sc])
    return res.numpy()[:, 0], jac.numpy()[:, :, 0]


@pytest.mark.parametrize("tr", [1.0, 0.7])
def test_newton_matrix_is_the_residual_jacobian(tr):
    """At the chart's centre (xi = 0) the Newton matrix is the exact Jacobian of the residual, for
    equal and unequal bend and twist stiffness: central differences over world rotations of each
    link, f_N and the held moments (clamp and held twist compiled in)."""
    n = 5
    k = K3.build(n, "float64", clamp=True, held=True, probe=True)
    rng = np.random.default_rng(0)
    p = R3.initial_quaternions(rng.normal(0, .5, n), rng.normal(0, .5, n))
    p = R3.qmul(R3.qexp(rng.normal(0, .3, n)[:, None] * R3.frames(p)[0]), p)
    bv = rng.normal(0, 1, (n, 3))
    prm = R3.Params(bu=3.0, clamp=2.0, gamma=0.6, spin_drag=0.05, twist_ratio=tr)
    lam, mu, tgt = np.array([5., 1., -2.]), np.array([0.3, -0.4]), np.array([0.1, 0.02, 0.03])

    def run(pp, ll, mm):
        return probe(k, 1, 30.0, pp, p, bv, ll, mm, prm, tgt)

    _, J = run(p, lam, mu)
    Jfd = np.zeros_like(J)
    eps = 1e-6
    for l in range(n):
        for c in range(3):
            d = np.zeros(3)
            d[c] = eps
            pp, pm = p.copy(), p.copy()
            pp[l] = R3.qmul(R3.qexp(d), p[l])
            pm[l] = R3.qmul(R3.qexp(-d), p[l])
            Jfd[:, 3 * l + c] = (run(pp, lam, mu)[0] - run(pm, lam, mu)[0]) / (2 * eps)
    for c in range(3):
        d = np.zeros(3)
        d[c] = eps
        Jfd[:, 3 * n + c] = (run(p, lam + d, mu)[0] - run(p, lam - d, mu)[0]) / (2 * eps)
    for c in range(2):
        d = np.zeros(2)
        d[c] = eps
        Jfd[:, 3 * n + 3 + c] = (run(p, lam, mu + d)[0] - run(p, lam, mu - d)[0]) / (2 * eps)
    assert np.abs(J - Jfd).max() < 1e-8 * np.abs(Jfd).max()


@pytest.mark.parametrize("bu, a, clamp", [(10.0, 0.3, 1.0), (300.0, 0.0, 100.0)])
def test_planar_start_reproduces_the_2d_engine(bu, a, clamp):
    """noise_variance_z = 0, free twist: the 3D engine's link angles and end forces equal the 2D
    engine's (same grid, scheme, Newton converged to 1e-13) to round-off, from the singular start
    through buckling; nothing leaves the plane."""
    p0, al = gaussian_start(N, seed=3, var_z=0.0)
    kw = dict(steps=500, growth_m=16, n_times=11, device="cpu", newton_rtol=1e-13, clamp_on=True)
    r3 = sim3d(p0, np.zeros((1, 3)), bu, a, clamp, 0.5, 0.9 / bu, **kw)
    r2 = simulate(np.cumsum(al, axis=1), np.zeros((1, 2)), RunParams(bu, a, clamp, 0.5, 0.9 / bu), **two_d(kw))
    assert r3.status[0] == 0 and r2.status[0] == 0
    th2 = np.cumsum(r2.q[0, :, 2:], axis=1)
    th3 = 2 * np.arctan2(r3.p[0, :, :, 3], r3.p[0, :, :, 0])
    d = np.abs(np.mod(th3 - th2 + np.pi, 2 * np.pi) - np.pi)
    assert d.max() < 1e-11, d.max()
    f3 = r3.forces[0][:, [0, 1, 3, 4]]
    f2 = r2.forces[0]
    assert (np.abs(f3 - f2).max(axis=1) / np.abs(f2).max(axis=1)).max() < 1e-11
    assert np.abs(r3.p[0, :, :, 1:3]).max() == 0.0 and np.abs(r3.nodes[0, :, :, 2]).max() == 0.0


def test_end_positions_follow_the_drive_and_links_stay_rigid():
    """3D noise start: x_{N+1} - x_1 = (its start) - 2 Bu t e_x to round-off, unit links, orthonormal
    frames (d1 . t = 0)."""
    bu = 10.0
    p0, _ = gaussian_start(N, seed=4)
    kw = dict(steps=500, growth_m=16, n_times=51, device="cpu", twist_ratio=0.7)
    for test, tol in (("update", 2e-13), (None, 2e-12)):      # the default (carried) accepts one correction earlier
        r = sim3d(p0, np.zeros((1, 3)), bu, 0.3, 1.0, 0.5, 0.9 / bu, newton_test=test, **kw)
        assert r.status[0] == 0
        x = r.nodes[0]
        e2e = x[:, -1] - x[:, 0]
        want = e2e[0] + np.outer(r.t[0], [-2 * bu, 0, 0])
        assert np.abs(e2e - want).max() < tol, (test, np.abs(e2e - want).max())
    seg = np.linalg.norm(np.diff(x, axis=1), axis=-1)
    np.testing.assert_allclose(seg, 1.0 / N, rtol=1e-13)
    t = np.diff(x, axis=1) * N
    assert np.abs(np.einsum("tic,tic->ti", t, r.d1[0])).max() < 1e-13
    assert np.abs(r.nodes[0, -1, :, 2]).max() > 1e-3          # it did leave the plane


@pytest.fixture(scope="module")
def smooth_case():
    """N = 8 start with noise variance 1e-6 in and out of the plane, twist_ratio 0.7, clamp, asymmetry:
    the reference3d solution at t = 0.01 (Radau, rtol 1e-10)."""
    n = 8
    rng = np.random.default_rng(5)
    p0 = start_quaternions(rng.normal(0, 1e-3, n)[None], rng.normal(0, 1e-3, n)[None])
    prm = R3.Params(bu=10.0, a=0.5, clamp=1.0, gamma=0.5, twist_ratio=0.7, spin_drag=1e-2)
    T = 0.01
    ref = R3.solve_reference(p0[0], np.zeros(3), prm, np.array([0.0, T]), rtol=1e-10, atol=1e-14, first_step=1e-12)
    return p0, prm, T, ref


@pytest.mark.parametrize("scheme, order", [("bdf2", 2), ("bdf3", 3)])
def test_converges_at_its_order_against_reference3d(smooth_case, scheme, order):
    """Final nodes against reference3d with steps and geometric start refined together (as the 2D
    accuracy test does): observed orders within 0.5 of the scheme's."""
    p0, prm, T, ref = smooth_case
    errs = []
    for steps, m in [(50, 4), (100, 8), (200, 16), (400, 32)]:
        r = sim3d(p0, np.zeros((1, 3)), prm.bu, prm.a, prm.clamp, prm.gamma, T, twist_ratio=prm.twist_ratio,
                       spin_drag=prm.spin_drag, scheme=scheme, steps=steps, growth_m=m, n_times=2, device="cpu",
                       newton_rtol=1e-13)
        assert r.status[0] == 0
        errs.append(np.abs(r.nodes[0, -1] - ref["nodes"][-1]).max())
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(rates > order - 0.5), (errs, rates)
    assert errs[-1] < 1e-4


@pytest.mark.parametrize("moment, bc", [(0.0, "free"), (3.0, "free"), (0.0, "held")])
def test_energy_balance_on_the_records(moment, bc):
    """E(t_end) - E(t_0) = int (f_0.v_1 + f_N.v_{N+1} + M e_x.(omega_N - omega_1) - D) dt on the engine's
    records (its forces, the dissipation and end spins of the reference's rate solve at each recorded
    state), twist_ratio 0.7; clamp, or the Greenhill end couple M (free twist), or held twist (whose
    reaction moments do no work)."""
    n = 8
    rng = np.random.default_rng(6)
    p0 = start_quaternions(rng.normal(0, 1e-2, n)[None], rng.normal(0, 1e-2, n)[None])
    prm = R3.Params(bu=5.0, a=0.3, clamp=0.0 if moment else 1.0, gamma=0.5, twist_ratio=0.7, spin_drag=1e-2,
                    end_moment=moment, twist_bc=bc)
    r = sim3d(p0, np.zeros((1, 3)), prm.bu, prm.a, prm.clamp, prm.gamma, 0.1, twist_ratio=prm.twist_ratio,
                   spin_drag=prm.spin_drag, end_moment=moment, twist_bc=bc, steps=2000, growth_m=32, n_times=401,
                   device="cpu")
    assert r.status[0] == 0
    t = r.t[0]
    e, pw, d = [], [], []
    for j in range(len(t)):
        p, x1 = r.p[0, j], r.nodes[0, j, 0]
        om, f0, fN, _ = R3.rates(p, x1, prm)
        np.testing.assert_allclose(r.forces[0, j], np.concatenate([f0, fN]), rtol=1e-8,
                                   atol=1e-8 * np.abs(fN).max())
        e.append(R3.energy(p, prm))
        d.append(R3.dissipation(p, x1, om, prm))
        pw.append(R3.power_in(p, x1, om, r.forces[0, j, :3], r.forces[0, j, 3:], prm))
    i0 = 40
    assert min(d) > 0
    lhs = e[-1] - e[i0]
    rhs = simpson(np.array(pw[i0:]) - np.array(d[i0:]), x=t[i0:])
    assert abs(lhs - rhs) < 1e-4 * simpson(np.abs(pw[i0:]), x=t[i0:]), (lhs, rhs)


@pytest.mark.parametrize("clamp", [0.0, 100.0])
def test_compressive_force_approaches_euler_load_at_low_bu(clamp):
    """3D noise (the buckling plane is free): the compressive force after buckling tends to the
    discrete Euler load from above as Bu -> 0 (isotropic bending; the clamp holds all three angles)."""
    pc = euler_load(N, clamp)
    p0, _ = gaussian_start(N)
    excess = []
    for bu, t_final in [(1e-3, 1.0), (1e-4, 10.0)]:
        r = sim3d(p0, np.zeros((1, 3)), bu, 0.0, clamp, 0.5, t_final, steps=400, growth_m=16, n_times=11,
                       device="cpu", clamp_on=True)
        assert r.status[0] == 0
        excess.append(r.forces[0, -1, 0] / pc - 1.0)
        assert np.abs(r.nodes[0, -1, :, 2]).max() > 1e-3 or np.abs(r.nodes[0, -1, :, 1]).max() > 1e-3
    assert 0.0 < excess[1] < 3e-3, excess
    assert excess[1] < 0.5 * excess[0]


def test_greenhill_twist_buckling_load():
    """Dead axial end couples +-M e_x, free twist, pinned ends: the buckling load drops by M^2 / 4
    (Greenhill: P + M^2 / 4 = pi^2, in units B = L = 1), measured at Bu = 1e-4 for M = 4 and 5.5
    against M = 0; each load above the theory by less than 0.5 %."""
    p0, _ = gaussian_start(N)
    loads = {}
    for m in (0.0, 4.0, 5.5):
        r = sim3d(p0, np.zeros((1, 3)), 1e-4, 0.0, 0.0, 0.5, 10.0, end_moment=m, steps=400, growth_m=16,
                       n_times=11, device="cpu")
        assert r.status[0] == 0
        loads[m] = r.forces[0, -1, 0]
        theory = np.pi**2 - m * m / 4
        assert 0.0 < loads[m] / theory - 1.0 < 5e-3, (m, loads[m], theory)
    for m in (4.0, 5.5):
        drop = loads[0.0] - loads[m]
        assert drop == pytest.approx(m * m / 4, rel=1e-2)


def test_held_twist_matches_reference3d():
    """Held twist (end links do not spin about their tangents): the recorded forces equal the
    reference's rate solve at the recorded states, and the short-time trajectory agrees with
    reference3d's solve_ivp to the scheme's truncation error."""
    n = 8
    rng = np.random.default_rng(7)
    p0 = start_quaternions(rng.normal(0, 0.05, n)[None], rng.normal(0, 0.05, n)[None])
    prm = R3.Params(bu=5.0, a=0.2, gamma=0.5, twist_ratio=0.8, spin_drag=1e-2, twist_bc="held")
    T = 1e-3
    r = sim3d(p0, np.zeros((1, 3)), prm.bu, prm.a, 0.0, prm.gamma, T, twist_ratio=prm.twist_ratio,
                   spin_drag=prm.spin_drag, twist_bc="held", steps=400, growth_m=16, n_times=3, device="cpu",
                   newton_rtol=1e-13)
    assert r.status[0] == 0
    for j in range(3):
        om, f0, fN, mu = R3.rates(r.p[0, j], r.nodes[0, j, 0], prm)
        np.testing.assert_allclose(r.forces[0, j], np.concatenate([f0, fN]), rtol=1e-9,
                                   atol=1e-9 * np.abs(fN).max())
    ref = R3.solve_reference(p0[0], np.zeros(3), prm, np.array([0.0, T]), rtol=1e-11, atol=1e-14)
    assert np.abs(r.nodes[0, -1] - ref["nodes"][-1]).max() < 1e-6
    free = sim3d(p0, np.zeros((1, 3)), prm.bu, prm.a, 0.0, prm.gamma, T, twist_ratio=prm.twist_ratio,
                      spin_drag=prm.spin_drag, steps=400, growth_m=16, n_times=3, device="cpu")
    assert np.abs(free.nodes[0, -1] - r.nodes[0, -1]).max() > 1e-5        # the BC matters here


@pytest.mark.parametrize("twist_bc, var", [("free", 1e-14), ("held", 1e-14), ("held", 1e-4)])
def test_chain_solver_matches_dense_lu(twist_bc, var):
    """The O(N) 3x3-block elimination solves the same Newton system as the dense LU with pivoting:
    with full Newton both take the same iterations and give the same trajectories and forces to
    round-off, from the singular start through buckling (clamp, twist_ratio 0.7, asymmetry)."""
    n = 12
    p0, _ = gaussian_start(n=n, seed=3, var=var)
    kw = dict(steps=300, growth_m=16, n_times=5, device="cpu", newton_rtol=1e-12, newton_test="update", clamp_on=True,
              twist_ratio=0.7, spin_drag=1e-2, twist_bc=twist_bc, reuse_jacobian=False)
    d = sim3d(p0, np.zeros((1, 3)), 50.0, 0.3, 1.0, 0.6, 0.018, solver="dense", **kw)
    c = sim3d(p0, np.zeros((1, 3)), 50.0, 0.3, 1.0, 0.6, 0.018, solver="chain", **kw)
    assert d.status[0] == 0 and c.status[0] == 0
    np.testing.assert_array_equal(d.newton_max, c.newton_max)
    np.testing.assert_allclose(c.nodes, d.nodes, rtol=0, atol=1e-11)
    np.testing.assert_allclose(c.forces, d.forces, rtol=0, atol=1e-11 * np.abs(d.forces).max())


def test_kernels_compile_for_cuda(tmp_path):
    """The 3D kernels have no CPU-only constructs: the default variant (chain solver, N = 30)
    compiles to sm_90 PTX through NVRTC (no GPU needed; skipped where Warp has no NVRTC)."""
    k = K3.build(30, "float64")
    try:
        wp.compile_aot_module(k.advance.module, arch=90, module_dir=str(tmp_path), use_ptx=True)
    except Exception as e:          # no CUDA toolkit / NVRTC in this Warp build
        if "nvrtc" in str(e).lower() or "cuda" in str(e).lower():
            pytest.skip(f"no NVRTC: {e}")
        raise
    assert any(name.endswith(".ptx") for name in __import__("os").listdir(tmp_path))


def test_a_joint_folds_through_pi_as_in_2d():
    """N = 10 at Bu = 10 from a planar start folds its middle joint through pi near the end (2D joint
    angle up to 3.3): the joint rotation is continued past pi (docs/model3d.md), so the run goes on and
    follows the 2D engine to round-off through the crossing (measured 7e-13)."""
    p0, al = gaussian_start(n=10, seed=1, var=1e-14, var_z=0.0)
    kw = dict(steps=200, growth_m=16, n_times=201, device="cpu", newton_rtol=1e-13)
    r = sim3d(p0, np.zeros((1, 3)), 10.0, 0.0, 0.0, 0.5, 0.09, **kw)
    r2 = simulate(np.cumsum(al, axis=1), np.zeros((1, 2)), RunParams(10.0, 0.0, 0.0, 0.5, 0.09), **two_d(kw))
    assert r.status[0] == 0 and r2.status[0] == 0
    alpha = np.abs(r2.q[0, :, 3:]).max(axis=1)
    assert alpha[-1] > 1.04 * np.pi
    th2 = np.cumsum(r2.q[0, :, 2:], axis=1)
    th3 = 2 * np.arctan2(r.p[0, :, :, 3], r.p[0, :, :, 0])
    d = np.abs(np.mod(th3 - th2 + np.pi, 2 * np.pi) - np.pi).max(axis=1)
    before = alpha < 0.99 * np.pi
    assert d[before].max() < 1e-11 and d.max() < 1e-11, (d[before].max(), d.max())


@pytest.mark.parametrize("solver, twist_bc", [("chain", "free"), ("chain", "held"), ("dense", "free")])
def test_cuda_memory_order_gives_the_same_bits(solver, twist_bc):
    """The scratch order CUDA uses (run index fastest) run on the CPU: bit-identical records to the
    CPU order, for a batch of runs with different parameters (the CUDA path of the host code)."""
    n, runs = 10, 3
    rng = np.random.default_rng(8)
    p0 = start_quaternions(rng.normal(0, 1e-3, (runs, n)), rng.normal(0, 1e-3, (runs, n)))
    x1 = rng.normal(0, 0.1, (runs, 3))
    kw = dict(twist_ratio=[0.7, 1.0, 1.3], spin_drag=1e-2, twist_bc=twist_bc, solver=solver, steps=100, growth_m=8, first_step=1e-6,
              n_times=3, device="cpu", clamp_on=True)
    a = sim3d(p0, x1, [5.0, 10.0, 20.0], [0.0, 0.3, 1.0], [0.0, 1.0, 5.0], 0.5, 0.02, run_fastest=False, **kw)
    b = sim3d(p0, x1, [5.0, 10.0, 20.0], [0.0, 0.3, 1.0], [0.0, 1.0, 5.0], 0.5, 0.02, run_fastest=True, **kw)
    assert np.all(a.status == 0)
    for key in ("p", "nodes", "d1", "forces", "newton_max"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    # and the runs are independent: run 1 alone (same grid) gives the same bits as in the batch
    c = sim3d(p0[1:2], x1[1:2], 10.0, 0.3, 1.0, 0.5, 0.02, run_fastest=True,
                   **{**kw, "twist_ratio": 1.0})
    np.testing.assert_array_equal(c.nodes[0], a.nodes[1])


def test_a_batch_larger_than_the_memory_budget_runs_as_sub_batches():
    """max_bytes that holds two runs: a batch of five runs as three sub-batches on the batch's grid,
    bit-identical to the whole batch (different parameters per run, first_step from the whole batch)."""
    n, runs = 8, 5
    rng = np.random.default_rng(3)
    p0 = start_quaternions(rng.normal(0, 1e-3, (runs, n)), rng.normal(0, 1e-3, (runs, n)))
    bu = [5.0, 8.0, 10.0, 12.0, 20.0]
    kw = dict(steps=60, growth_m=8, n_times=3, device="cpu")
    whole = sim3d(p0, np.zeros((runs, 3)), bu, 0.2, 0.0, 0.5, 0.02, **kw)
    per = bytes_per_run3d(n, len(whole.tau) + 1)          # the records and the settle state
    split = sim3d(p0, np.zeros((runs, 3)), bu, 0.2, 0.0, 0.5, 0.02, max_bytes=2 * per + 1, **kw)
    assert split.info["sub_batches"] == 3 and "sub_batches" not in whole.info
    assert np.all(whole.status == 0)
    for key in ("t", "p", "nodes", "d1", "forces", "status", "newton_max", "settle_nodes"):
        np.testing.assert_array_equal(getattr(split, key), getattr(whole, key))


def test_simulate3d_takes_the_typed_options_of_2d():
    """simulate3d(p0, x1, RunParams, numerics=, save=, physics=, kernel=, rod=): the objects give the
    numbers of the same options given flat (``split``), None is each object's defaults, t_final
    defaults to 0.9 / Bu as in 2D, and the Rod defaults are the 3D model's."""
    from warp_filament.options import DEFAULT_SPIN_DRAG, Kernel, Numerics, Physics, Rod, SaveAt

    assert Rod() == Rod(twist_ratio=1.0, spin_drag=DEFAULT_SPIN_DRAG, end_moment=0.0, twist_bc="free")
    p0, _ = gaussian_start(8, seed=4, var=1e-6)
    typed = simulate3d(p0, np.zeros((1, 3)), RunParams(10.0, 0.3, 1.0, 0.5), numerics=Numerics(steps=200, growth_m=16),
                       physics=Physics(clamp_on=True), save=SaveAt(times=5), kernel=Kernel(chunk_steps=7),
                       rod=Rod(twist_ratio=0.7), device="cpu")
    flat = sim3d(p0, np.zeros((1, 3)), 10.0, 0.3, 1.0, 0.5, 0.09, steps=200, growth_m=16, n_times=5, twist_ratio=0.7,
                 chunk_steps=7, device="cpu")        # the carried Newton test starts afresh at every launch
    assert typed.status[0] == 0
    for key in ("t", "p", "nodes", "forces", "newton_max", "settle_nodes"):
        np.testing.assert_array_equal(getattr(typed, key), getattr(flat, key))


def test_keep_final_gives_the_last_record_and_the_settle_state_bit_for_bit():
    """SaveAt(keep="final") in 3D: only the last record comes back, equal bit for bit to the last of
    keep="all", with the same settle state (the classes' inputs)."""
    p0, _ = gaussian_start(n=8, seed=2)
    kw = dict(steps=60, growth_m=8, n_times=5, device="cpu")
    a = sim3d(p0, np.zeros((1, 3)), 10.0, 0.2, 1.0, 0.5, 0.05, **kw)
    f = sim3d(p0, np.zeros((1, 3)), 10.0, 0.2, 1.0, 0.5, 0.05, keep="final", **kw)
    assert a.nodes.shape[1] == 5 and f.nodes.shape[1] == 1
    for key in ("p", "nodes", "d1", "forces"):
        np.testing.assert_array_equal(getattr(f, key)[:, 0], getattr(a, key)[:, -1])
    np.testing.assert_array_equal(f.settle_nodes, a.settle_nodes)
    np.testing.assert_array_equal(f.tau, a.tau[-1:])


@pytest.mark.parametrize("twist_bc, tol", [("free", 1e-12), ("held", 1e-11)])
def test_solve32_matches_float64(twist_bc, tol):
    """Kernel(solve32=True): the float32 elimination under the float64 residual (float64 through the
    singular start and in the rate solve) gives the float64 engine's nodes and forces within ``tol``
    (measured 1.5e-14 L / 2.7e-13 L), N = 30, 8 runs from the paper's noise, Bu 300, a 0.3, C 1,
    with the update test (the carried test's acceptance moves iterates by more: 8e-11 L here, within
    its own rule, ``test_carried_newton_test_matches_update``)."""
    rng = np.random.default_rng(0)
    n, runs = 30, 8
    p0 = start_quaternions(rng.normal(0, 1e-7, (runs, n)), rng.normal(0, 1e-7, (runs, n)))
    kw = dict(steps=2000, n_times=11, device="cpu", twist_bc=twist_bc, newton_test="update")
    a = sim3d(p0, np.zeros((runs, 3)), 300.0, 0.3, 1.0, 0.5, 0.003, solve32=False, **kw)
    b = sim3d(p0, np.zeros((runs, 3)), 300.0, 0.3, 1.0, 0.5, 0.003, solve32=True, **kw)
    assert np.all(a.status == 0) and np.all(b.status == 0)
    assert a.info["solve32"] is False and b.info["solve32"] is True
    d = np.abs(a.nodes - b.nodes).max()
    assert 0 < d < tol, d                                  # not the same kernel, the same solution
    fa, fb = a.forces[:, 1:], b.forces[:, 1:]
    assert np.abs(fa - fb).max() < 100 * tol * np.abs(fa).max()


@pytest.mark.parametrize("twist_bc", ["free", "held"])
def test_carried_newton_test_matches_update(twist_bc):
    """The default Newton test ("carried": accept on the contraction rate carried from the previous
    step) against the update test (accept on the last correction): the same nodes within 1e-9 L
    (the 2D rule for a test that changes iterates), fewer iterations in all, N = 30, 8 paper-noise
    runs, Bu 300, a 0.3, C 1."""
    rng = np.random.default_rng(1)
    n, runs = 30, 8
    p0 = start_quaternions(rng.normal(0, 1e-7, (runs, n)), rng.normal(0, 1e-7, (runs, n)))
    kw = dict(steps=2000, n_times=11, device="cpu", twist_bc=twist_bc)
    u = sim3d(p0, np.zeros((runs, 3)), 300.0, 0.3, 1.0, 0.5, 0.003, newton_test="update", **kw)
    c = sim3d(p0, np.zeros((runs, 3)), 300.0, 0.3, 1.0, 0.5, 0.003, **kw)
    assert c.info["newton_test"] == "carried" and u.info["newton_test"] == "update"
    assert np.all(u.status == 0) and np.all(c.status == 0)
    d = np.abs(u.nodes - c.nodes).max()
    assert 0 < d < 1e-9, d
