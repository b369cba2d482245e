"""Warp kernels for a batch of N-link filaments: one thread per filament, all state in global arrays.

Coordinates inside the kernels are the segment angles theta_1..theta_N (theta_i = theta_1 +
alpha_2 + ... + alpha_i); the proximal end x_1 moves at the imposed speed and is not an unknown.
Per run, the unknowns of one implicit step are theta (N) and the distal contact force
lam = f_N (2), solved by Newton's method on

    r_1 = R(theta) omega + R_x(theta) u_1 + grad E(theta) - G(theta)^T lam = 0     (N, torque balances)
    r_2 = g(theta) - g*(t) = 0                                                   (2, end position)

with omega = c0 theta + b the multistep (BDF) derivative, R the generalised drag matrix (SPD),
G = d(x_{N+1} - x_1)/d theta = h n_k, and the end-to-end constraint written without cancellation
(shortening h sum 2 sin^2(theta/2), lateral offset h sum sin theta), so that it holds to round-off
from the 1e-7 initial noise onwards.  Time in the step tables is rescaled, t = t_final * tau.

Scratch layout is [component, run] (run index fastest) so that threads of a warp touch
consecutive addresses.  Kernels are generated per (N, dtype, effects) by ``build`` and cached.
"""
import functools

import warp as wp

wp.set_module_options({"enable_backward": False})

# Per-run status codes written by the kernels (the host maps them to messages).
STATUS_OK = 0
STATUS_NEWTON = 1      # Newton did not converge within max_newton iterations
STATUS_NONFINITE = 2   # NaN/Inf appeared in the state
STATUS_SINGULAR = 3    # zero pivot in the Newton or rate system

HISTORY = 6            # depth of the theta history ring (BDF up to order 5 + its predictor)


