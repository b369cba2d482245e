"""The on-chip chain kernel (``storage="shared"``: per-run scratch in shared memory on CUDA, a
static buffer on the CPU device) against the chain and the dense LU on the same states."""
import numpy as np
import pytest

from conftest import noise_state
import warp_filament.kernels as K
from warp_filament.benchmark import buckled
from warp_filament.engine import simulate


def nodes(q):
    """Node positions (runs, times, N+1, 2) from records (x_1, y_1, theta_1, alpha_2..alpha_N)."""
    n = q.shape[-1] - 2
    th = np.cumsum(q[..., 2:], axis=-1)
    z = np.zeros(q.shape[:-1] + (1,))
    x = q[..., :1] + np.concatenate([z, np.cumsum(np.cos(th), -1) / n], -1)
    y = q[..., 1:2] + np.concatenate([z, np.cumsum(np.sin(th), -1) / n], -1)
    return np.stack([x, y], -1)


def batch(n, runs=3):
    """``runs`` paper-noise states with their own (Bu, a, C)."""
    th = np.concatenate([noise_state(n=n, seed=s)[0] for s in range(runs)])
    return th, np.zeros((runs, 2)), np.array([10.0, 30.0, 3.0][:runs]), np.array([0.3, 0.0, 1.0][:runs]), \
        np.array([1.0, 100.0, 0.0][:runs])


@pytest.mark.parametrize("reuse, clamp, protocol", [(True, True, "ramp"), (False, False, "constant")])
def test_onchip_matches_chain_and_dense(reuse, clamp, protocol):
    """N = 3 from the paper's noise through buckling: the on-chip kernel with float32 factors and
    the first factorisation reused, with float64 factors (the fused chain's arithmetic), and the
    lean layouts (float32 factors, refactored every iteration; theta and b on chip or global) give
    the node positions of the chain (separate passes) and of the dense LU to 1e-9 L, with
    simplified and with full Newton, with and without the clamp and a drive protocol.  So do the
    full, lean-global-t, mid-global-t, slim-global-t and thin-global-t layouts with the Newton step's
    linear algebra in float32 after the singular start (``solve_precision``: residual and theta in
    float64), and
    thin-global-t in float64 (wx, wy recomputed in the update pass, x, q0, q1 in global memory)."""
    n = 3
    th, x1, bu, a, c = batch(n)
    # predictor_extra = 0: the on-chip kernel's predictor in the global kernels too (the same iterates)
    kw = dict(steps=300, growth_m=16, n_times=7, device="cpu", clamp_on=clamp, reuse_jacobian=reuse,
              protocol=protocol, protocol_time=0.3 if protocol != "constant" else None, predictor_extra=0)
    t_end = 0.9 / bu
    d = simulate(th, x1, bu, a, c, 0.5, t_end, solver="dense", **kw)
    k = simulate(th, x1, bu, a, c, 0.5, t_end, solver="chain", **kw)
    o32 = simulate(th, x1, bu, a, c, 0.5, t_end, storage="shared", **kw)
    o64 = simulate(th, x1, bu, a, c, 0.5, t_end, storage="shared", factor_precision="float64", reuse_first=False,
                   **kw)
    lean = [simulate(th, x1, bu, a, c, 0.5, t_end, storage="shared", onchip_layout=lay, **kw)
            for lay in ("lean", "lean-global")]
    lean += [simulate(th, x1, bu, a, c, 0.5, t_end, storage="shared", onchip_layout=lay, solve_precision="float32",
                      reuse_first=False, **kw) for lay in ("full", "lean-global-t", "mid-global-t", "slim-global-t",
                                                           "thin-global-t")]
    lean += [simulate(th, x1, bu, a, c, 0.5, t_end, storage="shared", onchip_layout="thin-global-t", **kw)]
    assert [r.info.get("solve_precision_after") for r in lean] == [None, None] + ["float32"] * 5 + [None]
    for r in (d, k, o32, o64, *lean):
        assert np.all(r.status == 0), r.status
    assert o32.info["storage"] == o64.info["storage"] == "shared" and k.info["storage"] == "global"
    pk = nodes(k.q)
    for r in (d, o32, o64, *lean):
        assert np.abs(nodes(r.q) - pk).max() < 1e-9
    assert np.abs(nodes(o32.q) - nodes(d.q)).max() < 1e-9
    if not reuse:                 # full Newton: the same matrix at every iterate, the same counts
        np.testing.assert_array_equal(o64.newton_max, k.newton_max)
    np.testing.assert_allclose(o64.forces, k.forces, rtol=1e-9, atol=1e-9 * np.abs(k.forces).max())


