"""Warp kernels for a batch of 3D N-link filaments (docs/model3d.md): one thread per filament.

State per link: the unit quaternion p_i = (w, x, y, z) of P_i, the rotation of link i from the
straight state along e_x (t_i = P_i e_x, d1_i = P_i e_y, d2_i = P_i e_z), world frame.  One implicit
step (BDF of the shared grid) is solved by Newton in the local chart about the orientations at the
step's start, R_i = exp(xi_i) R_i^(s), with omega_i = J_l(xi_i) (c0 xi_i + b_i); unknowns: the
orientations (corrections dphi_i, 3 per link, applied as p_i <- exp(dphi_i) p_i), the distal force
f_N (3) and, with held twist, the reaction twisting moments mu_0, mu_N.  Residuals: the torque
balances (T_k) of the sub-filaments k..N about x_k and the end-to-end position written without
cancellation (shortening h sum 2 (p_y^2 + p_z^2)); held twist adds omega.t = 0 at both end links.

The variant is composed like the 2D one: rotations (``rotations``), the terms (``terms3d``: drag,
elastic moments and clamp, ends), one linear solver (``solvers.chain3d``: O(N) 3x3-block
elimination, full Newton, factors in float64 or float32; or the dense reference, ``matrix`` by
tangent passes and LU with partial pivoting, simplified Newton), the Newton step and the kernels
(``newton3d``).  Launch arguments are the structs of ``params3d``; scratch is indexed [component,
run] as in 2D (the host picks the memory order: run fastest on CUDA).
"""
import functools
import math
from types import SimpleNamespace

import warp as wp

from .builder import variant_module as builder_variant_module
from .params import HISTORY, fill  # noqa: F401  (the 3D engine's names)
from .newton3d import STATUS_FOLDED, make_kernels  # noqa: F401  (STATUS_FOLDED: the engine's name)
from .params3d import packs3d
from .rotations import make_rotations
from .solvers.chain3d import make_chain3d
from .solvers.dense_lu import make_lu
from .terms3d.drag import make_drag
from .terms3d.elastic import make_elastic
from .terms3d.ends import make_ends

wp.set_module_options({"enable_backward": False})

TWIST_BCS = ("free", "held")
SOLVERS = ("chain", "dense")      # O(N) 3x3-block elimination along the chain; dense LU (the reference)
REFINE32 = 2          # refinement passes of the rate solve with float32 factors (each gains ~7 digits)


def unknowns(n: int, held: bool) -> int:
    """Size of the Newton system: 3 N orientation corrections, f_N (3) and (mu_0, mu_N) if held."""
    return 3 * n + 3 + (2 if held else 0)


def variant_module(**variant):
    """The Warp module of one 3D variant (``builder.variant_module`` in this family), with no unrolling
    of the fixed loops over links and components (Warp's default unrolls loops up to 16: the CPU
    compile of one variant at N = 10 took 40 s that way)."""
    return builder_variant_module(family=__name__, options={"max_unroll": 1}, **variant)


def context(n: int, precision: str, module, *, clamp: bool, held: bool, moment: bool, solver: str, forces: bool,
            reuse: bool) -> SimpleNamespace:
    """The compile-time constants of a variant: types, h = 1/n, numbers made in Python in the state's
    type (a literal expression inside a kernel function is taken as float32 by Warp's code generator:
    measured, 2 pi written in a func put a 4.6e-7 torque error on a joint continued past pi), switches."""
    S = wp.float64 if precision == "float64" else wp.float32
    V3, V4, M33 = (wp.vec3d, wp.vec4d, wp.mat33d) if precision == "float64" else (wp.vec3f, wp.vec4f, wp.mat33f)
    return SimpleNamespace(
        S=S, V3=V3, V4=V4, M33=M33, MOD=module, n=n, M=unknowns(n, held), NF=3 * n, h=S(1.0 / n),
        zero=S(0.0), half=S(0.5), one=S(1.0), two=S(2.0), third=S(1.0 / 3.0), sixth=S(1.0 / 6.0),
        twelfth=S(1.0 / 12.0), half_pi=S(0.5 * math.pi), two_pi=S(2.0 * math.pi), fold_pi=S(1.8 * math.pi),
        tiny=S(1e-300) if precision == "float64" else S(1e-30), clamp=clamp, held=held, moment=moment,
        precision=precision, solver=solver, forces=forces, reuse=reuse)


