"""RFT drag of rigid segments (always on): segment i moving at node velocity v_i and angular rate
omega_i feels F_i = -h [gam (v_i.t_i) t_i + (v_i.n_i) n_i] - (h^2/2) omega_i n_i and the moment
tau_i = -(h^2/2) (v_i.n_i) - (h^3/3) omega_i about x_i (eta_perp = 1, gam = eta_par / eta_perp).

``make_drag(ctx, flow)`` gives the generalised drag conjugate to theta_k, (R omega + R_x u_1)_k
(``drag``, O(N) recursion over the links; with the flow term, on the velocity relative to the
flow), the drag matrix R (``drag_matrix``, closed form), its derivative at fixed omega
(``drag_jacobian``, closed form O(N^2); ``drag_dtheta``, one column by a tangent pass: the
reference), and one link of the fused sweeps (``fused_segment``).  Arrays are [component, run]
(r: the run); cs, sn: (N, runs) cos, sin theta.
"""
from types import SimpleNamespace

import warp as wp


def make_drag(ctx, flow):
    """flow: the namespace of ``flow.make_flow`` (relative velocity and its extra segment terms)."""
    S, V2, V4, n, h, half, third, zero, one, two = ctx.consts()
    MOD, FLOW = ctx.module, ctx.sw.flow
    rel_tn, segment_flow = flow.rel_tn, flow.segment_drag

    @wp.func(module=MOD)
    def drag(om: wp.array2d(dtype=S), u1x: S, u1y: S, gam: S,
             cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
             fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S), tq: wp.array2d(dtype=S),
             out: wp.array2d(dtype=S), px: S, py: S, gf: V4, r: int):
        """out[k] = (R omega + R_x u1)_k, the drag resistance conjugate to theta_k; returns sum F_i.

        With the flow effect the drag acts on the velocity relative to u = G x (gf = G row-major,
        (px, py) = x_1): W_i = V_i - G x_i at node i, and along segment i the relative velocity
        W_i + s (omega_i n_i - G t_i) adds h^2/2 D G t to F_i and h^3/3 n.G t to its moment."""
        vx = u1x
        vy = u1y
        qx = px
        qy = py
        for i in range(n):
            c = cs[i, r]
            s = sn[i, r]
            rv = rel_tn(vx, vy, qx, qy, c, s, gf)
            vt = rv[0]
            vn = rv[1]
            w = om[i, r]
            fx[i, r] = -h * (gam * vt * c - vn * s) + half * h * h * w * s
            fy[i, r] = -h * (gam * vt * s + vn * c) - half * h * h * w * c
            tq[i, r] = -half * h * h * vn - third * h * h * h * w
            if wp.static(FLOW):
                dfx, dfy, dtq = segment_flow(c, s, gam, gf)
                fx[i, r] = fx[i, r] + dfx
                fy[i, r] = fy[i, r] + dfy
                tq[i, r] = tq[i, r] + dtq
                qx = qx + h * c
                qy = qy + h * s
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

    @wp.func(module=MOD)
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

    @wp.func(module=MOD)
    def drag_entry(nmx: S, nmy: S, nlx: S, nly: S, sxx: S, sxy: S, syy: S, diagonal: bool):
        """R_ml / h^3 = n_m^T S_m n_l + (1/3 if m == l else n_m.n_l / 2), for l <= m."""
        val = nmx * (sxx * nlx + sxy * nly) + nmy * (sxy * nlx + syy * nly)
        if diagonal:
            val = val + third
        else:
            val = val + half * (nmx * nlx + nmy * nly)
        return val

    @wp.func(module=MOD)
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

    @wp.func(module=MOD)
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

    @wp.func(module=MOD, inline=True)
    def fused_segment(vx: S, vy: S, w: S, c: S, sv: S, gam: S):
        """One link of the fused sweeps, walking from the tip: (vx, vy), the velocity of node k+1,
        becomes that of node k (V_k = V_{k+1} - h omega_k n_k); returns it, the (t, n) components
        vt, vn, the drag force (fx, fy) of the segment and its moment m about node k."""
        h2 = h * h
        vx = vx + h * w * sv
        vy = vy - h * w * c
        vt = vx * c + vy * sv
        vn = -vx * sv + vy * c
        fx = -h * (gam * vt * c - vn * sv) + half * h2 * w * sv
        fy = -h * (gam * vt * sv + vn * c) - half * h2 * w * c
        m = -half * h2 * vn - third * h2 * h * w
        return vx, vy, vt, vn, fx, fy, m

    return SimpleNamespace(drag=drag, drag_dtheta=drag_dtheta, drag_entry=drag_entry, drag_matrix=drag_matrix,
                           drag_jacobian=drag_jacobian, fused_segment=fused_segment)