@functools.lru_cache(maxsize=None)
def build(n: int, precision: str = "float64", clamp: bool = False, reuse_jacobian: bool = True,
          closed_jacobian: bool = True):
    """Kernels specialised for ``n`` segments, a precision and the clamp effect.

    Returns a namespace with ``init``, ``advance`` and ``record`` kernels.  ``clamp=False``
    compiles the clamp torque out entirely.  ``reuse_jacobian``: simplified Newton, the LU factors
    of a step's first iterate are kept while successive corrections shrink by at least
    ``newton_keep`` (refactored otherwise); False refactors on every iteration (full Newton).
    ``closed_jacobian``: the drag Jacobian in one closed-form O(N^2) pass (``drag_jacobian``);
    False builds its derivative column by column with N tangent passes (``drag_dtheta``, the
    reference implementation, checked against finite differences).
    """
    S = wp.float64 if precision == "float64" else wp.float32
    M = n + 2                      # unknowns of a step: N angles + 2 force components
    h = S(1.0 / n)
    half = S(0.5)
    third = S(1.0 / 3.0)
    zero = S(0.0)
    one = S(1.0)
    two = S(2.0)
    tiny = S(1e-300) if precision == "float64" else S(1e-30)
    V2 = wp.vec2d if precision == "float64" else wp.vec2f
    V4 = wp.vec4d if precision == "float64" else wp.vec4f
    CLAMP = clamp
    REUSE = reuse_jacobian
    CLOSED_D = closed_jacobian
    H = HISTORY
    OK, NEWTON, NONFINITE, SINGULAR = STATUS_OK, STATUS_NEWTON, STATUS_NONFINITE, STATUS_SINGULAR

    @wp.func
    def trig(th: wp.array2d(dtype=S), cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), r: int):
        for i in range(n):
            cs[i, r] = wp.cos(th[i, r])
            sn[i, r] = wp.sin(th[i, r])

    @wp.func
    def drag(om: wp.array2d(dtype=S), u1x: S, u1y: S, gam: S,
             cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
             fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S), tq: wp.array2d(dtype=S),
             out: wp.array2d(dtype=S), r: int):
        """out[k] = (R omega + R_x u1)_k, the drag resistance conjugate to theta_k; returns sum F_i."""
        vx = u1x
        vy = u1y
        for i in range(n):
            c = cs[i, r]
            s = sn[i, r]
            vt = vx * c + vy * s
            vn = -vx * s + vy * c
            w = om[i, r]
            fx[i, r] = -h * (gam * vt * c - vn * s) + half * h * h * w * s
            fy[i, r] = -h * (gam * vt * s + vn * c) - half * h * h * w * c
            tq[i, r] = -half * h * h * vn - third * h * h * h * w
            vx = vx - h * w * s
            vy = vy + h * w * c
        sx = S(0.0)
        sy = S(0.0)
        for j in range(n):
            k = n - 1 - j
            out[k, r] = -(tq[k, r] + h * (-sn[k, r] * sx + cs[k, r] * sy))
            sx = sx + fx[k, r]
            sy = sy + fy[k, r]
        return V2(sx, sy)

    @wp.func
    def drag_dtheta(om: wp.array2d(dtype=S), u1x: S, u1y: S, gam: S, l: int,
                    cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                    fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S),
                    dfx: wp.array2d(dtype=S), dfy: wp.array2d(dtype=S), dtq: wp.array2d(dtype=S),
                    jac: wp.array3d(dtype=S), r: int):
        """Adds d(R omega + R_x u1)/d theta_l (omega held fixed) to column l of jac.

        Needs fx, fy from a preceding ``drag`` call at the same omega."""
        vx = u1x
        vy = u1y
        dvx = S(0.0)
        dvy = S(0.0)
        for i in range(n):
            c = cs[i, r]
            s = sn[i, r]
            w = om[i, r]
            d = S(0.0)
            if i == l:
                d = one
            vt = vx * c + vy * s
            vn = -vx * s + vy * c
            dvt = dvx * c + dvy * s + vn * d
            dvn = -dvx * s + dvy * c - vt * d
            # dF = -h (gam dvt t + gam vt n d + dvn n - vn t d) + h^2/2 w t d
            dfx[i, r] = -h * (gam * dvt * c - gam * vt * s * d - dvn * s - vn * c * d) + half * h * h * w * c * d
            dfy[i, r] = -h * (gam * dvt * s + gam * vt * c * d + dvn * c - vn * s * d) + half * h * h * w * s * d
            dtq[i, r] = -half * h * h * dvn
            dvx = dvx - h * w * c * d
            dvy = dvy - h * w * s * d
            vx = vx - h * w * s
            vy = vy + h * w * c
        sx = S(0.0)
        sy = S(0.0)
        dsx = S(0.0)
        dsy = S(0.0)
        for j in range(n):
            k = n - 1 - j
            d = S(0.0)
            if k == l:
                d = one
            dq = dtq[k, r] - h * d * (cs[k, r] * sx + sn[k, r] * sy) + h * (-sn[k, r] * dsx + cs[k, r] * dsy)
            jac[k, l, r] = jac[k, l, r] - dq
            sx = sx + fx[k, r]
            sy = sy + fy[k, r]
            dsx = dsx + dfx[k, r]
            dsy = dsy + dfy[k, r]

    @wp.func
    def drag_entry(nmx: S, nmy: S, nlx: S, nly: S, sxx: S, sxy: S, syy: S, diagonal: bool):
        """R_ml / h^3 = n_m^T S_m n_l + (1/3 if m == l else n_m.n_l / 2), for l <= m."""
        val = nmx * (sxx * nlx + sxy * nly) + nmy * (sxy * nlx + syy * nly)
        if diagonal:
            val = val + third
        else:
            val = val + half * (nmx * nlx + nmy * nly)
        return val

    @wp.func
    def drag_matrix(c0: S, gam: S, cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                    jac: wp.array3d(dtype=S), r: int):
        """jac[k, l] = c0 R_kl for k, l < n (closed form of the generalised drag matrix).

        R_kl = h^3 [ n_k.n_l / 2 (k != l) + delta_kl / 3 + n_k^T S_max(k,l) n_l ],
        S_m = sum_{i>m} (gam I + (1 - gam) n_i n_i^T)."""
        h3 = h * h * h
        axx = S(0.0)   # running suffix sums of n_i n_i^T over i > m
        axy = S(0.0)
        ayy = S(0.0)
        for j in range(n):
            m = n - 1 - j
            cnt = S(n - 1 - m)
            sxx = gam * cnt + (one - gam) * axx
            sxy = (one - gam) * axy
            syy = gam * cnt + (one - gam) * ayy
            nmx = -sn[m, r]
            nmy = cs[m, r]
            # row/column m against every l <= m: max(m, l) = m
            for l in range(m + 1):
                nlx = -sn[l, r]
                nly = cs[l, r]
                val = drag_entry(nmx, nmy, nlx, nly, sxx, sxy, syy, l == m)
                jac[m, l, r] = c0 * h3 * val
                jac[l, m, r] = c0 * h3 * val
            axx = axx + nmx * nmx
            axy = axy + nmx * nmy
            ayy = ayy + nmy * nmy

    @wp.func
    def drag_jacobian(c0: S, gam: S, om: wp.array2d(dtype=S), u1x: S, u1y: S,
                      cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                      fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S),
                      vt: wp.array2d(dtype=S), vn: wp.array2d(dtype=S),
                      fsx: wp.array2d(dtype=S), fsy: wp.array2d(dtype=S),
                      jac: wp.array3d(dtype=S), r: int):
        """jac[k, l] = c0 R_kl + D_kl, D = d(R omega + R_x u1)/d theta at fixed omega, in one O(N^2) pass.

        With P_i = gam I + (1 - gam) n_i n_i^T, S_m = sum_{i>m} P_i, F-sums s_k = sum_{i>k} F_i and
        E_l = h (1 - gam)(t_l vn_l + n_l vt_l) + h^2/2 omega_l t_l:
        D_kl = -h^2/2 vt_k d_kl + h d_kl t_k.s_k - h^3/2 omega_l n_k.t_l [l<k]
               - h^3 omega_l n_k^T S_max(k,l) t_l - h n_k.E_l [l>k].
        Needs fx, fy from ``drag`` at the same omega."""
        h2 = h * h
        h3 = h2 * h
        vx = u1x
        vy = u1y
        for i in range(n):
            c = cs[i, r]
            s = sn[i, r]
            vt[i, r] = vx * c + vy * s
            vn[i, r] = -vx * s + vy * c
            vx = vx - h * om[i, r] * s
            vy = vy + h * om[i, r] * c
        ax = S(0.0)
        ay = S(0.0)
        for j in range(n):
            k = n - 1 - j
            fsx[k, r] = ax
            fsy[k, r] = ay
            ax = ax + fx[k, r]
            ay = ay + fy[k, r]
        axx = S(0.0)   # running suffix sums of n_i n_i^T over i > m
        axy = S(0.0)
        ayy = S(0.0)
        g1 = one - gam
        for j in range(n):
            m = n - 1 - j
            cnt = S(n - 1 - m)
            sxx = gam * cnt + g1 * axx
            sxy = g1 * axy
            syy = gam * cnt + g1 * ayy
            nmx = -sn[m, r]
            nmy = cs[m, r]
            tmx = cs[m, r]
            tmy = sn[m, r]
            wm = om[m, r]
            # S_m t_m and E_m
            stmx = sxx * tmx + sxy * tmy
            stmy = sxy * tmx + syy * tmy
            emx = h * g1 * (tmx * vn[m, r] + nmx * vt[m, r]) + half * h2 * wm * tmx
            emy = h * g1 * (tmy * vn[m, r] + nmy * vt[m, r]) + half * h2 * wm * tmy
            for l in range(m + 1):
                nlx = -sn[l, r]
                nly = cs[l, r]
                rv = drag_entry(nmx, nmy, nlx, nly, sxx, sxy, syy, l == m)
                if l == m:
                    dmm = -half * h2 * vt[m, r] + h * (tmx * fsx[m, r] + tmy * fsy[m, r]) \
                        - h3 * wm * (nmx * stmx + nmy * stmy)
                    jac[m, m, r] = c0 * h3 * rv + dmm
                else:
                    tlx = cs[l, r]
                    tly = sn[l, r]
                    wl = om[l, r]
                    # k = m > l: n_m.t_l and n_m^T S_m t_l
                    dml = -half * h3 * wl * (nmx * tlx + nmy * tly) \
                        - h3 * wl * (nmx * (sxx * tlx + sxy * tly) + nmy * (sxy * tlx + syy * tly))
                    # k = l < m: n_l^T S_m t_m and n_l.E_m
                    dlm = -h3 * wm * (nlx * stmx + nly * stmy) - h * (nlx * emx + nly * emy)
                    jac[m, l, r] = c0 * h3 * rv + dml
                    jac[l, m, r] = c0 * h3 * rv + dlm
            axx = axx + nmx * nmx
            axy = axy + nmx * nmy
            ayy = ayy + nmy * nmy

    @wp.func
    def elastic_grad(th: wp.array2d(dtype=S), cc: S, k: int, r: int):
        """dE/dtheta_k for E = sum (theta_j - theta_{j-1})^2 / (2h) + C theta_1^2 / 2."""
        g = S(0.0)
        if k > 0:
            g = g + (th[k, r] - th[k - 1, r]) / h
        if k < n - 1:
            g = g - (th[k + 1, r] - th[k, r]) / h
        if wp.static(CLAMP):
            if k == 0:
                g = g + cc * th[0, r]
        return g

    @wp.func
    def add_stiffness(kel: S, cc: S, lx: S, ly: S, cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                      jac: wp.array3d(dtype=S), r: int):
        """Adds kel * (elastic Hessian), -lam . d^2 g/d theta^2 and the +-G blocks to jac."""
        kh = kel / h
        for k in range(n):
            d = h * (lx * cs[k, r] + ly * sn[k, r])
            if k > 0:
                d = d + kh
                jac[k, k - 1, r] = jac[k, k - 1, r] - kh
            if k < n - 1:
                d = d + kh
                jac[k, k + 1, r] = jac[k, k + 1, r] - kh
            if wp.static(CLAMP):
                if k == 0:
                    d = d + kel * cc
            jac[k, k, r] = jac[k, k, r] + d
            gx = -h * sn[k, r]
            gy = h * cs[k, r]
            jac[k, n, r] = -gx
            jac[k, n + 1, r] = -gy
            jac[n, k, r] = gx
            jac[n + 1, k, r] = gy
        jac[n, n, r] = zero
        jac[n, n + 1, r] = zero
        jac[n + 1, n, r] = zero
        jac[n + 1, n + 1, r] = zero

    @wp.func
    def lu_factor(jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int), r: int):
        """In-place LU with partial pivoting of jac[:M, :M]; returns False on a zero pivot."""
        ok = bool(True)
        for k in range(M):
            p = int(k)
            best = wp.abs(jac[k, k, r])
            for i in range(k + 1, M):
                v = wp.abs(jac[i, k, r])
                if v > best:
                    best = v
                    p = i
            piv[k, r] = p
            if best == zero:
                ok = False
            else:
                if p != k:
                    for j in range(M):
                        tmp = jac[k, j, r]
                        jac[k, j, r] = jac[p, j, r]
                        jac[p, j, r] = tmp
                inv = one / jac[k, k, r]
                for i in range(k + 1, M):
                    f = jac[i, k, r] * inv
                    jac[i, k, r] = f
                    if f != zero:
                        for j in range(k + 1, M):
                            jac[i, j, r] = jac[i, j, r] - f * jac[k, j, r]
        return ok

    @wp.func
    def lu_solve(jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int), x: wp.array2d(dtype=S), r: int):
        for k in range(M):
            p = piv[k, r]
            if p != k:
                tmp = x[k, r]
                x[k, r] = x[p, r]
                x[p, r] = tmp
        for i in range(M):
            acc = x[i, r]
            for j in range(i):
                acc = acc - jac[i, j, r] * x[j, r]
            x[i, r] = acc
        for ii in range(M):
            i = M - 1 - ii
            acc = x[i, r]
            for j in range(i + 1, M):
                acc = acc - jac[i, j, r] * x[j, r]
            x[i, r] = acc / jac[i, i, r]

    @wp.func
    def constraint(cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), th: wp.array2d(dtype=S), r: int):
        """(shortening h sum 2 sin^2(theta/2), lateral offset h sum sin theta)."""
        sx = S(0.0)
        sy = S(0.0)
        for i in range(n):
            q = wp.sin(half * th[i, r])
            sx = sx + two * q * q
            sy = sy + sn[i, r]
        return V2(h * sx, h * sy)

    @wp.func
    def rate_solve(th: wp.array2d(dtype=S), bu: S, a: S, cc: S, gam: S,
                   om: wp.array2d(dtype=S), cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                   fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S), tq: wp.array2d(dtype=S),
                   res: wp.array2d(dtype=S), x: wp.array2d(dtype=S),
                   jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int), r: int):
        """Instantaneous solve at state theta: om <- d theta/dt, returns (f0x, f0y, fNx, fNy, ok).

        [R, -G^T; G, 0] [omega; lam] = [-R_x u1 - grad E; (-2 Bu, 0)], one step of iterative
        refinement with the residual evaluated by the O(N) drag recursion."""
        u1x = (one - a) * bu
        trig(th, cs, sn, r)
        drag_matrix(one, gam, cs, sn, jac, r)
        add_stiffness(zero, zero, zero, zero, cs, sn, jac, r)
        ok = lu_factor(jac, piv, r)
        lx = S(0.0)
        ly = S(0.0)
        for k in range(n):
            om[k, r] = zero
        for sweep in range(2):
            # residual of the current (omega, lam)
            drag(om, u1x, zero, gam, cs, sn, fx, fy, tq, res, r)
            for k in range(n):
                x[k, r] = -(res[k, r] + elastic_grad(th, cc, k, r) - h * (-sn[k, r] * lx + cs[k, r] * ly))
            gxo = S(0.0)
            gyo = S(0.0)
            for k in range(n):
                gxo = gxo - h * sn[k, r] * om[k, r]
                gyo = gyo + h * cs[k, r] * om[k, r]
            x[n, r] = -(gxo + two * bu)
            x[n + 1, r] = -gyo
            if ok:
                lu_solve(jac, piv, x, r)
            for k in range(n):
                om[k, r] = om[k, r] + x[k, r]
            lx = lx + x[n, r]
            ly = ly + x[n + 1, r]
        fs = drag(om, u1x, zero, gam, cs, sn, fx, fy, tq, res, r)
        return V4(-fs[0] - lx, -fs[1] - ly, lx, ly), ok

    @wp.kernel
    def init(th: wp.array2d(dtype=S), bu: wp.array(dtype=S), a: wp.array(dtype=S), cc: wp.array(dtype=S),
             gam: wp.array(dtype=S), lam: wp.array3d(dtype=S), g0: wp.array2d(dtype=S),
             hist: wp.array3d(dtype=S), status: wp.array(dtype=int),
             om: wp.array2d(dtype=S), cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
             fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S), tq: wp.array2d(dtype=S),
             res: wp.array2d(dtype=S), x: wp.array2d(dtype=S),
             jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int)):
        """History slot 0 <- theta(0), lam <- contact force at t = 0, g0 <- constraint at t = 0."""
        r = wp.tid()
        f, ok = rate_solve(th, bu[r], a[r], cc[r], gam[r], om, cs, sn, fx, fy, tq, res, x, jac, piv, r)
        for i in range(n):
            hist[0, i, r] = th[i, r]
        for j in range(H):
            lam[j, 0, r] = f[2]
            lam[j, 1, r] = f[3]
        gv = constraint(cs, sn, th, r)
        g0[0, r] = gv[0]
        g0[1, r] = gv[1]
        status[r] = OK
        if not ok:
            status[r] = SINGULAR

    @wp.kernel
    def advance(step_begin: int, step_end: int, tau: wp.array(dtype=S),
                cder: wp.array2d(dtype=S), cpred: wp.array2d(dtype=S), order: wp.array(dtype=int),
                bu: wp.array(dtype=S), a: wp.array(dtype=S), cc: wp.array(dtype=S), gam: wp.array(dtype=S),
                tfin: wp.array(dtype=S), g0: wp.array2d(dtype=S), max_newton: int, newton_rtol: S, newton_keep: S,
                th: wp.array2d(dtype=S), hist: wp.array3d(dtype=S), lam: wp.array3d(dtype=S),
                status: wp.array(dtype=int), iters: wp.array(dtype=int),
                om: wp.array2d(dtype=S), bvec: wp.array2d(dtype=S), cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S), tq: wp.array2d(dtype=S),
                dfx: wp.array2d(dtype=S), dfy: wp.array2d(dtype=S), dtq: wp.array2d(dtype=S),
                res: wp.array2d(dtype=S), x: wp.array2d(dtype=S),
                jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int)):
        """Advance every live run from grid point step_begin to step_end (BDF-k + Newton).

        Step s goes from tau[s] to tau[s+1]; cder[s, j] are the BDF derivative weights on
        (theta_{s+1}, theta_s, theta_{s-1}, ...) in tau units, cpred[s, j] the predictor weights on
        (theta_s, theta_{s-1}, ...), order[s] the number of history points used by cpred."""
        r = wp.tid()
        if status[r] != OK:
            return
        T = tfin[r]
        b = bu[r]
        gm = gam[r]
        ccr = cc[r]
        u1x = (one - a[r]) * b
        for s in range(step_begin, step_end):
            k = order[s]
            c0 = cder[s, 0] / T
            # predictor and the history part of the derivative
            for i in range(n):
                p = S(0.0)
                q = S(0.0)
                for j in range(k):
                    slot = (s - j) % H
                    p = p + cpred[s, j] * hist[slot, i, r]
                    q = q + cder[s, j + 1] * hist[slot, i, r]
                th[i, r] = p
                bvec[i, r] = q / T
            # contact force: extrapolate on the same weights
            lx = S(0.0)
            ly = S(0.0)
            for j in range(k):
                slot = (s - j) % H
                lx = lx + cpred[s, j] * lam[slot, 0, r]
                ly = ly + cpred[s, j] * lam[slot, 1, r]
            tx = g0[0, r] + two * b * T * tau[s + 1]
            ty = g0[1, r]
            converged = bool(False)
            it = int(0)
            dprev = S(0.0)
            rate = S(1.0)
            while it < max_newton and not converged:
                trig(th, cs, sn, r)
                for i in range(n):
                    om[i, r] = c0 * th[i, r] + bvec[i, r]
                drag(om, u1x, zero, gm, cs, sn, fx, fy, tq, res, r)
                for i in range(n):
                    x[i, r] = -(res[i, r] + elastic_grad(th, ccr, i, r) - h * (-sn[i, r] * lx + cs[i, r] * ly))
                gv = constraint(cs, sn, th, r)
                x[n, r] = gv[0] - tx          # x_{N+1} - x_1 = 1 - shortening: residual sign as G
                x[n + 1, r] = -(gv[1] - ty)
                # simplified Newton: keep the step's factors while the corrections contract fast
                # enough (carrying them to the next step was measured slower: more iterations)
                if it == 0 or rate > newton_keep or not wp.static(REUSE):
                    if wp.static(CLOSED_D):
                        drag_jacobian(c0, gm, om, u1x, zero, cs, sn, fx, fy, dfx, dfy, tq, dtq, jac, r)
                    else:
                        drag_matrix(c0, gm, cs, sn, jac, r)
                        for l in range(n):
                            drag_dtheta(om, u1x, zero, gm, l, cs, sn, fx, fy, dfx, dfy, dtq, jac, r)
                    add_stiffness(one, ccr, lx, ly, cs, sn, jac, r)
                    if not lu_factor(jac, piv, r):
                        status[r] = SINGULAR
                        return
                lu_solve(jac, piv, x, r)
                dmax = S(0.0)
                tmax = S(tiny)
                dsum = S(0.0)          # NaN-propagating (wp.max drops a NaN operand)
                for i in range(n):
                    th[i, r] = th[i, r] + x[i, r]
                    dmax = wp.max(dmax, wp.abs(x[i, r]))
                    tmax = wp.max(tmax, wp.abs(th[i, r]))
                    dsum = dsum + x[i, r]
                lx = lx + x[n, r]
                ly = ly + x[n + 1, r]
                it = it + 1
                if it > 1:
                    rate = dmax / wp.max(dprev, S(tiny))
                dprev = dmax
                if dmax <= newton_rtol * tmax:
                    converged = True
                dsum = dsum + x[n, r] + x[n + 1, r]
                if not wp.isfinite(dsum) or not wp.isfinite(lx) or not wp.isfinite(ly):
                    status[r] = NONFINITE
                    return
            iters[r] = wp.max(iters[r], it)
            if not converged:
                status[r] = NEWTON
                return
            slot = (s + 1) % H
            for i in range(n):
                hist[slot, i, r] = th[i, r]
            lam[slot, 0, r] = lx
            lam[slot, 1, r] = ly

    @wp.kernel
    def record(step: int, slot_out: int, tau: wp.array(dtype=S), bu: wp.array(dtype=S), a: wp.array(dtype=S),
               cc: wp.array(dtype=S), gam: wp.array(dtype=S), tfin: wp.array(dtype=S), x1: wp.array2d(dtype=S),
               hist: wp.array3d(dtype=S), status: wp.array(dtype=int),
               q_out: wp.array3d(dtype=S), f_out: wp.array3d(dtype=S),
               th: wp.array2d(dtype=S), om: wp.array2d(dtype=S), cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
               fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S), tq: wp.array2d(dtype=S),
               res: wp.array2d(dtype=S), x: wp.array2d(dtype=S),
               jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int)):
        """q_out[r, slot_out] <- (x_1, y_1, theta_1, alpha_2..alpha_N) at grid point ``step``; f_out <- forces."""
        r = wp.tid()
        if status[r] != OK:
            nan = S(wp.nan)
            for i in range(M):
                q_out[r, slot_out, i] = nan
            for i in range(4):
                f_out[r, slot_out, i] = nan
            return
        slot = step % H
        for i in range(n):
            th[i, r] = hist[slot, i, r]
        t = tfin[r] * tau[step]
        q_out[r, slot_out, 0] = x1[0, r] + (one - a[r]) * bu[r] * t
        q_out[r, slot_out, 1] = x1[1, r]
        q_out[r, slot_out, 2] = th[0, r]
        for i in range(1, n):
            q_out[r, slot_out, i + 2] = th[i, r] - th[i - 1, r]
        f, ok = rate_solve(th, bu[r], a[r], cc[r], gam[r], om, cs, sn, fx, fy, tq, res, x, jac, piv, r)
        for i in range(4):
            if ok:
                f_out[r, slot_out, i] = f[i]
            else:                          # singular rate system at this state: no force to report
                f_out[r, slot_out, i] = S(wp.nan)

    class Kernels:
        pass

    k = Kernels()
    k.init, k.advance, k.record, k.scalar, k.n = init, advance, record, S, n
    return k
