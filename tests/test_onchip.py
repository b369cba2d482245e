"""The on-chip chain kernel (``Kernel(variant="onchip")``: per-run scratch in shared memory on CUDA, a
static buffer on the CPU device) against the chain and the dense LU on the same states."""
import numpy as np
import pytest

from warp_filament.validate import SceneError

from conftest import noise_state
import warp_filament.kernels as K
from warp_filament.benchmark import buckled
from warp_filament.engine import simulate
from warp_filament.options import Kernel, Numerics, RunParams, SaveAt, split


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
    """N = 3 from the paper's noise through buckling: the on-chip kernel (float32 factors on chip),
    with its Newton step's linear algebra in float64 (``solve32=False``) and in float32 after the
    singular start (``solve32``, the default: residual and theta in float64), gives the node
    positions of the chain (separate passes) and of the dense LU to 1e-9 L, with simplified and
    with full Newton, with and without the clamp and a drive protocol; its recorded forces are the
    chain's to 1e-9."""
    n = 3
    th, x1, bu, a, c = batch(n)
    p = RunParams(bu, a, c, 0.5, 0.9 / bu)
    # predictor_extra = 0: the on-chip kernel's predictor in the global kernels too (the same iterates)
    kw = dict(steps=300, growth_m=16, times=7, clamp_on=clamp, reuse_jacobian=reuse,
              protocol=protocol, protocol_time=0.3 if protocol != "constant" else None, predictor_extra=0)
    d = simulate(th, x1, p, **split(solver="dense", **kw), device="cpu")
    k = simulate(th, x1, p, **split(solver="chain", **kw), device="cpu")
    o32 = simulate(th, x1, p, **split(variant="onchip", **kw), device="cpu")
    o64 = simulate(th, x1, p, **split(variant="onchip", solve32=False, **kw), device="cpu")
    assert o32.info.get("solve_precision_after") == "float32" and "solve_precision_after" not in o64.info
    for r in (d, k, o32, o64):
        assert np.all(r.status == 0), r.status
    assert o32.info["variant"] == o64.info["variant"] == "onchip" and k.info["variant"] == "unfused"
    assert o32.info["storage"] == o64.info["storage"] == "shared" and k.info["storage"] == "global"
    assert d.info["variant"] == "dense"
    pk = nodes(k.q)
    for r in (d, o32, o64):
        assert np.abs(nodes(r.q) - pk).max() < 1e-9
    assert np.abs(nodes(o32.q) - nodes(d.q)).max() < 1e-9
    if not reuse:                 # full Newton: the same matrix at every iterate, the same counts
        np.testing.assert_array_equal(o64.newton_max, k.newton_max)
    np.testing.assert_allclose(o64.forces, k.forces, rtol=1e-9, atol=1e-9 * np.abs(k.forces).max())


def test_onchip_block_sizes_and_fallback():
    """The on-chip scratch is ONCHIP_FACTORS float32 numbers per link in either precision: N = 90
    and 100 fit a block of 96 runs (the variants table's on-chip range), N = 200 only 32 (the table
    takes the global kernel there), and where not even ONCHIP_BLOCKS' smallest fits, ``build``
    falls back to the global fused kernel."""
    from warp_filament import variants
    assert K.onchip_bytes(90) == K.onchip_bytes(90, "float32") == 6 * 90 * 4
    assert K.onchip_block(90) == K.onchip_block(100) == 96 and K.onchip_block(200) == 32
    assert variants.onchip_fits(100, "float64") and not variants.onchip_fits(200, "float64")
    n_max = max(n for n in range(3, 2000) if K.onchip_block(n) > 0)
    assert K.onchip_block(n_max + 1) == 0
    assert K.build(n_max, fused=True, storage="shared").storage == "shared"
    assert K.build(n_max + 1, fused=True, storage="shared").storage == "global"


@pytest.mark.parametrize("n", [90, 200])
def test_onchip_large_n_matches_the_fused_chain(n):
    """N = 90 and 200 (forced on chip: a block of 96 and of 32 runs) match the global fused chain
    to 1e-9 L after buckling."""
    th, x1, bu, a, c = batch(n, runs=2)
    p = RunParams(bu, a, c, 0.5, 0.9 / bu)
    kw = dict(steps=200, growth_m=16, times=3, clamp_on=True)
    f = simulate(th, x1, p, **split(variant="global", **kw), device="cpu")
    o = simulate(th, x1, p, **split(variant="onchip", **kw), device="cpu")
    assert np.all(f.status == 0) and np.all(o.status == 0)
    assert f.info["variant"] == "global" and o.info["variant"] == "onchip" and o.info["storage"] == "shared"
    assert np.abs(nodes(o.q) - nodes(f.q)).max() < 1e-9


FP32_NUM = Numerics(steps=300, growth_m=8, precision="float32")
FP32_SAVE = SaveAt(times=11)


