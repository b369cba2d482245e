"""The rate solve of the fused chain variants (the global fused kernel and the on-chip kernel):
at the state of a record or of the batch's start, the rates omega and the distal force lam of the
system [R, -G^T; G, 0] [omega; lam] = [-R_x u1 - grad E; (-2 Bu, 0)], in four passes over the links
with the chain's elimination (``chain._elimination``) and one step of iterative refinement; the
same factorisation and refinement as ``newton.rate_solve``, which the unfused kernels take.

``make_rate_sweep(ctx, el, drag=, flow=, torques=)`` returns ``rate_sweep``.
"""
import warp as wp


def make_rate_sweep(ctx, el, *, drag, flow, torques):
    """``rate_sweep``: the driven chain's rate solve (the records' end forces, lam's start) in four
    passes (the fused variants)."""
    S, V2, V4, n, h, half, third, zero, one, two = ctx.consts()
    MOD, FREE, FLOW, tiny = ctx.module, ctx.sw.free, ctx.sw.flow, ctx.tiny
    rel_tn, link_flow, fused_segment = flow.rel_tn, flow.link_jacobian, drag.fused_segment
    stiffness, coupling, torque_fused = torques.stiffness, torques.coupling, torques.torque_fused

    Chain, chain_start, eliminate, link_weights = el.Chain, el.chain_start, el.eliminate, el.link_weights
    eliminate_link, chain_finish = el.eliminate_link, el.chain_finish

    @wp.func(module=MOD)
    def rate_sweep(th: wp.array2d(dtype=S), bu: S, u1x: S, cc: S, gam: S, cf: wp.array3d(dtype=S),
                   x: wp.array2d(dtype=S), om: wp.array2d(dtype=S), cs: wp.array2d(dtype=S),
                   sn: wp.array2d(dtype=S), r: int):
        """``newton.rate_solve`` of the driven chain (the fused sweep's physics: no flow, noise or
        free ends) in four passes over the links instead of ~12: the rate system
        [R, -G^T; G, 0] [omega; lam] = [-R_x u1 - grad E; (-2 Bu, 0)] at theta = th, factored and
        solved from omega = 0, lam = 0 with one step of iterative refinement, as rate_solve.
        Backward: cos / sin theta (into cs, sn), the residual at omega = 0 (node velocities all u1),
        the elimination (``eliminate``: the same factors as ``chain_factor``) and the back
        substitution.  Forward: omega (into om) and its constraint sums.  Backward: the residual at
        (omega, lam), drag rebuilt from the tip velocity (``fused_segment``), back substitution with
        the stored factors.  Forward: the corrected omega and the total drag force.  The factors
        idd, s0, s1, ux, uy, gvx, gvy, q0, q1 go to cf[0:10, k] (the rates have no elastic coupling:
        s2 = ku = 0; w = h n_k from cs, sn).  Same numbers as rate_solve to round-off (sums taken
        in another order).  Returns ((f0x, f0y, fNx, fNy), ok), as rate_solve."""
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
            vx, vy, vt, vn, fx, fy, m = fused_segment(u1x, zero, zero, c, s, gam)
            xk = m + h * (-s * qx + c * qy) - torque_fused(k, tk, tprev, tnext, cc)
            st = eliminate(st, k, c, s, zero, zero, zero, zero, zero, one, zero, zero, zero, gam, gf)
            cf[0, k, r] = st.idd
            cf[1, k, r] = st.s0
            cf[2, k, r] = st.s1
            cf[4, k, r] = st.ux
            cf[5, k, r] = st.uy
            cf[6, k, r] = st.gvx
            cf[7, k, r] = st.gvy
            cf[8, k, r] = st.q0
            cf[9, k, r] = st.q1
            ps = (xk - h * s * phx + h * c * phy) * st.idd
            phx = phx + st.ux * ps
            phy = phy + st.uy * ps
            gx = gx + st.gvx * ps
            gy = gy + st.gvy * ps
            x[k, r] = ps
            qx = qx + fx
            qy = qy + fy
            tnext = tk
            tk = tprev
        ok = st.ok == 1 and st.c00 * st.c11 - st.c01 * st.c10 != zero
        c00 = st.c00
        c01 = st.c01
        c10 = st.c10
        c11 = st.c11
        det = c00 * c11 - c01 * c10
        bx = -two * bu - gx
        by = -gy
        lx = (c11 * bx - c01 * by) / det
        ly = (c00 * by - c10 * bx) / det
        gxo = S(0.0)                   # G omega: the tip's velocity relative to the proximal end
        gyo = S(0.0)
        for k in range(n):
            wx = -h * sn[k, r]
            wy = h * cs[k, r]
            e = cf[1, k, r] * gxo + cf[2, k, r] * gyo + x[k, r] + cf[8, k, r] * lx + cf[9, k, r] * ly
            gxo = gxo + wx * e
            gyo = gyo + wy * e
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
            vx, vy, vt, vn, fx, fy, m = fused_segment(vx, vy, om[k, r], c, s, gam)
            xk = m + h * (-s * qx + c * qy) - torque_fused(k, tk, tprev, tnext, cc)
            ps = (xk - h * s * phx + h * c * phy) * cf[0, k, r]
            phx = phx + cf[4, k, r] * ps
            phy = phy + cf[5, k, r] * ps
            gx = gx + cf[6, k, r] * ps
            gy = gy + cf[7, k, r] * ps
            x[k, r] = ps
            qx = qx + fx
            qy = qy + fy
            tnext = tk
            tk = tprev
        bx = -(gxo + two * bu) - gx
        by = -gyo - gy
        dlx = (c11 * bx - c01 * by) / det
        dly = (c00 * by - c10 * bx) / det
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
            e = cf[1, k, r] * dvx + cf[2, k, r] * dvy + x[k, r] + cf[8, k, r] * dlx + cf[9, k, r] * dly
            dvx = dvx + wx * e
            dvy = dvy + wy * e
            w = om[k, r] + e
            vx = vx + wx * w           # node k+1, from which fused_segment takes link k's drag
            vy = vy + wy * w
            vk, vk2, vt, vn, fx, fy, m = fused_segment(vx, vy, w, c, s, gam)
            fsx = fsx + fx
            fsy = fsy + fy
        return V4(-fsx - lx, -fsy - ly, lx, ly), ok

    return rate_sweep