def make_residual(c, rot, drag, elastic, ends) -> SimpleNamespace:
    """The Newton residual (chart) or the rate system's residual at the omega given, in three parts
    that the fused chain solve (``solvers.chain3d``) also composes: ``forward_pass`` (tangents,
    angular and node velocities, the end-position sums), ``link_row`` (one torque row T_k, from the
    tip down) and ``end_rows``; and ``residual``, the three in order with every intermediate stored."""
    S, V3, V4, n, h, NF = c.S, c.V3, c.V4, c.n, c.h, c.NF
    zero, two, MOD, CLAMP, HELD = c.zero, c.two, c.MOD, c.clamp, c.held
    qlog, qmul, qconj, tangent, jl_apply = rot.qlog, rot.qmul, rot.qconj, rot.tangent, rot.jl_apply
    load, joint_moment, clamp_torque = drag.load, elastic.joint_moment, elastic.clamp_torque
    distal_couple, proximal_couple = ends.distal_couple, ends.proximal_couple
    sc_t = packs3d(c.precision).Scratch3

    @wp.func(module=MOD)
    def forward_pass(chart: bool, c0: S, u1: S, pq: wp.array2d(dtype=V4), hist: wp.array3d(dtype=V4), slot: int,
                     sc: sc_t, r: int):
        """sc.tg <- tangents, sc.om <- omega from the BDF chart (chart; else as given), sc.vel <- node
        velocities (N+1); returns (the distal node's velocity, the sums (shortening / h, t_y, t_z))."""
        gx = zero
        gy = zero
        gz = zero
        v = V3(u1, zero, zero)
        for i in range(n):
            q = pq[i, r]
            t = tangent(q)
            sc.tg[i, r] = t
            if chart:
                xi = qlog(qmul(q, qconj(hist[slot, i, r])))
                sc.om[i, r] = jl_apply(xi, c0 * xi + sc.bv[i, r])
            sc.vel[i, r] = v
            v = v + h * wp.cross(sc.om[i, r], t)
            gx = gx + two * (q[2] * q[2] + q[3] * q[3])
            gy = gy + t[1]
            gz = gz + t[2]
        sc.vel[n, r] = v
        return v, V3(gx, gy, gz)

    @wp.func(module=MOD)
    def link_row(k: int, t: V3, w: V3, vk: V3, sf: V3, st: V3, mu0: S, cc: S, em: S, gm: S, zeta: S, tr: S,
                 pq: wp.array2d(dtype=V4), psp: wp.array2d(dtype=V3), r: int):
        """Torque row k from the tip down: sf = f_N + sum_{i>k} F_i and st the torque of links k+1..N
        about x_{k+1} (start: f_N and the distal couple); returns (T_k, sf + F_k, the torque about
        x_k, phw_k = P_{k-1} psi_k (k >= 1; else zero))."""
        f, tq = load(t, w, vk, gm, zeta)
        st = st + tq + h * wp.cross(t, sf)
        row = st
        phw = V3(zero, zero, zero)
        if k >= 1:
            m, phw = joint_moment(pq[k - 1, r], pq[k, r], psp[k, r], tr)
            row = row - m
        else:
            if wp.static(CLAMP):
                row = row + clamp_torque(pq[0, r], cc)
            row = row + proximal_couple(em, mu0, t)
        return row, sf + f, st, phw

    @wp.func(module=MOD)
    def end_rows(chart: bool, u1: S, tgt: V3, v: V3, g: V3, sc: sc_t, r: int):
        """sc.res[3N:] <- the end rows (chart: end position; else end velocity) [, the held rows]."""
        if chart:
            sc.res[NF, r] = h * g[0] - tgt[0]
            sc.res[NF + 1, r] = h * g[1] - tgt[1]
            sc.res[NF + 2, r] = h * g[2] - tgt[2]
        else:
            sc.res[NF, r] = -(v[0] - u1) - tgt[0]          # shortening rate - 2 Bu (tgt[0] = 2 Bu)
            sc.res[NF + 1, r] = v[1]
            sc.res[NF + 2, r] = v[2]
        if wp.static(HELD):
            sc.res[NF + 3, r] = wp.dot(sc.om[0, r], sc.tg[0, r])
            sc.res[NF + 4, r] = wp.dot(sc.om[n - 1, r], sc.tg[n - 1, r])

    @wp.func(module=MOD)
    def residual(chart: bool, c0: S, u1: S, lam: V3, mu0: S, mun: S, cc: S, em: S, gm: S, zeta: S, tr: S,
                 tgt: V3, pq: wp.array2d(dtype=V4), hist: wp.array3d(dtype=V4), slot: int, sc: sc_t, r: int):
        """sc.res <- residuals (T_k) (3N), end rows (3) [, held rows (2)].  chart: omega from the BDF
        chart (Newton) and the end-position rows; else omega as given in sc.om (rate system) and the
        end rows as velocity residuals (shortening rate - tgt[0], end velocity y, z).  Also leaves
        tangents, node velocities, the suffix force sums sfn[k] = sum_{i>k} F_i + f_N, levers
        lev[k] = x_{N+1} - x_k, and the joints' world rotations phw[k] = P_{k-1} psi_k.  Returns
        sum_i F_i (the drag on the filament)."""
        v, g = forward_pass(chart, c0, u1, pq, hist, slot, sc, r)
        sf = lam
        st = distal_couple(em, mun, sc.tg[n - 1, r])
        lv = V3(zero, zero, zero)
        for jj in range(n):
            k = n - 1 - jj
            t = sc.tg[k, r]
            sc.sfn[k, r] = sf
            row, sf, st, phw = link_row(k, t, sc.om[k, r], sc.vel[k, r], sf, st, mu0, cc, em, gm, zeta, tr, pq,
                                        sc.psp, r)
            lv = lv + h * t
            sc.lev[k, r] = lv
            if k >= 1:
                sc.phw[k, r] = phw
            for cmp in range(3):
                sc.res[3 * k + cmp, r] = row[cmp]
        end_rows(chart, u1, tgt, v, g, sc, r)
        return sf - lam

    return SimpleNamespace(residual=residual, forward_pass=forward_pass, link_row=link_row, end_rows=end_rows)