@pytest.fixture(scope="module")
def fp32_chain():
    """A buckled N = 12 state (3 runs) and the float32 global fused chain's run from it."""
    th, x1 = buckled(3, 12, "cpu", "float64", "chain")
    return th, x1, simulate(th, x1, RunParams(10.0, 0.3, 5.0, 0.5, 0.09), numerics=FP32_NUM, save=FP32_SAVE,
                            kernel=Kernel(variant="global"), device="cpu")


def test_onchip_float32_matches_the_float32_chain(fp32_chain):
    """In float32 (the state and the solve) the on-chip kernel, with its global loads pipelined,
    follows the global fused chain from a buckled state to fp32 round-off (measured 9.5e-7 L; a
    load of the wrong link moves it by O(1))."""
    th, x1, f = fp32_chain
    o = simulate(th, x1, RunParams(10.0, 0.3, 5.0, 0.5, 0.09), numerics=FP32_NUM, save=FP32_SAVE,
                 kernel=Kernel(variant="onchip"), device="cpu")
    assert o.info["variant"] == "onchip" and o.info["storage"] == "shared"
    assert f.info["variant"] == "global" and np.all(f.status == 0) and np.all(o.status == 0)
    assert np.abs(nodes(o.q) - nodes(f.q)).max() < 1e-5


def test_acceptance_tests_save_iterations_not_accuracy():
    """newton_test = "rate" (accept an iterate once its contraction-rate error estimate is within
    kappa of the tolerance) lowers the Newton maxima of the global fused chain and raises none of
    the on-chip kernel with float32 linear algebra; "carried" (that test from the first iteration on, with the
    previous step's rate; the chain's default) changes the iterates further, i.e. it accepts some
    first iterates that the rate test refines.  Both move the node positions by less than 1e-9 L
    against the update test (N = 12, the paper's noise through buckling)."""
    n = 12
    th, x1, bu, a, c = batch(n)
    p = RunParams(bu, a, c, 0.5, 0.9 / bu)
    kw = dict(steps=300, growth_m=16, times=7, clamp_on=True)
    for extra in (dict(variant="global"), dict(variant="onchip", solve32=True)):
        u = simulate(th, x1, p, **split(newton_test="update", **kw, **extra), device="cpu")
        r = simulate(th, x1, p, **split(newton_test="rate", **kw, **extra), device="cpu")
        f = simulate(th, x1, p, **split(newton_test="carried", **kw, **extra), device="cpu")
        assert u.info["newton_test"] == "update" and r.info["newton_test"] == "rate"
        assert np.all(u.status == 0) and np.all(r.status == 0) and np.all(f.status == 0)
        assert np.all(r.newton_max <= u.newton_max)
        if extra["variant"] == "global":   # float32 linear algebra: the same maxima here (kappa = 0.1)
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


def test_float32_solve_runs_in_the_onchip_kernel_only():
    """solve32 (the Newton step's linear algebra in float32 under a float64 residual) is the
    on-chip kernel's: the automatic choice on the CPU device (the unfused chain) runs the float64 solve
    and says so in info, a forced global or unfused kernel with solve32 is refused naming the field,
    and the on-chip kernel switches after the singular start."""
    th, x1, bu, a, c = batch(3, runs=1)
    p = RunParams(bu, a, c, 0.5, 0.9 / bu)
    num = Numerics(steps=40, growth_m=8)
    r = simulate(th, x1, p, numerics=num, kernel=Kernel(solve32=True), device="cpu")
    assert r.info["variant"] == "unfused" and r.info["storage"] == "global"
    assert r.info["solve_precision"] == "float64" and "solve_precision_after" not in r.info
    for variant in ("global", "unfused"):
        with pytest.raises(SceneError, match="kernel.solve32"):
            simulate(th, x1, p, numerics=num, kernel=Kernel(variant=variant, solve32=True), device="cpu")
    o = simulate(th, x1, p, numerics=num, kernel=Kernel(variant="onchip"), device="cpu")
    assert o.info["solve_precision"] == "float64" and o.info["solve_precision_after"] == "float32"


def test_a_forced_onchip_batch_that_does_not_fit_reports_the_global_kernel():
    """Kernel(variant="onchip") at an N whose scratch fits no block (kernels.onchip_block = 0) runs
    the global fused kernel, and info says so: variant "global", storage "global"."""
    n = max(n for n in range(3, 2000) if K.onchip_block(n) > 0) + 1
    th = np.cumsum(np.full((1, n), 1e-3), axis=1)
    r = simulate(th, np.zeros((1, 2)), RunParams(10.0, t_final=0.09), numerics=Numerics(steps=20, growth_m=4),
                 save=SaveAt(times=3), kernel=Kernel(variant="onchip"), device="cpu")
    assert r.status[0] == 0 and r.info["storage"] == "global" and r.info["fused"]
    assert r.info["variant"] == "global"
