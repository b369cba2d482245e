"""On-chip solver: the chain elimination's fused Newton iteration with a run's per-link working set
in on-chip (shared) memory for all the steps of a launch (``storage="shared"``), one thread per run.

``onchip_bytes`` / ``onchip_block`` size the scratch; ``make_onchip(ctx, chain, drive, torques)``
returns the stepping kernel ``advance`` (same arguments as ``newton.advance``; launch with
block_dim = ``block``).  It uses the chain solver's elimination (``chain.eliminate``), link
(``chain.fused_link``, ``chain.tip_link``) and sweeps (``sweeps``) unchanged: the same matrix,
residual and solve as the fused chain.  Its Newton predictor is the scheme's (``grid.cpred``
through ``grid.order`` points): the extra points of ``schemes.predictor`` and their retry are the
global kernels' (``newton.advance``).
"""
from types import SimpleNamespace

import warp as wp

from ..params import HISTORY, packs
from ..newton import (STATUS_NEWTON, STATUS_NONFINITE, STATUS_OK, STATUS_SINGULAR, newton_start,
                      newton_tally_carried)
from .layout import OnchipFactors as O

# What the kernel keeps where (one layout, measured the fastest on an H100 against seven others,
# docs/performance.md "Kernel variants"): theta, the BDF history part b and the trig cache (the
# half-angle sine and cosine of each link) in global memory, theta iterated in its history slot;
# per link on chip, in float32, the numbers of ``layout.OnchipFactors`` (ONCHIP_FACTORS of them).
# The scratch is per thread in dynamic shared memory, run (lane) index fastest.  Warp's tile
# element assignment ends in a __syncthreads, so the scratch is reached through the native
# accessors below on the kernel's dynamic shared memory, which an unused shared tile of the same
# size makes Warp reserve; on the CPU device (one run at a time, serial) the accessors use a static
# buffer instead.
ONCHIP_FACTORS = O.ROWS
ONCHIP_SMEM_MAX = 227 * 1024          # opt-in shared memory per block on H100/H200 (sm_90)
ONCHIP_BLOCKS = (256, 224, 192, 160, 128, 96, 64, 32)          # block sizes tried, largest first
_CPU_WORDS = 1 << 16                  # CPU buffer per accessor (elements): N up to ~10000

_ACC_SNIPPET = """
#if defined(__CUDA_ARCH__)
    extern __shared__ __align__(16) char wpf_onchip_smem[];
    float* p = reinterpret_cast<float*>(wpf_onchip_smem) + (unsigned)slot * (unsigned)bd + threadIdx.x;
#else
    static float wpf_onchip_buf[%d];
    float* p = wpf_onchip_buf + slot;
#endif
    if (write) { *p = v; return v; }
    return *p;
""" % _CPU_WORDS


@wp.func_native(_ACC_SNIPPET)
def onchip_f32(slot: int, v: wp.float32, write: int, bd: int) -> wp.float32:
    """Per-thread scratch element ``slot`` (float32): CUDA, element (slot, threadIdx.x) of a
    [slot, lane] array in the kernel's dynamic shared memory with bd = blockDim.x lanes (the block
    size as a compile-time constant, so that a link's components are immediate offsets of one
    address); CPU, element slot of a static buffer.  write = 1 stores v (and returns it), 0 loads."""
    ...


_SINCOS_SNIPPET = """
    T s, c;
#if defined(__CUDA_ARCH__)
    SINCOS(x, &s, &c);
#else
    s = wp::sin(x);
    c = wp::cos(x);
#endif
    return wp::vec_t<2, T>(s, c);
"""


@wp.func_native(_SINCOS_SNIPPET.replace("T", "double").replace("SINCOS", "sincos"))
def sincos_f64(x: wp.float64) -> wp.vec2d:
    """(sin x, cos x) from one argument reduction (CUDA ``sincos``: not bitwise ``sin`` and ``cos`` on
    an H100, trajectories within 6.7e-16 L: docs/performance.md); on the CPU, Warp's sin
    and cos."""
    ...