def make_matrix(c, rot):
    """``matrix``: the dense linearisation of ``residual`` column by column (the reference), written
    from the residual's formulas independently of the terms' blocks."""
    S, V3, V4, n, h, NF, M = c.S, c.V3, c.V4, c.n, c.h, c.NF, c.M
    zero, half, one, third, MOD, CLAMP, HELD = c.zero, c.half, c.one, c.third, c.MOD, c.clamp, c.held
    qlog, qrot, qconj, jlinv_apply, jrinv_apply = rot.qlog, rot.qrot, rot.qconj, rot.jlinv_apply, rot.jrinv_apply
    jinv_coef, jinv_dcoef = rot.jinv_coef, rot.jinv_dcoef
    sc_t = packs3d(c.precision).Scratch3

    @wp.func(module=MOD)
    def dmoment(psi: V3, d: V3, tr: S):
        """Body-axes change of J_r^{-1}(psi) K psi (h times the joint moment) along d psi = d, K =
        diag(tr, 1, 1): J_r^{-1} K d + d x v / 2 + c (d x (psi x v) + psi x (d x v)) + (c'/|psi|)
        (psi . d) psi x (psi x v), v = K psi."""
        v = V3(tr * psi[0], psi[1], psi[2])
        pv = wp.cross(psi, v)
        th = wp.length(psi)
        return jrinv_apply(psi, V3(tr * d[0], d[1], d[2])) + half * wp.cross(d, v) \
            + jinv_coef(th) * (wp.cross(d, pv) + wp.cross(psi, wp.cross(d, v))) \
            + jinv_dcoef(th) * wp.dot(psi, d) * wp.cross(psi, pv)

    @wp.func(module=MOD)
    def unit(cmp: int):
        e = V3(zero, zero, zero)
        e[cmp] = one
        return e

    @wp.func(module=MOD)
    def matrix(chart: bool, c0: S, mu0: S, mun: S, cc: S, gm: S, zeta: S, tr: S, pq: wp.array2d(dtype=V4),
               sc: sc_t, r: int):
        """sc.jac <- the linearisation of ``residual`` (after a call at the same state).  chart: Newton
        matrix in (dphi, df_N, dmu), d omega = c0 dphi - omega x dphi / 2, geometry varied; else the
        rate system's matrix in (omega, f_N, mu) at frozen geometry."""
        jac = sc.jac
        for i in range(M):
            for j in range(M):
                jac[i, j, r] = zero
        for l in range(n):
            tl = sc.tg[l, r]
            wl = sc.om[l, r]
            for cmp in range(3):
                col = 3 * l + cmp
                e = unit(cmp)
                et = wp.cross(e, tl)
                dtl = V3(zero, zero, zero)
                dwl = e
                if chart:
                    dtl = et
                    dwl = c0 * e - half * wp.cross(wl, e)
                dv = h * (wp.cross(dwl, tl) + wp.cross(wl, dtl))      # d v_i for every i > l
                dsf = V3(zero, zero, zero)
                dst = V3(zero, zero, zero)
                if wp.static(HELD):
                    if chart and l == n - 1:
                        dst = mun * dtl
                for jj in range(n - l):
                    k = n - 1 - jj
                    t = sc.tg[k, r]
                    df = V3(zero, zero, zero)
                    dtq = V3(zero, zero, zero)
                    dtk = V3(zero, zero, zero)
                    if k > l:
                        dvt = wp.dot(dv, t)
                        df = -h * (dv + (gm - one) * dvt * t)
                        dtq = -half * h * h * wp.cross(t, dv)
                    else:
                        vk = sc.vel[k, r]
                        vt = wp.dot(vk, t)
                        wt = wp.dot(wl, t)
                        dwt = wp.dot(dwl, t) + wp.dot(wl, dtl)
                        dtk = dtl
                        df = -h * (gm - one) * (wp.dot(vk, dtl) * t + vt * dtl) \
                            - half * h * h * (wp.cross(dwl, t) + wp.cross(wl, dtl))
                        dtq = -half * h * h * wp.cross(dtl, vk) \
                            - third * h * h * h * (dwl - dwt * t - wt * dtl) - zeta * h * (dwt * t + wt * dtl)
                    dst = dst + dtq + h * (wp.cross(dtk, sc.sfn[k, r]) + wp.cross(t, dsf))
                    dsf = dsf + df
                    for a in range(3):
                        jac[3 * k + a, col, r] = dst[a]
                for k0 in range(l):            # rows above link l: only the levers move (through dsf)
                    k = l - 1 - k0
                    dst = dst + h * wp.cross(sc.tg[k, r], dsf)
                    for a in range(3):
                        jac[3 * k + a, col, r] = dst[a]
                if wp.static(HELD):
                    if chart and l == 0:
                        for a in range(3):
                            jac[a, col, r] = jac[a, col, r] + mu0 * dtl[a]
                # end rows: d(shortening) = -h (e x t)_x, d(h t_y), d(h t_z)
                jac[NF, col, r] = -h * et[0]
                jac[NF + 1, col, r] = h * et[1]
                jac[NF + 2, col, r] = h * et[2]
                if wp.static(HELD):
                    if l == 0:
                        jac[NF + 3, col, r] = wp.dot(dwl, tl) + wp.dot(wl, dtl)
                    if l == n - 1:
                        jac[NF + 4, col, r] = wp.dot(dwl, tl) + wp.dot(wl, dtl)
        for cmp in range(3):
            e = unit(cmp)
            for k in range(n):
                d = wp.cross(sc.lev[k, r], e)
                for a in range(3):
                    jac[3 * k + a, NF + cmp, r] = d[a]
        if wp.static(HELD):
            for k in range(n):
                for a in range(3):
                    jac[3 * k + a, NF + 4, r] = sc.tg[n - 1, r][a]
            for a in range(3):
                jac[a, NF + 3, r] = sc.tg[0, r][a]
        if chart:
            # joint moments m_k = (1/h) P_{k-1} J_r^{-1}(psi) K psi: a rotation e of link k moves psi
            # by J_l^{-1}(psi) P_{k-1}^T e; one of link k-1 moves it by minus that and turns the frame
            for k in range(1, n):
                qa = pq[k - 1, r]
                psi = qrot(qconj(qa), sc.phw[k, r])
                g = qrot(qa, jrinv_apply(psi, V3(tr * psi[0], psi[1], psi[2])))
                for cmp in range(3):
                    e = unit(cmp)
                    a1 = qrot(qa, dmoment(psi, jlinv_apply(psi, qrot(qconj(qa), e)), tr)) / h
                    a0 = a1 + wp.cross(g, e) / h
                    for a in range(3):
                        jac[3 * k + a, 3 * k + cmp, r] = jac[3 * k + a, 3 * k + cmp, r] - a1[a]
                        jac[3 * k + a, 3 * (k - 1) + cmp, r] = jac[3 * k + a, 3 * (k - 1) + cmp, r] + a0[a]
            if wp.static(CLAMP):
                p1 = qlog(pq[0, r])
                for cmp in range(3):
                    d = cc * jlinv_apply(p1, unit(cmp))
                    for a in range(3):
                        jac[a, cmp, r] = jac[a, cmp, r] - d[a]

    return matrix