def test_onchip_large_n_and_fallback():
    """N = 90 still fits a 32-run block (float32 factors) and matches the fused chain to 1e-9 L
    after buckling; N = 200 does not fit and falls back to the global fused kernel (same results)."""
    assert K.onchip_block(90) == 32 and K.onchip_block(200) == 0
    assert K.build(200, storage="shared").storage == "global"
    for n in (90, 200):
        th, x1, bu, a, c = batch(n, runs=2)
        kw = dict(steps=200, growth_m=16, n_times=3, device="cpu", clamp_on=True)
        f = simulate(th, x1, bu, a, c, 0.5, 0.9 / bu, fused=True, storage="global", **kw)
        o = simulate(th, x1, bu, a, c, 0.5, 0.9 / bu, storage="shared", **kw)
        assert np.all(f.status == 0) and np.all(o.status == 0)
        assert o.info["storage"] == ("shared" if n == 90 else "global")
        assert np.abs(nodes(o.q) - nodes(f.q)).max() < 1e-9


FP32_KW = dict(steps=300, growth_m=8, n_times=11, device="cpu", precision="float32")


@pytest.fixture(scope="module")
def fp32_chain():
    """A buckled N = 12 state (3 runs) and the float32 global fused chain's run from it."""
    th, x1 = buckled(3, 12, "cpu", "float64", "chain")
    return th, x1, simulate(th, x1, 10.0, 0.3, 5.0, 0.5, 0.09, fused=True, storage="global", **FP32_KW)


@pytest.mark.parametrize("layout", ["full", "lean-global-t", "mid-global-t", "slim-global-t", "thin-global-t"])
def test_onchip_float32_matches_the_float32_chain(layout, fp32_chain):
    """In float32 (the state and the solve) every on-chip layout, with its global loads pipelined
    (``PIPE``: also slim and thin here), follows the global fused chain from a buckled state to
    fp32 round-off (measured 9.5e-7 L; a load of the wrong link moves it by O(1))."""
    th, x1, f = fp32_chain
    o = simulate(th, x1, 10.0, 0.3, 5.0, 0.5, 0.09, storage="shared", onchip_layout=layout, **FP32_KW)
    assert o.info["storage"] == "shared" and np.all(f.status == 0) and np.all(o.status == 0)
    assert np.abs(nodes(o.q) - nodes(f.q)).max() < 1e-5


def test_acceptance_tests_save_iterations_not_accuracy():
    """newton_test = "rate" (accept an iterate once its contraction-rate error estimate is within
    kappa of the tolerance) lowers the Newton maxima of the global fused chain and raises none of
    the on-chip kernel with float32 linear algebra; "carried" (that test from the first iteration on, with the
    previous step's rate) changes the iterates further, i.e. it accepts some first iterates that
    the rate test refines.  Both move the node positions by less than 1e-9 L against the update
    test (N = 12, the paper's noise through buckling)."""
    n = 12
    th, x1, bu, a, c = batch(n)
    kw = dict(steps=300, growth_m=16, n_times=7, device="cpu", clamp_on=True)
    for extra in (dict(storage="global", fused=True),
                  dict(storage="shared", onchip_layout="lean-global-t", solve_precision="float32")):
        u = simulate(th, x1, bu, a, c, 0.5, 0.9 / bu, **kw, **extra)
        r = simulate(th, x1, bu, a, c, 0.5, 0.9 / bu, newton_test="rate", **kw, **extra)
        f = simulate(th, x1, bu, a, c, 0.5, 0.9 / bu, newton_test="carried", **kw, **extra)
        assert np.all(u.status == 0) and np.all(r.status == 0) and np.all(f.status == 0)
        assert np.all(r.newton_max <= u.newton_max)
        if extra["storage"] == "global":   # float32 linear algebra: the same maxima here (kappa = 0.1)
            assert r.newton_max.sum() < u.newton_max.sum()
        assert f.info["newton_test"] == "carried" and np.abs(nodes(f.q) - nodes(r.q)).max() > 0.0
        for t in (r, f):
            assert np.abs(nodes(t.q) - nodes(u.q)).max() < 1e-9