@wp.func_native(_SINCOS_SNIPPET.replace("T", "float").replace("SINCOS", "sincosf"))
def sincos_f32(x: wp.float32) -> wp.vec2f:
    """``sincos_f64`` for float32."""
    ...


# Trig cache turned instead of recomputed (layouts "-t"): where a Newton correction e moves a link
# angle, the update pass turns the cached sine and cosine of its half angle by e / 2 (Taylor
# polynomials, |e / 2| <= TURN_MAX; truncation below 3e-17 in float64, 3e-10 in float32) instead of
# a sincos; the predictor recomputes them at every step, so that at most max_newton turns accumulate
# round-off.  (Turning them in the predictor too, from the last converged angles, needs two more
# global loads per link and was slower: docs/performance.md.)
ROTATE = True
TURN_MAX = 1.0 / 32.0


def make_turn(S, module):
    """``turn_half(q, ch, e)`` for scalar type S: (sin, cos) of (t + e) / 2 from q = sin(t / 2),
    ch = cos(t / 2), by the angle-sum formulas with sin(e / 2) and cos(e / 2) - 1 from their Taylor
    polynomials (degree 7 / 6 in float64, 3 / 4 in float32; for |e / 2| <= TURN_MAX, where the first
    omitted terms are below 3e-17 and 3e-10)."""
    half = S(0.5)
    s3, s5, s7 = S(-1.0 / 6.0), S(1.0 / 120.0), S(-1.0 / 5040.0)
    c2, c4, c6 = S(-0.5), S(1.0 / 24.0), S(-1.0 / 720.0)
    f64 = S == wp.float64

    @wp.func(module=module)
    def turn_half(q: S, ch: S, e: S):
        x = half * e
        x2 = x * x
        sx = x
        cm = x2
        if wp.static(f64):
            sx = x + x * x2 * (s3 + x2 * (s5 + x2 * s7))
            cm = x2 * (c2 + x2 * (c4 + x2 * c6))
        else:
            sx = x + x * x2 * s3
            cm = x2 * (c2 + x2 * c4)
        return q + (q * cm + ch * sx), ch + (ch * cm - q * sx)

    return turn_half


def onchip_bytes(n: int, precision: str = "float64") -> int:
    """Shared-memory bytes one run (thread) of the on-chip kernel holds: ONCHIP_FACTORS float32
    numbers per link (either state precision)."""
    return ONCHIP_FACTORS * n * 4


def onchip_block(n: int, precision: str = "float64", smem_max: int = ONCHIP_SMEM_MAX) -> int:
    """Largest block of ONCHIP_BLOCKS whose scratch fits ``smem_max`` bytes; 0: it does not fit
    (the on-chip kernel falls back to the global-memory fused one)."""
    per = onchip_bytes(n, precision)
    return next((b for b in ONCHIP_BLOCKS if b * per <= smem_max), 0)

