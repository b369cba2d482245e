"""Warp kernels for a batch of 3D N-link filaments (docs/model3d.md): one thread per filament.

State per link: the unit quaternion p_i = (w, x, y, z) of P_i, the rotation of link i from the
straight state along e_x (t_i = P_i e_x, d1_i = P_i e_y, d2_i = P_i e_z), world frame.  One implicit
step (BDF of the shared grid) is solved by Newton in the local chart about the orientations at the
step's start, R_i = exp(xi_i) R_i^(s), with omega_i = J_l(xi_i) (c0 xi_i + b_i); unknowns: the
orientations (corrections dphi_i, 3 per link, applied as p_i <- exp(dphi_i) p_i), the distal force
f_N (3) and, with held twist, the reaction twisting moments mu_0, mu_N.  Residuals: the torque
balances (T_k) of the sub-filaments k..N about x_k and the end-to-end position written without
cancellation (shortening h sum 2 (p_y^2 + p_z^2)); held twist adds omega.t = 0 at both end links.

Linear solves: ``solver="chain"`` (default) eliminates the Newton system link by link with 3x3
blocks in O(N) (``chain_solve``, full Newton); ``"dense"`` assembles the matrix by tangent passes
(O(N^2), ``matrix``) and factors it by LU with partial pivoting (O(N^3), simplified Newton), the
reference.  The same routines with c0 = 1 and the geometry frozen give the instantaneous rate system
(init and record kernels: forces at a state).  Scratch is indexed [component, run] as in
the 2D kernels (the host picks the memory order: run fastest on CUDA).  No host I/O here;
nothing CPU-only (the kernels compile for CUDA as well).
"""
import functools
import math

import warp as wp

from .builder import variant_module as builder_variant_module

from .newton import STATUS_NEWTON, STATUS_NONFINITE, STATUS_OK, STATUS_SINGULAR, newton_tally
from .params import HISTORY
from .solvers.dense_lu import make_lu

wp.set_module_options({"enable_backward": False})

TWIST_BCS = ("free", "held")
SOLVERS = ("chain", "dense")      # O(N) 3x3-block elimination along the chain; dense LU (the reference)
STATUS_FOLDED = 5     # Newton failed with a joint rotation folded past 1.8 pi (links wound back on themselves)


def unknowns(n: int, held: bool) -> int:
    """Size of the Newton system: 3 N orientation corrections, f_N (3) and (mu_0, mu_N) if held."""
    return 3 * n + 3 + (2 if held else 0)


def variant_module(**variant):
    """The Warp module of one 3D variant (``builder.variant_module`` in this family), with no unrolling
    of the fixed loops over links and components (Warp's default unrolls loops up to 16: the CPU
    compile of one variant at N = 10 took 40 s that way)."""
    return builder_variant_module(family=__name__, options={"max_unroll": 1}, **variant)