def test_newton_tally_acceptance_rules():
    """newton_tally: test 2 accepts a first iterate when est (d + tol) <= tol, never with est >= 1;
    tests 0 and 1 never accept a first iterate whose update exceeds the tolerance; from the second
    iteration on, the rate tests accept when rate (d + kappa tol) <= kappa tol (rate = d / dprev)."""
    import warp as wp
    from warp_filament.kernels.newton import newton_tally

    @wp.kernel
    def tally(it: wp.array(dtype=int), d: wp.array(dtype=wp.float64), dprev: wp.array(dtype=wp.float64),
              est: wp.array(dtype=wp.float64), kappa: wp.array(dtype=wp.float64), test: wp.array(dtype=int),
              out: wp.array(dtype=int)):
        i = wp.tid()
        it2, r, dp, done = newton_tally(it[i], d[i], dprev[i], wp.float64(1.0), wp.float64(1.0),
                                        wp.float64(1e-10), wp.float64(1e-300), test[i], est[i], kappa[i])
        out[i] = int(done)

    cases = [  # (it, d, dprev, est, kappa, test, accepted)
        (0, 5e-10, 0.0, 0.1, 1.0, 2, 1),      # 0.1 * 6e-10 <= 1e-10
        (0, 5e-10, 0.0, 0.25, 1.0, 2, 0),     # 0.25 * 6e-10 > 1e-10
        (0, 5e-10, 0.0, 1.0, 1.0, 2, 0),      # est 1: never
        (0, 5e-10, 0.0, 0.1, 1.0, 1, 0),      # test 1: not at the first iteration
        (0, 5e-10, 0.0, 0.1, 1.0, 0, 0),      # test 0: the update only
        (0, 5e-11, 0.0, 2.0, 1.0, 2, 1),      # an update within the tolerance always passes
        (1, 5e-10, 1e-8, 1.0, 1.0, 1, 1),     # rate 0.05: 0.05 * 6e-10 <= 1e-10 with kappa 1
        (1, 5e-10, 1e-8, 1.0, 0.1, 1, 0),     # ... but not within kappa 0.1: 2.55e-11 > 1e-11
        (1, 1.5e-10, 1.5e-8, 1.0, 0.1, 2, 1),  # rate 0.01: 1.6e-12 <= 1e-11
        (1, 1.5e-10, 1.5e-8, 1.0, 0.1, 0, 0),  # test 0: 1.5e-10 > 1e-10
    ]
    cols = list(zip(*cases))
    arr = lambda v, t: wp.array(list(v), dtype=t, device="cpu")
    out = wp.zeros(len(cases), dtype=int, device="cpu")
    wp.launch(tally, dim=len(cases), device="cpu", inputs=[arr(cols[0], int), arr(cols[1], wp.float64),
              arr(cols[2], wp.float64), arr(cols[3], wp.float64), arr(cols[4], wp.float64), arr(cols[5], int), out])
    assert out.numpy().tolist() == list(cols[6])


def test_onchip_sincos_is_sin_and_cos():
    """sincos_f64 / sincos_f32 (the on-chip kernels' one-reduction sine and cosine) return (sin x,
    cos x), equal to Warp's sin and cos on the CPU device, over angles of several periods."""
    import numpy as np
    import warp as wp
    from warp_filament.kernels.solvers.onchip import sincos_f32, sincos_f64

    @wp.kernel
    def both(x: wp.array(dtype=wp.float64), xf: wp.array(dtype=wp.float32), out: wp.array2d(dtype=wp.float64),
             outf: wp.array2d(dtype=wp.float32)):
        i = wp.tid()
        sc = sincos_f64(x[i])
        out[i, 0] = sc[0] - wp.sin(x[i])
        out[i, 1] = sc[1] - wp.cos(x[i])
        out[i, 2] = sc[0]
        scf = sincos_f32(xf[i])
        outf[i, 0] = scf[0] - wp.sin(xf[i])
        outf[i, 1] = scf[1] - wp.cos(xf[i])

    xs = np.linspace(-20.0, 20.0, 257)
    x = wp.array(xs, dtype=wp.float64, device="cpu")
    xf = wp.array(xs.astype(np.float32), dtype=wp.float32, device="cpu")
    out = wp.zeros((len(xs), 3), dtype=wp.float64, device="cpu")
    outf = wp.zeros((len(xs), 2), dtype=wp.float32, device="cpu")
    wp.launch(both, dim=len(xs), device="cpu", inputs=[x, xf, out, outf])
    o = out.numpy()
    assert np.all(o[:, :2] == 0.0) and np.all(outf.numpy() == 0.0)
    assert np.allclose(o[:, 2], np.sin(xs), rtol=0, atol=1e-15)     # the sine first, not the cosine