def _iteration(ctx, chain, torques, block: int, solve):
    """One Newton iteration on chip (``newton_onchip``: backward pass, the 2x2 complement, update
    pass) and the trig-cache pieces the predictor shares (``fwd_link``, ``SINCOS``), for ``block``
    runs per CUDA block; ``solve`` as in ``make_onchip``."""
    S, V2, V4, n, h, half, third, zero, one, two = ctx.consts()
    MOD, tiny, precision = ctx.module, ctx.tiny, ctx.precision
    fused_link, tip_link = chain.fused_link, chain.tip_link
    lin_ctx, lin_chain, lin_torques = solve if solve is not None else (ctx, chain, torques)
    chain_start, eliminate, coupling = lin_chain.chain_start, lin_chain.eliminate, lin_torques.coupling
    link_weights = lin_chain.link_weights
    back_link, forward_link, end_solve = lin_chain.sweeps.back_link, lin_chain.sweeps.forward_link, \
        lin_chain.sweeps.end_solve
    L, VL4, zl, onel = lin_ctx.S, lin_ctx.V4, lin_ctx.zero, lin_ctx.one   # the linear algebra's type
    F = wp.float32                         # the on-chip factors
    SINCOS = sincos_f64 if precision == "float64" else sincos_f32
    B = block
    # the backward and update passes take two links per loop iteration where n is even (unrolled by
    # Warp's codegen), so that the compiler may overlap one link's latency with the other's work;
    # a link's global loads are issued two links ahead of their use (software pipelining: the
    # compiler cannot move them there itself, since it must assume that a link's stores alias the
    # next link's loads)
    UNROLL = 2 if n % 2 == 0 else 1

    @wp.func(module=MOD)
    def fget(c: int, k: int):
        return L(onchip_f32(c * n + k, F(0.0), 0, B))

    @wp.func(module=MOD)
    def fset(c: int, k: int, v: L):
        onchip_f32(c * n + k, F(v), 1, B)

    turn_half = make_turn(S, MOD)

    @wp.func(module=MOD)
    def half_angle(t: S, q: S, ch: S, e: S):
        """(sin(t / 2), cos(t / 2)) of a link angle t = t_old + e, with (q, ch) those of t_old: turned
        by e / 2 (``turn_half``) where ROTATE and |e| <= 2 TURN_MAX, else from one sincos."""
        if wp.static(ROTATE) and wp.abs(e) <= S(2.0 * TURN_MAX):
            return turn_half(q, ch, e)
        sc = wp.static(SINCOS)(half * t)
        return sc[0], sc[1]

    @wp.func(module=MOD)
    def fwd_link(t: S, q: S, ch: S, bk: S, c0: S, acc: V4, cq: wp.array2d(dtype=S), csv: wp.array2d(dtype=S),
                 k: int, r: int):
        """Link k's terms of the tip velocity and the constraint sums at angle t (the first pass
        of ``newton_sweep``: ``chain.tip_link``) with q = sin(t / 2), ch = cos(t / 2), which the trig
        cache keeps (cq, csv)."""
        sv = two * q * ch
        w = c0 * t + bk
        cq[k, r] = q
        csv[k, r] = ch
        return tip_link(acc, w, q, sv)

    @wp.func(module=MOD)
    def backward_loads(cq: wp.array2d(dtype=S), csv: wp.array2d(dtype=S), bv: wp.array2d(dtype=S), k: int, r: int):
        """Link k's numbers that the backward pass loads: the cached half-angle sine q, sin theta
        = 2 q cos(theta / 2) and b."""
        q = cq[k, r]
        sv = two * q * csv[k, r]
        return q, sv, bv[k, r]

    @wp.func(module=MOD)
    def update_loads(th: wp.array2d(dtype=S), bv: wp.array2d(dtype=S), cq: wp.array2d(dtype=S),
                     csv: wp.array2d(dtype=S), k: int, r: int):
        """Link k's numbers that the update pass reads from global memory: (theta, b, the cached sin
        and cos of theta / 2)."""
        return th[k, r], bv[k, r], cq[k, r], csv[k, r]

    @wp.func(module=MOD)
    def backward_pass(c0: S, cc: S, lx: S, ly: S, gam: S, th: wp.array2d(dtype=S), bv: wp.array2d(dtype=S),
                      r: int, sums: V4, cq: wp.array2d(dtype=S), csv: wp.array2d(dtype=S)):
        """The backward pass of ``newton_sweep`` on chip: link by link from the distal end, the
        residual (``chain.fused_link``), the elimination (``chain.eliminate``; its factors into the
        scratch) and the backward sweep (``sweeps.back_link``; psi into the scratch).  sums = (tip
        velocity, constraint sums) at theta, from the predictor or the previous update pass; cq, csv
        the trig cache.  The linear algebra runs in L (the state precision, or float32 with
        ``solve``).  Returns (the elimination's end state, gx, gy)."""
        khl = L(one / h)
        vx = sums[0]
        vy = sums[1]
        gf = VL4(zl, zl, zl, zl)
        st = chain_start()
        qx = lx
        qy = ly
        ps = L(0.0)
        phx = L(0.0)
        phy = L(0.0)
        gx = L(0.0)
        gy = L(0.0)
        c0l = L(c0)
        ccl = L(cc)
        gaml = L(gam)
        tk = th[n - 1, r]
        tnext = S(0.0)
        # link k's cached sines, b and theta_{k-1}, loaded two links ahead (during link k+2; the
        # second set holds link k-1's)
        qn, svn, bn = backward_loads(cq, csv, bv, n - 1, r)
        tpn = th[n - 2, r]
        qn2, svn2, bn2 = backward_loads(cq, csv, bv, n - 2, r)
        tpn2 = th[wp.max(n - 3, 0), r]
        j0 = int(0)                            # UNROLL links per iteration (a dynamic loop)
        while j0 < n:
            for u in range(UNROLL):
                k = n - 1 - (j0 + u)
                q = qn
                sv = svn
                bk = bn
                tprev = S(0.0)
                # the next links' loads unconditional (indices clamped; a conditional load's merge
                # would wait for it at once): the ones past link 0 are not used
                if k > 0:
                    tprev = tpn
                qn = qn2
                svn = svn2
                bn = bn2
                tpn = tpn2
                qn2, svn2, bn2 = backward_loads(cq, csv, bv, wp.max(k - 2, 0), r)
                tpn2 = th[wp.max(k - 3, 0), r]
                c, w, vx, vy, vt, vn, fx, fy, xk = fused_link(k, tk, tprev, tnext, bk, q, sv, c0, vx, vy,
                                                              qx, qy, cc, gam)
                kl, ku = coupling(k, khl)
                cl = L(c)
                svl = L(sv)
                st = eliminate(st, k, cl, svl, L(w), L(vt), L(vn), L(qx), L(qy), c0l, onel, khl, ccl, gaml, gf)
                fset(O.IDD, k, st.idd)
                fset(O.S0, k, st.s0)
                fset(O.S1, k, st.s1)
                fset(O.Q0, k, st.q0)
                fset(O.Q1, k, st.q1)
                ps, phx, phy, gx, gy = back_link(ps, phx, phy, gx, gy, L(xk), ku, cl, svl, st.idd, st.ux, st.uy,
                                                 st.gvx, st.gvy)
                fset(O.XV, k, ps)
                qx = qx + fx
                qy = qy + fy
                tnext = tk
                tk = tprev
            j0 = j0 + UNROLL
        return st, gx, gy

    @wp.func(module=MOD)
    def update_pass(c0: S, u1x: S, dlx: L, dly: L, th: wp.array2d(dtype=S), bv: wp.array2d(dtype=S), r: int,
                    cq: wp.array2d(dtype=S), csv: wp.array2d(dtype=S)):
        """The forward pass of ``newton_sweep`` on chip: link by link from the proximal end, the
        correction of theta from the stored factors and (dlx, dly) (the forward sweep,
        ``sweeps.forward_link``), theta updated in place, its trig cache turned and the next
        iteration's sums accumulated.  Returns (max |d theta|, max |theta|, sum of the corrections,
        sums)."""
        khl = L(one / h)
        c0l = L(c0)
        dvx = L(0.0)
        dvy = L(0.0)
        ep = L(0.0)
        dmax = S(0.0)
        tmax = S(tiny)
        dsum = S(0.0)           # NaN-propagating (wp.max drops a NaN operand)
        acc = V4(u1x, zero, zero, zero)
        # link k's global numbers, loaded two links ahead (during link k-2)
        tn1, bn1, qn1, chn1 = update_loads(th, bv, cq, csv, 0, r)
        tn2, bn2, qn2, chn2 = update_loads(th, bv, cq, csv, 1, r)   # link k+1's
        k0 = int(0)                            # UNROLL links per iteration (a dynamic loop)
        while k0 < n:
            for u in range(UNROLL):
                k = k0 + u
                idd = fget(O.IDD, k)
                s2 = L(0.0)
                if k > 0:
                    s2 = khl * idd
                told = tn1
                bk = bn1
                xl = fget(O.XV, k)
                qk = qn1                               # link k's cached sin, cos of told / 2
                chk = chn1
                cl = L(one - two * qk * qk)                         # link k's tangent at told
                svl = L(two * qk * chk)
                wl = L(c0 * told + bk)
                wxk, wyk = link_weights(cl, svl, wl, c0l, onel)       # eliminate's wx, wy
                q0 = fget(O.Q0, k)
                q1 = fget(O.Q1, k)
                # unconditional (clamped: the ones past link n-1 are not used; one name at a time:
                # the tuple form a, b = c, d inside this loop gave wrong iterates with one link per
                # trip, Warp 1.19.0, CPU device)
                tn1 = tn2
                bn1 = bn2
                qn1 = qn2
                chn1 = chn2
                tn2, bn2, qn2, chn2 = update_loads(th, bv, cq, csv, wp.min(k + 2, n - 1), r)
                el, dvx, dvy = forward_link(dvx, dvy, ep, xl, fget(O.S0, k), fget(O.S1, k), s2, q0, q1, dlx, dly,
                                            wxk, wyk)
                ep = el
                e = S(el)
                tn = told + e
                th[k, r] = tn
                qt, cht = half_angle(tn, qk, chk, e)
                acc = fwd_link(tn, qt, cht, bk, c0, acc, cq, csv, k, r)
                dmax = wp.max(dmax, wp.abs(e))
                tmax = wp.max(tmax, wp.abs(tn))
                dsum = dsum + e
            k0 = k0 + UNROLL
        return dmax, tmax, dsum, acc

    @wp.func(module=MOD)
    def newton_onchip(c0: S, cc: S, lx: S, ly: S, gam: S, u1x: S, tgx: S, tgy: S, th: wp.array2d(dtype=S),
                      bv: wp.array2d(dtype=S), r: int, sums: V4, cq: wp.array2d(dtype=S), csv: wp.array2d(dtype=S)):
        """One Newton iteration (``newton_sweep``) on chip: the backward pass, the 2x2 complement for
        the end force (in registers), the update pass.  Returns (max |d theta|, max |theta|, sum of
        the corrections, lam + d lam, ok, sums at the new theta)."""
        st, gx, gy = backward_pass(c0, cc, lx, ly, gam, th, bv, r, sums, cq, csv)
        ok = st.ok == 1 and st.c00 * st.c11 - st.c01 * st.c10 != zl
        bx = L(h * sums[2] - tgx) - gx               # the end-constraint residual in the state precision
        by = L(-(h * sums[3] - tgy)) - gy
        dlx, dly = end_solve(st.c00, st.c01, st.c10, st.c11, bx, by)
        dmax, tmax, dsum, acc = update_pass(c0, u1x, dlx, dly, th, bv, r, cq, csv)
        dlxs = S(dlx)
        dlys = S(dly)
        return dmax, tmax, dsum + dlxs + dlys, V2(lx + dlxs, ly + dlys), ok, acc

    return SimpleNamespace(newton_onchip=newton_onchip, fwd_link=fwd_link, SINCOS=SINCOS, UNROLL=UNROLL)