@functools.lru_cache(maxsize=None)
def build(n: int, precision: str = "float64", clamp: bool = False, held: bool = False, moment: bool = False,
          forces: bool = True, reuse_jacobian: bool = True, probe: bool = False, solver: str = "chain",
          solve32: bool = False):
    """Kernels ``init``, ``advance``, ``record`` for N = n links (arguments: the structs of
    ``params3d.packs3d(precision, k.factor)``).  Compile-time switches: ``clamp`` (torque -C log P_1
    on link 1), ``held`` (twist held at both ends: two constraint rows and two reaction moments),
    ``moment`` (dead end moments +-M e_x; free twist only), ``forces`` (record kernel solves the rate
    system for the end forces; else NaN), ``reuse_jacobian`` (dense: simplified Newton, the step's
    first factors kept while corrections shrink by newton_keep), ``solve32`` (chain, float64 state:
    also ``advance32``, the Newton elimination and its factors in float32 under the float64 residual;
    the rate solve and ``advance`` stay in float64), ``probe`` (tests: the residual, matrix and term
    kernels)."""
    if precision not in ("float64", "float32"):
        raise ValueError(f"precision must be float64 or float32, got {precision!r}")
    if held and moment:
        raise ValueError("an imposed end moment needs free twist (twist_bc = 'free')")
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    if solve32 and (solver != "chain" or precision != "float64"):
        raise ValueError("solve32 needs the chain solver and a float64 state")
    mod = variant_module(n=n, precision=precision, clamp=clamp, held=held, moment=moment, forces=forces,
                         reuse_jacobian=reuse_jacobian, probe=probe, solver=solver, solve32=solve32)
    c = context(n, precision, mod, clamp=clamp, held=held, moment=moment, solver=solver, forces=forces,
                reuse=reuse_jacobian)
    pk = packs3d(precision)
    rot = make_rotations(c)
    drag = make_drag(c, rot)
    elastic = make_elastic(c, rot)
    ends = make_ends(c, drag)
    rows = make_residual(c, rot, drag, elastic, ends)
    terms = SimpleNamespace(rot=rot, drag=drag, elastic=elastic, ends=ends, rows=rows, residual=rows.residual)
    terms.chain = make_chain3d(c, drag, elastic, ends, rows, c.S, "s").solve if solver == "chain" else None
    terms.chain32 = make_chain3d(c, drag, elastic, ends, rows, wp.float32, "f32").solve if solve32 else None
    terms.matrix = make_matrix(c, rot) if solver == "dense" or probe else None
    terms.lu = make_lu(c.S, c.M, mod, c.zero, c.one) if solver == "dense" else None
    k = make_kernels(c, pk, terms, probe)
    k.scalar, k.vec3, k.vec4, k.mat33, k.unknowns, k.n, k.solver = c.S, c.V3, c.V4, c.M33, c.M, n, solver
    k.held, k.moment, k.clamp, k.forces, k.solve32, k.packs = held, moment, clamp, forces, solve32, pk
    k.modules = list(dict.fromkeys(kk.module for kk in (k.init, k.advance, k.record, k.advance32) if kk is not None))
    return k