@functools.lru_cache(maxsize=None)
def build(n: int, precision: str = "float64", clamp: bool = False, held: bool = False, moment: bool = False,
          forces: bool = True, reuse_jacobian: bool = True, probe: bool = False, solver: str = "chain"):
    """Kernels ``init``, ``advance``, ``record`` for N = n links.  Compile-time switches: ``clamp``
    (torque -C log P_1 on link 1), ``held`` (twist held at both ends: two constraint rows and two
    reaction moments), ``moment`` (dead end moments +-M e_x; free twist only), ``forces`` (record kernel
    solves the rate system for the end forces; else NaN), ``reuse_jacobian`` (simplified Newton: the
    step's first factors are kept while corrections shrink by newton_keep)."""
    if precision not in ("float64", "float32"):
        raise ValueError(f"precision must be float64 or float32, got {precision!r}")
    if held and moment:
        raise ValueError("an imposed end moment needs free twist (twist_bc = 'free')")
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    MOD = variant_module(n=n, precision=precision, clamp=clamp, held=held, moment=moment, forces=forces,
                         reuse_jacobian=reuse_jacobian, probe=probe, solver=solver)
    CHAIN = solver == "chain"
    S = wp.float64 if precision == "float64" else wp.float32
    V3 = wp.vec3d if precision == "float64" else wp.vec3f
    V4 = wp.vec4d if precision == "float64" else wp.vec4f
    M33 = wp.mat33d if precision == "float64" else wp.mat33f
    P = 5 if held else 3                     # boundary unknowns z = (f_N[, mu_0, mu_N]) of the chain solve
    MP = wp.types.matrix(shape=(5, 5), dtype=S)
    VP = wp.types.vector(length=5, dtype=S)
    M = unknowns(n, held)
    NF = 3 * n                      # index of f_N in the unknowns; rows 3n.. are the end constraints
    h = S(1.0 / n)
    zero = S(0.0)
    half = S(0.5)
    one = S(1.0)
    two = S(2.0)
    third = S(1.0 / 3.0)
    tiny = S(1e-300) if precision == "float64" else S(1e-30)
    # constants that are not exact in float32 are made here, in Python: a literal expression inside a
    # kernel function is taken as float32 by Warp's code generator (measured: 2 pi written in a func
    # put a 4.6e-7 torque error on a joint continued past pi)
    sixth = S(1.0 / 6.0)
    twelfth = S(1.0 / 12.0)
    half_pi = S(0.5 * math.pi)
    two_pi = S(2.0 * math.pi)
    fold_pi = S(1.8 * math.pi)
    CLAMP, HELD, MOMENT, FORCES, REUSE = clamp, held, moment, forces, reuse_jacobian
    H = HISTORY
    OK, NEWTON, NONFINITE, SINGULAR = STATUS_OK, STATUS_NEWTON, STATUS_NONFINITE, STATUS_SINGULAR
    FOLDED = STATUS_FOLDED

    # ------------------------------------------------------------------ rotations
    @wp.func(module=MOD)
    def qmul(a: V4, b: V4):
        return V4(a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
                  a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
                  a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
                  a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0])

    @wp.func(module=MOD)
    def qconj(a: V4):
        return V4(a[0], -a[1], -a[2], -a[3])

    @wp.func(module=MOD)
    def qrot(q: V4, v: V3):
        """P v for the unit quaternion q: v + 2 w (u x v) + 2 u x (u x v)."""
        u = V3(q[1], q[2], q[3])
        c = wp.cross(u, v)
        return v + two * q[0] * c + two * wp.cross(u, c)

    @wp.func(module=MOD)
    def tangent(q: V4):
        """t = P e_x; its x component is 1 - 2 (y^2 + z^2)."""
        return V3(one - two * (q[2] * q[2] + q[3] * q[3]), two * (q[1] * q[2] + q[0] * q[3]),
                  two * (q[1] * q[3] - q[0] * q[2]))

    @wp.func(module=MOD)
    def director1(q: V4):
        """d1 = P e_y."""
        return V3(two * (q[1] * q[2] - q[0] * q[3]), one - two * (q[1] * q[1] + q[3] * q[3]),
                  two * (q[2] * q[3] + q[0] * q[1]))

    @wp.func(module=MOD)
    def qexp(v: V3):
        th = wp.length(v)
        hf = half * th
        s = half - th * th / S(48.0)
        if th > S(1e-4):
            s = wp.sin(hf) / th
        return V4(wp.cos(hf), s * v[0], s * v[1], s * v[2])

    @wp.func(module=MOD)
    def qlog(q: V4):
        """Rotation vector of a unit quaternion (shortest rotation)."""
        w = q[0]
        u = V3(q[1], q[2], q[3])
        if w < zero:
            w = -w
            u = -u
        s = wp.length(u)
        fac = two / w * (one - s * s / (S(3.0) * w * w))
        if s > S(1e-4) * w:
            fac = two * wp.atan2(s, w) / s
        return fac * u

    @wp.func(module=MOD)
    def qnormalize(q: V4):
        return q / wp.sqrt(wp.dot(q, q))

    @wp.func(module=MOD)
    def jl_apply(xi: V3, v: V3):
        """J_l(xi) v = v + (1 - cos th)/th^2 xi x v + (th - sin th)/th^3 xi x (xi x v)."""
        th = wp.length(xi)
        t2 = th * th
        a = half - t2 / S(24.0)
        b = sixth - t2 / S(120.0) + t2 * t2 / S(5040.0) - t2 * t2 * t2 / S(362880.0)
        if th > S(1e-4):
            sh = wp.sin(half * th)
            a = two * sh * sh / t2
        if th > S(0.05):
            b = (th - wp.sin(th)) / (t2 * th)
        c = wp.cross(xi, v)
        return v + a * c + b * wp.cross(xi, c)

    @wp.func(module=MOD)
    def jinv_coef(th: S):
        """1/th^2 - (1 + cos th) / (2 th sin th), the psi^^2 coefficient of J^{-1}."""
        t2 = th * th
        c = twelfth + t2 / S(720.0) + t2 * t2 / S(30240.0) + t2 * t2 * t2 / S(1209600.0)
        if th > S(0.05):
            c = one / t2 - (one + wp.cos(th)) / (two * th * wp.sin(th))
        return c

    @wp.func(module=MOD)
    def jlinv_apply(x: V3, v: V3):
        c = wp.cross(x, v)
        return v - half * c + jinv_coef(wp.length(x)) * wp.cross(x, c)

    @wp.func(module=MOD)
    def jrinv_apply(x: V3, v: V3):
        c = wp.cross(x, v)
        return v + half * c + jinv_coef(wp.length(x)) * wp.cross(x, c)

    @wp.func(module=MOD)
    def kbody(q: V4, v: V3, tr: S):
        """P K' P^T v: the stiffness diag(twist_ratio, 1, 1) of the P-body axes (t, d1, d2), world."""
        b = qrot(qconj(q), v)
        return qrot(q, V3(tr * b[0], b[1], b[2]))

    @wp.func(module=MOD)
    def unit(c: int):
        e = V3(zero, zero, zero)
        e[c] = one
        return e

    @wp.func(module=MOD)
    def joint_psi(qa: V4, qb: V4, prev: V3):
        """Joint rotation vector of P_a^T P_b (P-body axes of link a) on the branch continued from
        ``prev`` (the accepted step's): the principal log, or for |psi| > pi/2 its other
        representative psi (1 - 2 pi / |psi|) when that is closer to prev, so that a joint folds
        through pi continuously, as 2D's unbounded joint angle does."""
        psi = qlog(qmul(qconj(qa), qb))
        th = wp.length(psi)
        if th > half_pi:
            alt = psi * (one - two_pi / th)
            if wp.length(alt - prev) < wp.length(psi - prev):
                psi = alt
        return psi

    @wp.func(module=MOD)
    def accept_psi(pq: wp.array2d(dtype=V4), psp: wp.array2d(dtype=V3), r: int):
        """psp <- the joint rotations of the state pq on their continued branches."""
        for k in range(1, n):
            psp[k, r] = joint_psi(pq[k - 1, r], pq[k, r], psp[k, r])

    # ------------------------------------------------------------------ residual and Newton matrix
    @wp.func(module=MOD)
    def residual(chart: bool, c0: S, u1: S, lam: V3, mu0: S, mun: S, cc: S, em: S, gm: S, zeta: S, tr: S,
                 tgt: V3, pq: wp.array2d(dtype=V4), hist: wp.array3d(dtype=V4), slot: int,
                 bv: wp.array2d(dtype=V3), om: wp.array2d(dtype=V3), tg: wp.array2d(dtype=V3),
                 vel: wp.array2d(dtype=V3), sfn: wp.array2d(dtype=V3), lev: wp.array2d(dtype=V3),
                 phw: wp.array2d(dtype=V3), psp: wp.array2d(dtype=V3), res: wp.array2d(dtype=S), r: int):
        """res <- residuals (T_k) (3N), end rows (3) [, held rows (2)].  chart: omega from the BDF chart
        (Newton) and the end-position rows; else omega as given in ``om`` (rate system) and the end
        rows as velocity residuals at omega = 0.  Also leaves tangents, node velocities, the suffix
        force sums sfn[k] = sum_{i>k} F_i + f_N, levers lev[k] = x_{N+1} - x_k, and the joints' world
        relative rotations phw[j] = log(P_j P_{j-1}^T).  Returns sum_i F_i (the drag on the filament)."""
        ex = V3(one, zero, zero)
        gx = zero
        gy = zero
        gz = zero
        v = V3(u1, zero, zero)
        for i in range(n):
            q = pq[i, r]
            t = tangent(q)
            tg[i, r] = t
            if chart:
                xi = qlog(qmul(q, qconj(hist[slot, i, r])))
                om[i, r] = jl_apply(xi, c0 * xi + bv[i, r])
            vel[i, r] = v
            v = v + h * wp.cross(om[i, r], t)
            gx = gx + two * (q[2] * q[2] + q[3] * q[3])
            gy = gy + t[1]
            gz = gz + t[2]
        vel[n, r] = v
        sf = lam
        st = V3(zero, zero, zero)
        if wp.static(MOMENT):
            st = em * ex
        if wp.static(HELD):
            st = st + mun * tg[n - 1, r]
        lv = V3(zero, zero, zero)
        for jj in range(n):
            k = n - 1 - jj
            t = tg[k, r]
            w = om[k, r]
            vk = vel[k, r]
            vt = wp.dot(vk, t)
            wt = wp.dot(w, t)
            f = -h * (vk + (gm - one) * vt * t) - half * h * h * wp.cross(w, t)
            tq = -half * h * h * wp.cross(t, vk) - third * h * h * h * (w - wt * t) - zeta * h * wt * t
            sfn[k, r] = sf
            st = st + tq + h * wp.cross(t, sf)
            sf = sf + f
            lv = lv + h * t
            lev[k, r] = lv
            row = st
            if k >= 1:
                qa = pq[k - 1, r]
                psi = joint_psi(qa, pq[k, r], psp[k, r])
                kp = V3(tr * psi[0], psi[1], psi[2])
                row = row - qrot(qa, jrinv_apply(psi, kp)) / h
                phw[k, r] = qrot(qa, psi)
            else:
                if wp.static(CLAMP):
                    row = row - cc * qlog(pq[0, r])
                if wp.static(MOMENT):
                    row = row - em * ex
                if wp.static(HELD):
                    row = row + mu0 * t
            for c in range(3):
                res[3 * k + c, r] = row[c]
        if chart:
            res[NF, r] = h * gx - tgt[0]
            res[NF + 1, r] = h * gy - tgt[1]
            res[NF + 2, r] = h * gz - tgt[2]
            if wp.static(HELD):
                res[NF + 3, r] = wp.dot(om[0, r], tg[0, r])
                res[NF + 4, r] = wp.dot(om[n - 1, r], tg[n - 1, r])
        else:
            res[NF, r] = -tgt[0]           # d(shortening)/dt - 2 Bu at omega = 0 (tgt[0] = 2 Bu)
            res[NF + 1, r] = zero
            res[NF + 2, r] = zero
            if wp.static(HELD):
                res[NF + 3, r] = zero
                res[NF + 4, r] = zero
        return sf - lam

    @wp.func(module=MOD)
    def matrix(chart: bool, c0: S, mu0: S, mun: S, cc: S, gm: S, zeta: S, tr: S, pq: wp.array2d(dtype=V4),
               om: wp.array2d(dtype=V3), tg: wp.array2d(dtype=V3), vel: wp.array2d(dtype=V3),
               sfn: wp.array2d(dtype=V3), lev: wp.array2d(dtype=V3), phw: wp.array2d(dtype=V3),
               jac: wp.array3d(dtype=S), r: int):
        """jac <- the linearisation of ``residual`` (after a call at the same state).  chart: Newton
        matrix in (dphi, df_N, dmu), d omega = c0 dphi - omega x dphi / 2, geometry varied; else the
        rate system's matrix in (omega, f_N, mu) at frozen geometry."""
        for i in range(M):
            for j in range(M):
                jac[i, j, r] = zero
        for l in range(n):
            tl = tg[l, r]
            wl = om[l, r]
            for c in range(3):
                col = 3 * l + c
                e = unit(c)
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
                    t = tg[k, r]
                    df = V3(zero, zero, zero)
                    dtq = V3(zero, zero, zero)
                    dtk = V3(zero, zero, zero)
                    if k > l:
                        dvt = wp.dot(dv, t)
                        df = -h * (dv + (gm - one) * dvt * t)
                        dtq = -half * h * h * wp.cross(t, dv)
                    else:
                        vk = vel[k, r]
                        vt = wp.dot(vk, t)
                        wt = wp.dot(wl, t)
                        dwt = wp.dot(dwl, t) + wp.dot(wl, dtl)
                        dtk = dtl
                        df = -h * (gm - one) * (wp.dot(vk, dtl) * t + vt * dtl) \
                            - half * h * h * (wp.cross(dwl, t) + wp.cross(wl, dtl))
                        dtq = -half * h * h * wp.cross(dtl, vk) \
                            - third * h * h * h * (dwl - dwt * t - wt * dtl) - zeta * h * (dwt * t + wt * dtl)
                    dst = dst + dtq + h * (wp.cross(dtk, sfn[k, r]) + wp.cross(t, dsf))
                    dsf = dsf + df
                    for a in range(3):
                        jac[3 * k + a, col, r] = dst[a]
                # rows above link l: only the levers move with link l (through dsf)
                for k0 in range(l):
                    k = l - 1 - k0
                    dst = dst + h * wp.cross(tg[k, r], dsf)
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
        for c in range(3):
            e = unit(c)
            for k in range(n):
                d = wp.cross(lev[k, r], e)
                for a in range(3):
                    jac[3 * k + a, NF + c, r] = d[a]
        if wp.static(HELD):
            for k in range(n):
                for a in range(3):
                    jac[3 * k + a, NF + 4, r] = tg[n - 1, r][a]
            for a in range(3):
                jac[a, NF + 3, r] = tg[0, r][a]
        if chart:
            # joint moments: d(-m_k) = -(1/h) A (J_l^{-1} dphi_k - J_r^{-1} dphi_{k-1}), A = P K' P^T
            for k in range(1, n):
                qa = pq[k - 1, r]
                ph = phw[k, r]
                for c in range(3):
                    e = unit(c)
                    a1 = kbody(qa, jlinv_apply(ph, e), tr) / h
                    a0 = kbody(qa, jrinv_apply(ph, e), tr) / h
                    for a in range(3):
                        jac[3 * k + a, 3 * k + c, r] = jac[3 * k + a, 3 * k + c, r] - a1[a]
                        jac[3 * k + a, 3 * (k - 1) + c, r] = jac[3 * k + a, 3 * (k - 1) + c, r] + a0[a]
            if wp.static(CLAMP):
                p1 = qlog(pq[0, r])
                for c in range(3):
                    d = cc * jlinv_apply(p1, unit(c))
                    for a in range(3):
                        jac[a, c, r] = jac[a, c, r] - d[a]


    # ------------------------------------------------------------------ O(N) chain elimination
    @wp.func(module=MOD)
    def own_derivs(chart: bool, e: V3, t: V3, w: V3, vk: V3, gm: S, zeta: S, c0: S):
        """(dF, dtau, dv) of a link for its own unknown e (Newton: dphi = e; rate: domega = e): the
        k == l terms of ``matrix``, and the velocity change it imposes on every later node."""
        dt = V3(zero, zero, zero)
        dw = e
        if chart:
            dt = wp.cross(e, t)
            dw = c0 * e - half * wp.cross(w, e)
        vt = wp.dot(vk, t)
        wt = wp.dot(w, t)
        dwt = wp.dot(dw, t) + wp.dot(w, dt)
        df = -h * (gm - one) * (wp.dot(vk, dt) * t + vt * dt) - half * h * h * (wp.cross(dw, t) + wp.cross(w, dt))
        dtq = -half * h * h * wp.cross(dt, vk) - third * h * h * h * (dw - dwt * t - wt * dt) \
            - zeta * h * (dwt * t + wt * dt)
        dv = h * (wp.cross(dw, t) + wp.cross(w, dt))
        return df, dtq, dv

    @wp.func(module=MOD)
    def chain_solve(chart: bool, c0: S, mu0: S, mun: S, cc: S, gm: S, zeta: S, tr: S, pq: wp.array2d(dtype=V4),
                    om: wp.array2d(dtype=V3), tg: wp.array2d(dtype=V3), vel: wp.array2d(dtype=V3),
                    sfn: wp.array2d(dtype=V3), phw: wp.array2d(dtype=V3), res: wp.array2d(dtype=S),
                    x: wp.array2d(dtype=S), kv: wp.array2d(dtype=M33), km: wp.array2d(dtype=M33),
                    kl: wp.array2d(dtype=M33), kc: wp.array2d(dtype=V3), k0: wp.array2d(dtype=V3),
                    kn: wp.array2d(dtype=V3), bm: wp.array2d(dtype=M33), r: int):
        """x <- the solution of (the linearisation of ``residual``) x = -res, the same system as
        ``matrix`` + LU, in O(N): a backward sweep writes each link's unknown as
        u_k = Kv dv_k + Km u_{k-1} + Kz z + Kc (dv_k: velocity change of node k, z = (df_N[, dmu_0,
        dmu_N])) while carrying the sub-filament sums dST_k, dSF_k in the same form; a forward sweep
        gives the end rows as a P x P system for z; a last forward sweep the u_k.  False on a zero pivot."""
        I3 = wp.identity(n=3, dtype=S)
        Z3 = M33()
        zv = V3(zero, zero, zero)
        # representation at level n: dST_n = U u_{n-1} + W z, dSF_n = df_N
        S1 = Z3
        U1 = Z3
        W1 = Z3
        w0v = zv
        wnv = zv
        wc = zv
        S2 = Z3
        U2 = Z3
        W2 = I3
        w20 = zv
        w2n = zv
        wc2 = zv
        if wp.static(HELD):
            wnv = tg[n - 1, r]
            if chart:
                U1 = -mun * wp.skew(tg[n - 1, r])
        ok = bool(True)
        for jj in range(n):
            k = n - 1 - jj
            t = tg[k, r]
            w = om[k, r]
            vk = vel[k, r]
            f0, q0, b0 = own_derivs(chart, V3(one, zero, zero), t, w, vk, gm, zeta, c0)
            f1, q1, b1 = own_derivs(chart, V3(zero, one, zero), t, w, vk, gm, zeta, c0)
            f2, q2, b2 = own_derivs(chart, V3(zero, zero, one), t, w, vk, gm, zeta, c0)
            CF = wp.matrix_from_cols(f0, f1, f2)
            CT = wp.matrix_from_cols(q0, q1, q2)
            Bk = wp.matrix_from_cols(b0, b1, b2)
            Tl = Z3
            if chart:
                Tl = -wp.skew(t)
            AF = -h * (I3 + (gm - one) * wp.outer(t, t))
            AT = -half * h * h * wp.skew(t)
            Hk = h * wp.skew(t)
            E0 = Z3
            Em = Z3
            if chart:
                if k >= 1:
                    qa = pq[k - 1, r]
                    ph = phw[k, r]
                    E0 = -wp.matrix_from_cols(kbody(qa, jlinv_apply(ph, V3(one, zero, zero)), tr),
                                              kbody(qa, jlinv_apply(ph, V3(zero, one, zero)), tr),
                                              kbody(qa, jlinv_apply(ph, V3(zero, zero, one)), tr)) / h
                    Em = wp.matrix_from_cols(kbody(qa, jrinv_apply(ph, V3(one, zero, zero)), tr),
                                             kbody(qa, jrinv_apply(ph, V3(zero, one, zero)), tr),
                                             kbody(qa, jrinv_apply(ph, V3(zero, zero, one)), tr)) / h
                else:
                    if wp.static(CLAMP):
                        p1 = qlog(pq[0, r])
                        E0 = -cc * wp.matrix_from_cols(jlinv_apply(p1, V3(one, zero, zero)),
                                                       jlinv_apply(p1, V3(zero, one, zero)),
                                                       jlinv_apply(p1, V3(zero, zero, one)))
                    if wp.static(HELD):
                        E0 = E0 + mu0 * Tl
            rk = V3(res[3 * k, r], res[3 * k + 1, r], res[3 * k + 2, r])
            av = S1 + AT + Hk * S2
            au = S1 * Bk + U1 + CT - h * wp.skew(sfn[k, r]) * Tl + Hk * (S2 * Bk + U2)
            az = W1 + Hk * W2
            az0 = w0v + Hk * w20
            azn = wnv + Hk * w2n
            ac = wc + Hk * wc2
            if wp.static(HELD):
                if k == 0:
                    az0 = az0 + t                  # the reaction mu_0 t_0 acts on link 1 only
            D = au + E0
            if wp.abs(wp.determinant(D)) == zero:
                ok = False
            Di = wp.inverse(D)
            Kv = -(Di * av)
            Km = -(Di * Em)
            Kz = -(Di * az)
            Kz0 = -(Di * az0)
            Kzn = -(Di * azn)
            Kc = -(Di * (rk + ac))
            kv[k, r] = Kv
            km[k, r] = Km
            kl[k, r] = Kz
            kc[k, r] = Kc
            bm[k, r] = Bk
            if wp.static(HELD):
                k0[k, r] = Kz0
                kn[k, r] = Kzn
            bv_ = S2 + AF
            bu_ = S2 * Bk + U2 + CF
            # level k
            S1 = av + au * Kv
            U1 = au * Km
            W1 = az + au * Kz
            w0v = az0 + au * Kz0
            wnv = azn + au * Kzn
            wc = ac + au * Kc
            S2n = bv_ + bu_ * Kv
            U2 = bu_ * Km
            W2 = W2 + bu_ * Kz
            w20 = w20 + bu_ * Kz0
            w2n = w2n + bu_ * Kzn
            wc2 = wc2 + bu_ * Kc
            S2 = S2n
        # forward: u_k = Uz z + uc; end rows accumulate
        vz = Z3
        vz0 = zv
        vzn = zv
        vc = zv
        mz = Z3
        mz0 = zv
        mzn = zv
        mc = zv
        gz = Z3
        gz0 = zv
        gzn = zv
        gc = zv
        hz0 = zv            # held rows: row vectors over z (l part), and their mu_0 / mu_N / constant parts
        h00 = zero
        h0n = zero
        h0c = zero
        hzn = zv
        hn0 = zero
        hnn = zero
        hnc = zero
        sg = M33(one, zero, zero, zero, -one, zero, zero, zero, -one)
        for k in range(n):
            t = tg[k, r]
            Kv = kv[k, r]
            Km = km[k, r]
            uz = Kv * vz + Km * mz + kl[k, r]
            uc = Kv * vc + Km * mc + kc[k, r]
            uz0 = zv
            uzn = zv
            if wp.static(HELD):
                uz0 = Kv * vz0 + Km * mz0 + k0[k, r]
                uzn = Kv * vzn + Km * mzn + kn[k, r]
            G = h * (sg * wp.skew(t))             # rows: d(shortening), d(h t_y), d(h t_z) per unknown
            gz = gz + G * uz
            gz0 = gz0 + G * uz0
            gzn = gzn + G * uzn
            gc = gc + G * uc
            if wp.static(HELD):
                if k == 0 or k == n - 1:
                    w = om[k, r]
                    Tl = M33()
                    Wl = I3
                    if chart:
                        Tl = -wp.skew(t)
                        Wl = c0 * I3 - half * wp.skew(w)
                    hr = wp.transpose(Wl) * t + wp.transpose(Tl) * w
                    if k == 0:
                        hz0 = wp.transpose(uz) * hr
                        h00 = wp.dot(hr, uz0)
                        h0n = wp.dot(hr, uzn)
                        h0c = wp.dot(hr, uc)
                    if k == n - 1:
                        hzn = wp.transpose(uz) * hr
                        hn0 = wp.dot(hr, uz0)
                        hnn = wp.dot(hr, uzn)
                        hnc = wp.dot(hr, uc)
            Bk = bm[k, r]
            vz = vz + Bk * uz
            vz0 = vz0 + Bk * uz0
            vzn = vzn + Bk * uzn
            vc = vc + Bk * uc
            mz = uz
            mz0 = uz0
            mzn = uzn
            mc = uc
        # the P x P system for z, Gaussian elimination with partial pivoting
        A = MP()
        bb = VP()
        for i in range(3):
            for j in range(3):
                A[i, j] = gz[i, j]
            A[i, 3] = gz0[i]
            A[i, 4] = gzn[i]
            bb[i] = -res[NF + i, r] - gc[i]
        if wp.static(HELD):
            for j in range(3):
                A[3, j] = hz0[j]
                A[4, j] = hzn[j]
            A[3, 3] = h00
            A[3, 4] = h0n
            A[4, 3] = hn0
            A[4, 4] = hnn
            bb[3] = -res[NF + 3, r] - h0c
            bb[4] = -res[NF + 4, r] - hnc
        for c in range(P):
            piv = c
            best = wp.abs(A[c, c])
            for i in range(c + 1, P):
                if wp.abs(A[i, c]) > best:
                    best = wp.abs(A[i, c])
                    piv = i
            if best == zero:
                ok = False
            else:
                if piv != c:
                    for j in range(P):
                        tmp = A[c, j]
                        A[c, j] = A[piv, j]
                        A[piv, j] = tmp
                    tmp = bb[c]
                    bb[c] = bb[piv]
                    bb[piv] = tmp
                for i in range(c + 1, P):
                    f = A[i, c] / A[c, c]
                    for j in range(c, P):
                        A[i, j] = A[i, j] - f * A[c, j]
                    bb[i] = bb[i] - f * bb[c]
        zs = VP()
        for ii in range(P):
            i = P - 1 - ii
            acc = bb[i]
            for j in range(i + 1, P):
                acc = acc - A[i, j] * zs[j]
            zs[i] = acc / A[i, i]
        zl = V3(zs[0], zs[1], zs[2])
        for i in range(3):
            x[NF + i, r] = zs[i]
        if wp.static(HELD):
            x[NF + 3, r] = zs[3]
            x[NF + 4, r] = zs[4]
        dv = zv
        um = zv
        for k in range(n):
            u = kv[k, r] * dv + km[k, r] * um + kl[k, r] * zl + kc[k, r]
            if wp.static(HELD):
                u = u + zs[3] * k0[k, r] + zs[4] * kn[k, r]
            for c in range(3):
                x[3 * k + c, r] = u[c]
            dv = dv + bm[k, r] * u
            um = u
        return ok

    lu_factor, lu_solve = make_lu(S, M, MOD, zero, one)

    @wp.func(module=MOD)
    def rate_solve(u1: S, bu: S, cc: S, em: S, gm: S, zeta: S, tr: S, pq: wp.array2d(dtype=V4),
                   hist: wp.array3d(dtype=V4), bv: wp.array2d(dtype=V3), om: wp.array2d(dtype=V3),
                   tg: wp.array2d(dtype=V3), vel: wp.array2d(dtype=V3), sfn: wp.array2d(dtype=V3),
                   lev: wp.array2d(dtype=V3), phw: wp.array2d(dtype=V3), psp: wp.array2d(dtype=V3), res: wp.array2d(dtype=S),
                   x: wp.array2d(dtype=S), jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int), kv: wp.array2d(dtype=M33), km: wp.array2d(dtype=M33), kl: wp.array2d(dtype=M33), kc: wp.array2d(dtype=V3), k0: wp.array2d(dtype=V3), kn: wp.array2d(dtype=V3), bm: wp.array2d(dtype=M33),
                   r: int):
        """The instantaneous system at the state pq: om <- omega; returns (f_0, f_N, (mu_0, mu_N, ok))."""
        for i in range(n):
            om[i, r] = V3(zero, zero, zero)
        zv = V3(zero, zero, zero)
        tgt = V3(two * bu, zero, zero)
        residual(False, zero, u1, zv, zero, zero, cc, em, gm, zeta, tr, tgt, pq, hist, 0, bv, om, tg, vel,
                 sfn, lev, phw, psp, res, r)
        ok = bool(True)
        if wp.static(CHAIN):
            ok = chain_solve(False, one, zero, zero, cc, gm, zeta, tr, pq, om, tg, vel, sfn, phw, res, x, kv, km, kl, kc, k0, kn, bm, r)
        else:
            matrix(False, one, zero, zero, cc, gm, zeta, tr, pq, om, tg, vel, sfn, lev, phw, jac, r)
            ok = lu_factor(jac, piv, r)
            for i in range(M):
                x[i, r] = -res[i, r]
        okf = zero
        fn = V3(zero, zero, zero)
        f0 = V3(zero, zero, zero)
        mu = V3(zero, zero, zero)
        if ok:
            okf = one
            if wp.static(not CHAIN):
                lu_solve(jac, piv, x, r)
            for i in range(n):
                om[i, r] = V3(x[3 * i, r], x[3 * i + 1, r], x[3 * i + 2, r])
            fn = V3(x[NF, r], x[NF + 1, r], x[NF + 2, r])
            if wp.static(HELD):
                mu = V3(x[NF + 3, r], x[NF + 4, r], zero)
            fd = residual(False, zero, u1, fn, mu[0], mu[1], cc, em, gm, zeta, tr, tgt, pq, hist, 0, bv, om,
                          tg, vel, sfn, lev, phw, psp, res, r)
            f0 = -fd - fn
        mu[2] = okf
        return f0, fn, mu

    # ------------------------------------------------------------------ kernels
    @wp.kernel(module=MOD)
    def init(pq: wp.array2d(dtype=V4), bu: wp.array(dtype=S), a: wp.array(dtype=S), cc: wp.array(dtype=S),
             gam: wp.array(dtype=S), zeta: wp.array(dtype=S), tr: wp.array(dtype=S), em: wp.array(dtype=S),
             hist: wp.array3d(dtype=V4), lamh: wp.array2d(dtype=V3), muh: wp.array2d(dtype=V3),
             g0: wp.array(dtype=V3), status: wp.array(dtype=int),
             bv: wp.array2d(dtype=V3), om: wp.array2d(dtype=V3), tg: wp.array2d(dtype=V3),
             vel: wp.array2d(dtype=V3), sfn: wp.array2d(dtype=V3), lev: wp.array2d(dtype=V3),
             phw: wp.array2d(dtype=V3), psp: wp.array2d(dtype=V3), res: wp.array2d(dtype=S), x: wp.array2d(dtype=S),
             jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int), kv: wp.array2d(dtype=M33), km: wp.array2d(dtype=M33), kl: wp.array2d(dtype=M33), kc: wp.array2d(dtype=V3), k0: wp.array2d(dtype=V3), kn: wp.array2d(dtype=V3), bm: wp.array2d(dtype=M33)):
        """History slot 0 <- p(0); f_N, mu histories <- the rate system's values at t = 0; g0 <- the
        end-to-end constraint at t = 0 (shortening, y, z)."""
        r = wp.tid()
        b = bu[r]
        gx = zero
        gy = zero
        gz = zero
        for i in range(n):
            q = pq[i, r]
            hist[0, i, r] = q
            t = tangent(q)
            gx = gx + two * (q[2] * q[2] + q[3] * q[3])
            gy = gy + t[1]
            gz = gz + t[2]
        g0[r] = V3(h * gx, h * gy, h * gz)
        for k in range(n):
            psp[k, r] = V3(zero, zero, zero)
        accept_psi(pq, psp, r)              # the principal branch at t = 0
        f0, fn, mu = rate_solve((one - a[r]) * b, b, cc[r], em[r], gam[r], zeta[r], tr[r], pq, hist, bv, om, tg,
                                vel, sfn, lev, phw, psp, res, x, jac, piv, kv, km, kl, kc, k0, kn, bm, r)
        for j in range(H):
            lamh[j, r] = fn
            muh[j, r] = V3(mu[0], mu[1], zero)
        status[r] = OK
        if mu[2] == zero:
            status[r] = SINGULAR

    @wp.kernel(module=MOD)
    def advance(step_begin: int, step_end: int, tau: wp.array(dtype=S), cder: wp.array2d(dtype=S),
                cpred: wp.array2d(dtype=S), order: wp.array(dtype=int),
                bu: wp.array(dtype=S), a: wp.array(dtype=S), cc: wp.array(dtype=S), gam: wp.array(dtype=S),
                zeta: wp.array(dtype=S), tr: wp.array(dtype=S), em: wp.array(dtype=S), tfin: wp.array(dtype=S),
                g0: wp.array(dtype=V3), max_newton: int, newton_rtol: S, newton_keep: S,
                pq: wp.array2d(dtype=V4), hist: wp.array3d(dtype=V4), lamh: wp.array2d(dtype=V3),
                muh: wp.array2d(dtype=V3), status: wp.array(dtype=int), iters: wp.array(dtype=int),
                bv: wp.array2d(dtype=V3), om: wp.array2d(dtype=V3), tg: wp.array2d(dtype=V3),
                vel: wp.array2d(dtype=V3), sfn: wp.array2d(dtype=V3), lev: wp.array2d(dtype=V3),
                phw: wp.array2d(dtype=V3), psp: wp.array2d(dtype=V3), res: wp.array2d(dtype=S), x: wp.array2d(dtype=S),
                jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int), kv: wp.array2d(dtype=M33), km: wp.array2d(dtype=M33), kl: wp.array2d(dtype=M33), kc: wp.array2d(dtype=V3), k0: wp.array2d(dtype=V3), kn: wp.array2d(dtype=V3), bm: wp.array2d(dtype=M33)):
        """Advance every live run from grid point step_begin to step_end (BDF-k in the local chart +
        Newton); the same tables as the 2D kernels.newton advance (cder, cpred, order)."""
        r = wp.tid()
        if status[r] != OK:
            return
        T = tfin[r]
        b = bu[r]
        u1 = (one - a[r]) * b
        ccr = cc[r]
        emr = em[r]
        gm = gam[r]
        zr = zeta[r]
        trr = tr[r]
        for s in range(step_begin, step_end):
            k = order[s]
            c0 = cder[s, 0] / T
            slot0 = s % H
            # chart about p^(s): predictor and the history part b of the derivative
            for i in range(n):
                ref = hist[slot0, i, r]
                pv = V3(zero, zero, zero)
                qv = V3(zero, zero, zero)
                for j in range(k):
                    slot = (s - j) % H
                    xj = V3(zero, zero, zero)
                    if j > 0:
                        xj = qlog(qmul(hist[slot, i, r], qconj(ref)))
                    pv = pv + cpred[s, j] * xj
                    qv = qv + cder[s, j + 1] * xj
                pq[i, r] = qnormalize(qmul(qexp(pv), ref))
                bv[i, r] = qv / T
            lam = V3(zero, zero, zero)
            mu = V3(zero, zero, zero)
            for j in range(k):
                slot = (s - j) % H
                lam = lam + cpred[s, j] * lamh[slot, r]
                mu = mu + cpred[s, j] * muh[slot, r]
            g = g0[r]
            tgt = V3(g[0] + two * b * T * tau[s + 1], g[1], g[2])
            converged = bool(False)
            it = int(0)
            dprev = S(0.0)
            rate = S(1.0)
            while it < max_newton and not converged:
                refactor = it == 0 or rate > newton_keep or not wp.static(REUSE)
                residual(True, c0, u1, lam, mu[0], mu[1], ccr, emr, gm, zr, trr, tgt, pq, hist, slot0, bv, om, tg,
                         vel, sfn, lev, phw, psp, res, r)
                ok = bool(True)
                if wp.static(CHAIN):            # O(N), refactored at every iteration (full Newton)
                    ok = chain_solve(True, c0, mu[0], mu[1], ccr, gm, zr, trr, pq, om, tg, vel, sfn, phw, res, x, kv, km, kl, kc, k0, kn, bm, r)
                else:
                    if refactor:
                        matrix(True, c0, mu[0], mu[1], ccr, gm, zr, trr, pq, om, tg, vel, sfn, lev, phw, jac, r)
                        ok = lu_factor(jac, piv, r)
                    for i in range(M):
                        x[i, r] = -res[i, r]
                    if ok:
                        lu_solve(jac, piv, x, r)
                if not ok:
                    status[r] = SINGULAR
                    return
                dmax = S(0.0)
                tmax = S(tiny)
                dsum = S(0.0)
                for i in range(n):
                    d = V3(x[3 * i, r], x[3 * i + 1, r], x[3 * i + 2, r])
                    q = qnormalize(qmul(qexp(d), pq[i, r]))
                    pq[i, r] = q
                    dmax = wp.max(dmax, wp.length(d))
                    w = wp.abs(q[0])
                    tmax = wp.max(tmax, two * wp.atan2(wp.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3]), w))
                    dsum = dsum + d[0] + d[1] + d[2]
                lam = lam + V3(x[NF, r], x[NF + 1, r], x[NF + 2, r])
                if wp.static(HELD):
                    mu = mu + V3(x[NF + 3, r], x[NF + 4, r], zero)
                it, rate, dprev, converged = newton_tally(it, dmax, dprev, rate, tmax, newton_rtol, S(tiny), 0, one, one)
                if not wp.isfinite(dsum) or not wp.isfinite(lam[0] + lam[1] + lam[2]):
                    status[r] = NONFINITE
                    return
            iters[r] = wp.max(iters[r], it)
            if not converged:
                status[r] = NEWTON
                # the cause named where a joint of the last accepted state has folded near 2 pi (the
                # continued branch's limit: J^{-1} is singular there)
                for i in range(1, n):
                    if wp.length(psp[i, r]) > fold_pi:
                        status[r] = FOLDED
                return
            accept_psi(pq, psp, r)
            slot = (s + 1) % H
            for i in range(n):
                hist[slot, i, r] = pq[i, r]
            lamh[slot, r] = lam
            muh[slot, r] = mu

    @wp.kernel(module=MOD)
    def record(step: int, slot_out: int, tau: wp.array(dtype=S), bu: wp.array(dtype=S), a: wp.array(dtype=S),
               cc: wp.array(dtype=S), gam: wp.array(dtype=S), zeta: wp.array(dtype=S), tr: wp.array(dtype=S),
               em: wp.array(dtype=S), tfin: wp.array(dtype=S), x1: wp.array(dtype=V3),
               hist: wp.array3d(dtype=V4), status: wp.array(dtype=int),
               p_out: wp.array3d(dtype=V4), x_out: wp.array3d(dtype=V3), d1_out: wp.array3d(dtype=V3),
               f_out: wp.array2d(dtype=S), pq: wp.array2d(dtype=V4),
               bv: wp.array2d(dtype=V3), om: wp.array2d(dtype=V3), tg: wp.array2d(dtype=V3),
               vel: wp.array2d(dtype=V3), sfn: wp.array2d(dtype=V3), lev: wp.array2d(dtype=V3),
               phw: wp.array2d(dtype=V3), psp: wp.array2d(dtype=V3), res: wp.array2d(dtype=S), x: wp.array2d(dtype=S),
               jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int), kv: wp.array2d(dtype=M33), km: wp.array2d(dtype=M33), kl: wp.array2d(dtype=M33), kc: wp.array2d(dtype=V3), k0: wp.array2d(dtype=V3), kn: wp.array2d(dtype=V3), bm: wp.array2d(dtype=M33)):
        """Record slot_out of every run at grid point ``step``: quaternions p_out[r, slot] (N), nodes
        x_out (N+1), directors d1_out (N), forces f_out[r, 6 slot + (f_0, f_N)] (NaN for a failed run or
        with forces compiled out)."""
        r = wp.tid()
        nan = S(wp.nan)
        if status[r] != OK:
            for i in range(n):
                p_out[r, slot_out, i] = V4(nan, nan, nan, nan)
                d1_out[r, slot_out, i] = V3(nan, nan, nan)
            for i in range(n + 1):
                x_out[r, slot_out, i] = V3(nan, nan, nan)
            for c in range(6):
                f_out[r, 6 * slot_out + c] = nan
            return
        slot = step % H
        b = bu[r]
        t = tfin[r] * tau[step]
        xp = x1[r] + V3((one - a[r]) * b * t, zero, zero)
        for i in range(n):
            q = hist[slot, i, r]
            pq[i, r] = q
            p_out[r, slot_out, i] = q
            d1_out[r, slot_out, i] = director1(q)
            x_out[r, slot_out, i] = xp
            xp = xp + h * tangent(q)
        x_out[r, slot_out, n] = xp
        for c in range(6):
            f_out[r, 6 * slot_out + c] = nan
        if wp.static(FORCES):
            f0, fn, mu = rate_solve((one - a[r]) * b, b, cc[r], em[r], gam[r], zeta[r], tr[r], pq, hist, bv, om,
                                    tg, vel, sfn, lev, phw, psp, res, x, jac, piv, kv, km, kl, kc, k0, kn, bm, r)
            if mu[2] != zero:
                for c in range(3):
                    f_out[r, 6 * slot_out + c] = f0[c]
                    f_out[r, 6 * slot_out + 3 + c] = fn[c]

    class Kernels:
        pass

    probe_kernel = None
    if probe:
        @wp.kernel(module=MOD)
        def probe_kernel(chart: int, c0: S, u1: S, lam: V3, mu0: S, mun: S, cc: S, em: S, gm: S, zeta: S, tr: S,
                         tgt: V3, pq: wp.array2d(dtype=V4), hist: wp.array3d(dtype=V4), bv: wp.array2d(dtype=V3),
                         om: wp.array2d(dtype=V3), tg: wp.array2d(dtype=V3), vel: wp.array2d(dtype=V3),
                         sfn: wp.array2d(dtype=V3), lev: wp.array2d(dtype=V3), phw: wp.array2d(dtype=V3), psp: wp.array2d(dtype=V3),
                         res: wp.array2d(dtype=S), jac: wp.array3d(dtype=S)):
            """Tests only: residual and matrix of run 0 at a given state (chart 1: Newton form)."""
            ch = chart == 1
            residual(ch, c0, u1, lam, mu0, mun, cc, em, gm, zeta, tr, tgt, pq, hist, 0, bv, om, tg, vel, sfn, lev,
                     phw, psp, res, 0)
            matrix(ch, c0, mu0, mun, cc, gm, zeta, tr, pq, om, tg, vel, sfn, lev, phw, jac, 0)

    k = Kernels()
    k.init, k.advance, k.record, k.probe = init, advance, record, probe_kernel
    k.scalar, k.vec3, k.vec4, k.mat33, k.unknowns, k.n, k.solver = S, V3, V4, M33, M, n, solver
    k.held, k.moment, k.clamp, k.forces = held, moment, clamp, forces
    return k