def _predictor(ctx, fwd_link, SINCOS, UNROLL):
    """The step's predictor on chip: every link's predicted theta (into its history slot), b and
    trig cache, and the sums at the prediction (``predict``)."""
    S, V2, V4, n, h, half, third, zero, one, two = ctx.consts()
    MOD = ctx.module
    H = HISTORY
    VH = wp.types.vector(length=H, dtype=S)

    @wp.func(module=MOD)
    def history_of(hist: wp.array3d(dtype=S), s: int, k: int, i: int, r: int):
        """Link i's theta at the k steps up to step s (ring slots s, s-1, ...), zero beyond k."""
        hv = VH()
        for j in range(wp.static(H)):
            if j < k:
                hv[j] = hist[(s - j) % H, i, r]
        return hv

    @wp.func(module=MOD)
    def predict_link(hv: VH, cp: VH, cd: VH, T: S):
        """Link i's predicted theta and BDF history part b from its history hv (zero beyond the
        order, as the weights cp, cd)."""
        p = S(0.0)
        q = S(0.0)
        for j in range(wp.static(H)):
            p = p + cp[j] * hv[j]
            q = q + cd[j] * hv[j]
        return p, q / T

    @wp.func(module=MOD)
    def predict_store(thv: wp.array2d(dtype=S), bv: wp.array2d(dtype=S), cq: wp.array2d(dtype=S),
                      csv: wp.array2d(dtype=S), i: int, r: int, p: S, bi: S, c0: S, sums: V4):
        """Link i's predicted theta p and b stored, its half-angle sine and cosine into the trig cache
        and its terms into sums (``fwd_link``)."""
        thv[i, r] = p
        bv[i, r] = bi
        sc = wp.static(SINCOS)(half * p)
        return fwd_link(p, sc[0], sc[1], bi, c0, sums, cq, csv, i, r)

    @wp.func(module=MOD)
    def predict(hist: wp.array3d(dtype=S), thv: wp.array2d(dtype=S), bv: wp.array2d(dtype=S),
                cq: wp.array2d(dtype=S), csv: wp.array2d(dtype=S), s: int, k: int, r: int, cp: VH, cd: VH, T: S,
                c0: S, sums: V4):
        """The step's predicted theta (into its history slot thv), b and trig cache of every link,
        and the sums at the prediction; each link's history loaded ahead of its use."""
        acc = sums
        if wp.static(UNROLL == 2):            # two links per trip, each one's history loaded two links ahead
            ha = history_of(hist, s, k, 0, r)
            hb = history_of(hist, s, k, 1, r)
            i0 = int(0)
            while i0 < n:
                pa, ba = predict_link(ha, cp, cd, T)
                ha = history_of(hist, s, k, wp.min(i0 + 2, n - 2), r)   # clamped: unconditional
                pb, bb = predict_link(hb, cp, cd, T)
                hb = history_of(hist, s, k, wp.min(i0 + 3, n - 1), r)
                acc = predict_store(thv, bv, cq, csv, i0, r, pa, ba, c0, acc)
                acc = predict_store(thv, bv, cq, csv, i0 + 1, r, pb, bb, c0, acc)
                i0 = i0 + 2
        else:
            hn = history_of(hist, s, k, 0, r)   # link i's history, loaded during link i-1
            for i in range(n):
                p, bi = predict_link(hn, cp, cd, T)
                hn = history_of(hist, s, k, wp.min(i + 1, n - 1), r)     # clamped: unconditional
                acc = predict_store(thv, bv, cq, csv, i, r, p, bi, c0, acc)
        return acc

    return SimpleNamespace(predict=predict, VH=VH)