def test_turn_half_is_the_angle_sum():
    """turn_half (the on-chip trig cache turned by a small angle instead of a sincos) rotates
    (sin, cos) of t / 2 by e / 2 to round-off for |e / 2| <= TURN_MAX, in float64 and float32, and
    48 turns in a row (more than the default max_newton = 20 Newton iterations between two
    recomputations by the predictor) stay within 2e-15 of sin and cos of the summed angle."""
    import warp as wp
    from warp_filament.kernels.solvers.onchip import TURN_MAX, make_turn
    t64, t32 = make_turn(wp.float64, None), make_turn(wp.float32, None)
    m = 48

    @wp.kernel
    def turns(q: wp.array(dtype=wp.float64), ch: wp.array(dtype=wp.float64), e: wp.array2d(dtype=wp.float64),
              out: wp.array2d(dtype=wp.float64), out32: wp.array(dtype=wp.vec2f)):
        i = wp.tid()
        a = q[i]
        b = ch[i]
        for j in range(m):
            a, b = t64(a, b, e[i, j])
            if j == 0:
                out[i, 0] = a
                out[i, 1] = b
        out[i, 2] = a
        out[i, 3] = b
        af, bf = t32(wp.float32(q[i]), wp.float32(ch[i]), wp.float32(e[i, 0]))
        out32[i] = wp.vec2f(af, bf)

    rng = np.random.default_rng(5)
    cases = 4000
    t = rng.uniform(-8.0, 8.0, cases)
    e = rng.uniform(-2.0, 2.0, (cases, m)) * TURN_MAX
    e[:8, 0] = np.array([1.0, -1.0, 0.5, 1e-3, 1e-8, 0.0, -0.7, 0.99]) * 2.0 * TURN_MAX   # the range's ends
    q, ch = np.sin(t / 2), np.cos(t / 2)
    out = wp.zeros((cases, 4), dtype=wp.float64, device="cpu")
    out32 = wp.zeros(cases, dtype=wp.vec2f, device="cpu")
    wp.launch(turns, dim=cases, device="cpu", inputs=[wp.array(q, dtype=wp.float64, device="cpu"),
              wp.array(ch, dtype=wp.float64, device="cpu"), wp.array(e, dtype=wp.float64, device="cpu"), out, out32])
    o, o32 = out.numpy(), out32.numpy()
    ld = np.longdouble                       # the exact rotation of the same inputs (80-bit)
    x = e[:, 0].astype(ld) / 2
    rot = np.stack([q * np.cos(x) + ch * np.sin(x), ch * np.cos(x) - q * np.sin(x)], -1)
    assert np.abs(o[:, :2] - rot).max() < 2.5e-16
    assert np.abs(o32 - rot).max() < 3e-7
    tt = (t.astype(ld) + e.astype(ld).sum(1)) / 2
    assert np.abs(o[:, 2:] - np.stack([np.sin(tt), np.cos(tt)], -1)).max() < 2e-15


def test_float32_solve_needs_the_onchip_kernel():
    """solve_precision = "float32" with the global kernel forced is refused with a clear message
    (automatic storage on the CPU device runs float64 and says so in info)."""
    from warp_filament.validate import SceneError
    th, x1, bu, a, c = batch(3, runs=1)
    with pytest.raises(SceneError, match="on-chip kernel only"):
        simulate(th, x1, bu, a, c, 0.5, 0.9 / bu, steps=40, growth_m=8, device="cpu", storage="global",
                 solve_precision="float32")
    r = simulate(th, x1, bu, a, c, 0.5, 0.9 / bu, steps=40, growth_m=8, device="cpu", solve_precision="float32")
    assert r.info["storage"] == "global" and r.info["solve_precision"] == "float64"
