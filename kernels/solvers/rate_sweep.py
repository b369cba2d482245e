"""The rate solve of the fused chain variants (the global fused kernel and the on-chip kernel):
at the state of a record or of the batch's start, the rates omega and the distal force lam of the
system [R, -G^T; G, 0] [omega; lam] = [-R_x u1 - grad E; (-2 Bu, 0)], in four passes over the links
with the chain's elimination and sweeps (``chain._elimination``, ``sweeps``, the rate system's:
no elastic coupling) and one step of iterative refinement; the same factorisation and refinement
as ``records.rate_solve``, which the unfused kernels take.

``make_rate_sweep(ctx, el, fu, drag=)`` returns ``rate_sweep``.
"""
import warp as wp

from .layout import GlobalFactors as F


def make_rate_sweep(ctx, el, fu, *, drag):
    """``rate_sweep``: the driven chain's rate solve (the records' end forces, lam's start) in four
    passes (the fused variants).  el: ``chain._elimination``; fu: ``chain._fused``."""
    S, V2, V4, n, h, half, third, zero, one, two = ctx.consts()
    MOD = ctx.module
    fused_segment, link_residual = drag.fused_segment, fu.link_residual
    chain_start, eliminate = el.chain_start, el.eliminate
    back_link, forward_link, end_solve = el.rate_sweeps.back_link, el.rate_sweeps.forward_link, \
        el.rate_sweeps.end_solve

    @wp.func(module=MOD)
    def rate_sweep(th: wp.array2d(dtype=S), bu: S, u1x: S, cc: S, gam: S, cf: wp.array3d(dtype=S),
                   x: wp.array2d(dtype=S), om: wp.array2d(dtype=S), cs: wp.array2d(dtype=S),
                   sn: wp.array2d(dtype=S), r: int):
        """``records.rate_solve`` of the driven chain (the fused sweep's physics: no flow, noise or
        free ends) in four passes over the links instead of ~12: the rate system
        [R, -G^T; G, 0] [omega; lam] = [-R_x u1 - grad E; (-2 Bu, 0)] at theta = th, factored and
        solved from omega = 0, lam = 0 with one step of iterative refinement, as rate_solve.
        Backward: cos / sin theta (into cs, sn), the residual at omega = 0 (node velocities all u1),
        the elimination (``eliminate``: the same factors as ``chain_factor``) and the backward sweep.
        Forward: omega (into om) and its constraint sums.  Backward: the residual at (omega, lam),
        drag rebuilt from the tip velocity (``link_residual``), the backward sweep with the stored
        factors.  Forward: the corrected omega and the total drag force.  The factors go to cf as
        ``layout.GlobalFactors`` says for the rate system (w = h n_k from cs, sn).  Same numbers as
        rate_solve to round-off (sums taken in another order).  Returns ((f0x, f0y, fNx, fNy), ok),
        as rate_solve."""
        gf = V4(zero, zero, zero, zero)
        st = chain_start()
        qx = S(0.0)                    # distal drag force sums (lam = 0 in the first solve)
        qy = S(0.0)
        ps = S(0.0)
        phx = S(0.0)
        phy = S(0.0)
        gx = S(0.0)
        gy = S(0.0)
        tk = th[n - 1, r]
        tnext = S(0.0)
        for j in range(n):
            k = n - 1 - j
            c = wp.cos(tk)
            s = wp.sin(tk)
            cs[k, r] = c
            sn[k, r] = s
            tprev = S(0.0)
            if k > 0:
                tprev = th[k - 1, r]
            # omega = 0: every node moves at (u1x, 0)
            vx, vy, vt, vn, fx, fy, xk = link_residual(k, tk, tprev, tnext, u1x, zero, zero, c, s, qx, qy, cc, gam)
            st = eliminate(st, k, c, s, zero, zero, zero, zero, zero, one, zero, zero, zero, gam, gf)
            cf[F.IDD, k, r] = st.idd
            cf[F.S0, k, r] = st.s0
            cf[F.S1, k, r] = st.s1
            cf[F.UX, k, r] = st.ux
            cf[F.UY, k, r] = st.uy
            cf[F.GVX, k, r] = st.gvx
            cf[F.GVY, k, r] = st.gvy
            cf[F.Q0, k, r] = st.q0
            cf[F.Q1, k, r] = st.q1
            ps, phx, phy, gx, gy = back_link(ps, phx, phy, gx, gy, xk, zero, c, s, st.idd, st.ux, st.uy, st.gvx,
                                             st.gvy)
            x[k, r] = ps
            qx = qx + fx
            qy = qy + fy
            tnext = tk
            tk = tprev
        ok = st.ok == 1 and st.c00 * st.c11 - st.c01 * st.c10 != zero
        lx, ly = end_solve(st.c00, st.c01, st.c10, st.c11, -two * bu - gx, -gy)
        gxo = S(0.0)                   # G omega: the tip's velocity relative to the proximal end
        gyo = S(0.0)
        for k in range(n):
            e, gxo, gyo = forward_link(gxo, gyo, zero, x[k, r], cf[F.S0, k, r], cf[F.S1, k, r], zero,
                                       cf[F.Q0, k, r], cf[F.Q1, k, r], lx, ly, -h * sn[k, r], h * cs[k, r])
            om[k, r] = e
        # refinement: the residual at (omega, lam), node velocities rebuilt from the tip
        vx = u1x + gxo
        vy = gyo
        qx = lx
        qy = ly
        ps = S(0.0)
        phx = S(0.0)
        phy = S(0.0)
        gx = S(0.0)
        gy = S(0.0)
        tk = th[n - 1, r]
        tnext = S(0.0)
        for j in range(n):
            k = n - 1 - j
            c = cs[k, r]
            s = sn[k, r]
            tprev = S(0.0)
            if k > 0:
                tprev = th[k - 1, r]
            vx, vy, vt, vn, fx, fy, xk = link_residual(k, tk, tprev, tnext, vx, vy, om[k, r], c, s, qx, qy, cc, gam)
            ps, phx, phy, gx, gy = back_link(ps, phx, phy, gx, gy, xk, zero, c, s, cf[F.IDD, k, r],
                                             cf[F.UX, k, r], cf[F.UY, k, r], cf[F.GVX, k, r], cf[F.GVY, k, r])
            x[k, r] = ps
            qx = qx + fx
            qy = qy + fy
            tnext = tk
            tk = tprev
        dlx, dly = end_solve(st.c00, st.c01, st.c10, st.c11, -(gxo + two * bu) - gx, -gyo - gy)
        lx = lx + dlx
        ly = ly + dly
        dvx = S(0.0)
        dvy = S(0.0)
        vx = u1x                       # the total drag force at the corrected omega, from the proximal end
        vy = S(0.0)
        fsx = S(0.0)
        fsy = S(0.0)
        for k in range(n):
            c = cs[k, r]
            s = sn[k, r]
            wx = -h * s
            wy = h * c
            e, dvx, dvy = forward_link(dvx, dvy, zero, x[k, r], cf[F.S0, k, r], cf[F.S1, k, r], zero,
                                       cf[F.Q0, k, r], cf[F.Q1, k, r], dlx, dly, wx, wy)
            w = om[k, r] + e
            vx = vx + wx * w           # node k+1, from which fused_segment takes link k's drag
            vy = vy + wy * w
            vk, vk2, vt, vn, fx, fy, m = fused_segment(vx, vy, w, c, s, gam)
            fsx = fsx + fx
            fsy = fsy + fy
        return V4(-fsx - lx, -fsy - ly, lx, ly), ok

    return rate_sweep