def make_onchip(ctx, chain, drive, torques, *, block: int, solve=None):
    """The on-chip ``advance`` kernel of a variant: ``block`` runs per CUDA block, the layout above.
    ``solve``: None, or (ctx, chain, torques) of float32 for a float64 state: the Newton step's
    linear algebra (elimination, both sweeps, the 2x2 complement) in float32, the residual (drag,
    torques, end constraint) and the update of theta in float64, so that the converged iterate is
    the float64 one to the Newton tolerance (mixed-precision iterative refinement)."""
    S, V2, V4, n, h, half, third, zero, one, two = ctx.consts()
    MOD, tiny, precision = ctx.module, ctx.tiny, ctx.precision
    H = HISTORY
    VH = wp.types.vector(length=H, dtype=S)
    OK, NEWTON, NONFINITE, SINGULAR = STATUS_OK, STATUS_NEWTON, STATUS_NONFINITE, STATUS_SINGULAR
    UNIQUE = {"enable_backward": False}
    pk = packs(precision)
    Grid, Runs, State, Scratch, Effects, Newton = pk.Grid, pk.Runs, pk.State, pk.Scratch, pk.Effects, pk.Newton
    targets = drive.targets
    B = block
    WORDS = (ONCHIP_FACTORS * n * B * 4 + 7) // 8
    assert ONCHIP_FACTORS * n <= _CPU_WORDS
    it = _iteration(ctx, chain, torques, block, solve)
    newton_onchip = it.newton_onchip
    predict = _predictor(ctx, it.fwd_link, it.SINCOS, it.UNROLL).predict

    @wp.func(module=MOD)
    def keep_theta(thv: wp.array2d(dtype=S), th: wp.array2d(dtype=S), r: int):
        """Theta from its history slot thv into the state array th."""
        for i in range(n):
            th[i, r] = thv[i, r]

    @wp.func(module=MOD)
    def give_up(code: int, itmax: int, status: wp.array(dtype=int), iters: wp.array(dtype=int),
                thv: wp.array2d(dtype=S), th: wp.array2d(dtype=S), r: int):
        """Run r stops with status code: its Newton maximum and its theta (the failing iterate) stored."""
        status[r] = code
        iters[r] = itmax
        keep_theta(thv, th, r)

    @wp.kernel(module="unique", module_options={**UNIQUE, "block_dim": B})
    def advance_onchip(step_begin: int, step_end: int, grid: Grid, runs: Runs, state: State, scr: Scratch, eff: Effects,
                       nwt: Newton):
        """``advance`` (fused chain, the paper's physics) with a run's elimination factors on chip
        for all the steps of the launch; same arguments as ``newton.advance``.  Theta is iterated in
        its history slot (the converged step needs no copy; state.th gets the last state at the
        launch's end or where a run stops), the history ring and lam stay global.  Launch with
        block_dim = k.block."""
        tau = grid.tau
        dsp = grid.dsp
        spd = grid.spd
        cder = grid.cder
        cpred = grid.cpred
        order = grid.order
        bu = runs.bu
        a = runs.a
        cc = runs.cc
        gam = runs.gam
        tfin = runs.tfin
        th = state.th
        hist = state.hist
        lam = state.lam
        g0 = state.g0
        status = state.status
        iters = state.iters
        bvec = scr.bvec
        cs = scr.cs
        sn = scr.sn
        max_newton = nwt.max_newton
        newton_rtol = nwt.rtol
        reserve = wp.tile_empty(shape=(WORDS,), dtype=wp.float64, storage="shared")   # noqa: F841 (reserves the scratch)
        r = wp.tid()
        if status[r] != OK:
            return
        T = tfin[r]
        b = bu[r]
        gm = gam[r]
        ccr = cc[r]
        u1x = (one - a[r]) * b
        rold = one                 # newton_test "carried" (newton.newton_tally_carried)
        dold = zero
        gx0 = g0[0, r]             # per-run numbers kept in registers over the steps
        ty = g0[1, r]
        itmax = iters[r]
        for s in range(step_begin, step_end):
            k = order[s]
            c0 = cder[s, 0] / T
            tx, u1s = targets(gx0, b, T, u1x, s, tau, dsp, spd)
            cp = VH()                          # the step's predictor and derivative weights
            cd = VH()
            for j in range(wp.static(H)):
                if j < k:
                    cp[j] = cpred[s, j]
                    cd[j] = cder[s, j + 1]
            thv = hist[(s + 1) % H]            # the iterate lives in its history slot
            sums = predict(hist, thv, bvec, cs, sn, s, k, r, cp, cd, T, c0, V4(u1s, zero, zero, zero))
            lx = S(0.0)
            ly = S(0.0)
            for j in range(wp.static(H)):      # unrolled: the loads issued together
                if j < k:
                    slot = (s - j) % H
                    lx = lx + cp[j] * lam[slot, 0, r]
                    ly = ly + cp[j] * lam[slot, 1, r]
            converged, it, dprev, rate = newton_start(one)
            while it < max_newton and not converged:
                dmax, tmax, dsum, lam2, ok, sums = newton_onchip(c0, ccr, lx, ly, gm, u1s, tx, ty, thv, bvec, r,
                                                                 sums, cs, sn)
                lx = lam2[0]
                ly = lam2[1]
                if not ok:
                    give_up(SINGULAR, itmax, status, iters, thv, th, r)
                    return
                it, rate, dprev, converged, rold, dold = newton_tally_carried(
                    it, dmax, dprev, rate, tmax, newton_rtol, S(tiny), nwt.rate_test, rold, dold, one)
                if not wp.isfinite(dsum) or not wp.isfinite(lx) or not wp.isfinite(ly):
                    give_up(NONFINITE, itmax, status, iters, thv, th, r)
                    return
            itmax = wp.max(itmax, it)
            if not converged:
                give_up(NEWTON, itmax, status, iters, thv, th, r)
                return
            slot = (s + 1) % H
            lam[slot, 0, r] = lx
            lam[slot, 1, r] = ly
        iters[r] = itmax
        keep_theta(hist[step_end % H], th, r)

    return SimpleNamespace(advance=advance_onchip, newton_onchip=newton_onchip)
