"""Chain solver: the step matrix [c0 R + dcoef D + kel K + geometric, -G^T; G, 0] factored in O(N)
by eliminating the filament link by link from the distal end (``chain_factor``: 16 x N numbers per
run), solved in two sweeps (``chain_solve``); and the fused Newton iteration of the chain
(``newton_sweep``: three passes over the links, the same matrix and residual summed in another
order).  No pivoting: the pivots are those of the (SPD at small steps) drag + elastic part.  Local
terms only: an effect coupling distant links (steric contact) needs the dense solver.  The factors
are stored as ``layout.GlobalFactors`` says; both sweeps are ``sweeps.py``'s.

``make_solver(ctx, drag=, flow=, torques=, forces=)`` returns the solver interface (``factor_rates``,
``factor_step``, ``solve``: the same as ``dense_lu``'s) plus the fused iteration and the elimination
pieces the on-chip kernel reuses (``Chain``, ``chain_start``, ``eliminate``, ``link_weights``,
``fused_link``, ``tip_link``, the sweeps).
"""
from types import SimpleNamespace

import warp as wp

from .layout import GlobalFactors as F
from .rate_sweep import make_rate_sweep
from .sweeps import make_sweeps


def factor_shape(n: int) -> tuple:
    """Per-run factor storage (without the run axis): 15 numbers per link and the complement
    (``layout.GlobalFactors``)."""
    return (F.ROWS, max(n, 8))

def _elimination(ctx, *, flow, torques):
    """The distal-end elimination of one link (``eliminate``, its ``Chain`` state, ``chain_start``,
    ``link_weights``, ``eliminate_link``, ``chain_finish``) and the sweeps (``sweeps.make_sweeps``: of
    the step matrix, ``sweeps``, and of the rate system, ``rate_sweeps``): shared by every chain
    variant."""
    S, V2, V4, n, h, half, third, zero, one, two = ctx.consts()
    MOD, FREE, FLOW = ctx.module, ctx.sw.free, ctx.sw.flow
    link_flow, stiffness, coupling = flow.link_jacobian, torques.stiffness, torques.coupling


    @wp.struct(None, module=MOD)
    class Chain:
        """Running state of the distal-end elimination (``eliminate_link``) and the last link's
        pivot inverse and coupling numbers (idd, ux, uy, gvx, gvy)."""
        p00: S
        p01: S
        p02: S
        p10: S
        p11: S
        p12: S
        s0: S
        s1: S
        s2: S
        g00: S
        g01: S
        g02: S
        g10: S
        g11: S
        g12: S
        f00: S
        f01: S
        f10: S
        f11: S
        q0: S
        q1: S
        c00: S
        c01: S
        c10: S
        c11: S
        idd: S
        ux: S
        uy: S
        gvx: S
        gvy: S
        wx: S
        wy: S
        ok: int

    @wp.func(module=MOD)
    def chain_start():
        """Elimination state beyond the distal end: dQ_N = d lam (free ends: 0)."""
        st = Chain()
        st.f00 = one
        st.f11 = one
        if wp.static(FREE):            # no distal force: dQ_N = 0
            st.f00 = zero
            st.f11 = zero
        st.ok = 1
        return st

    @wp.func(module=MOD, inline=True)
    def link_weights(tx: S, ty: S, w: S, c0: S, dcoef: S):
        """(wx, wy) = h (c0 n_k - dcoef omega_k t_k) of link k with tangent (tx, ty), n_k = (-ty, tx):
        how its angle increment moves the node beyond it in the elimination (flow terms excluded)."""
        return h * (c0 * (-ty) - dcoef * w * tx), h * (c0 * tx - dcoef * w * ty)

    @wp.func(module=MOD)
    def eliminate(st: Chain, k: int, tx: S, ty: S, w: S, vtk: S, vnk: S, qx: S, qy: S,
                  c0: S, dcoef: S, kh: S, kcc: S, gam: S, gf: V4):
        """One link of ``chain_factor``: returns the state for link k-1, whose fields (idd, s0..s2,
        ux, uy, gvx, gvy, q0, q1, wx, wy) are link k's factor numbers (``eliminate_link`` stores
        them).  (tx, ty): its tangent, w its angular rate, (vtk, vnk) the velocity of node k
        relative to the flow in (t, n), (qx, qy) lam plus the drag forces of the links beyond k;
        kh = kel / h, kcc = kel * C."""
        h2 = h * h
        h3 = h2 * h
        g1 = gam - one
        nx = -ty
        ny = tx
        wx, wy = link_weights(tx, ty, w, c0, dcoef)
        ftx = S(0.0)                  # flow: extra local terms of dF_k / d theta_k and d_k
        fty = S(0.0)
        fd = S(0.0)
        if wp.static(FLOW):
            dwx, dwy, ftx1, fty1, fd1 = link_flow(tx, ty, nx, ny, dcoef, gam, gf)
            wx = wx - dwx
            wy = wy - dwy
            ftx = ftx1
            fty = fty1
            fd = fd1
        kd = stiffness(S(0.0), k, kh, kcc)     # elastic (+ clamp) stiffness of link k and its neighbours
        kl, ku = coupling(k, kh)
        psim = st.s0 * wx + st.s1 * wy + st.s2
        pmx = st.p00 * wx + st.p01 * wy + st.p02
        pmy = st.p10 * wx + st.p11 * wy + st.p12
        dk = third * h3 * c0 + dcoef * (-half * h2 * vtk + h * (tx * qx + ty * qy)) + fd
        dd = dk + kd + ku * psim - h * (nx * pmx + ny * pmy)
        cz0 = half * h2 * nx + ku * st.s0 - h * (nx * st.p00 + ny * st.p10)
        cz1 = half * h2 * ny + ku * st.s1 - h * (nx * st.p01 + ny * st.p11)
        if dd == zero:             # a NaN pivot propagates: the caller flags it as non-finite
            st.ok = 0
            dd = one
        idd = one / dd
        s0 = -cz0 * idd
        s1 = -cz1 * idd
        s2 = -kl * idd
        r0 = -ku * st.q0 + h * (nx * st.f00 + ny * st.f10)
        r1 = -ku * st.q1 + h * (nx * st.f01 + ny * st.f11)
        q0 = r0 * idd
        q1 = r1 * idd
        ax = dcoef * (-h * g1 * (vnk * tx + vtk * nx) + half * h2 * w * tx) - half * h2 * c0 * nx
        ay = dcoef * (-h * g1 * (vnk * ty + vtk * ny) + half * h2 * w * ty) - half * h2 * c0 * ny
        ux = pmx + ax + ftx
        uy = pmy + ay + fty
        axx = -h * (gam * tx * tx + nx * nx)
        axy = -h * g1 * tx * ty
        ayy = -h * (gam * ty * ty + ny * ny)
        gvx = h * nx + st.g00 * wx + st.g01 * wy + st.g02
        gvy = h * ny + st.g10 * wx + st.g11 * wy + st.g12
        out = Chain()
        out.p00 = st.p00 + axx + ux * s0
        out.p10 = st.p10 + axy + uy * s0
        out.p01 = st.p01 + axy + ux * s1
        out.p11 = st.p11 + ayy + uy * s1
        out.p02 = ux * s2
        out.p12 = uy * s2
        out.f00 = st.f00 + ux * q0
        out.f01 = st.f01 + ux * q1
        out.f10 = st.f10 + uy * q0
        out.f11 = st.f11 + uy * q1
        out.g00 = st.g00 + gvx * s0
        out.g10 = st.g10 + gvy * s0
        out.g01 = st.g01 + gvx * s1
        out.g11 = st.g11 + gvy * s1
        out.g02 = gvx * s2
        out.g12 = gvy * s2
        out.c00 = st.c00 + gvx * q0
        out.c01 = st.c01 + gvx * q1
        out.c10 = st.c10 + gvy * q0
        out.c11 = st.c11 + gvy * q1
        out.s0 = s0
        out.s1 = s1
        out.s2 = s2
        out.q0 = q0
        out.q1 = q1
        out.idd = idd
        out.ux = ux
        out.uy = uy
        out.gvx = gvx
        out.gvy = gvy
        out.wx = wx
        out.wy = wy
        out.ok = st.ok
        return out

    @wp.func(module=MOD)
    def eliminate_link(st: Chain, k: int, tx: S, ty: S, w: S, vtk: S, vnk: S, qx: S, qy: S,
                       c0: S, dcoef: S, kh: S, kcc: S, gam: S, gf: V4, cf: wp.array3d(dtype=S), r: int):
        """``eliminate`` with link k's factor numbers stored into cf[:, k] (``layout.GlobalFactors``)."""
        out = eliminate(st, k, tx, ty, w, vtk, vnk, qx, qy, c0, dcoef, kh, kcc, gam, gf)
        kl, ku = coupling(k, kh)
        cf[F.IDD, k, r] = out.idd
        cf[F.S0, k, r] = out.s0
        cf[F.S1, k, r] = out.s1
        cf[F.S2, k, r] = out.s2
        cf[F.UX, k, r] = out.ux
        cf[F.UY, k, r] = out.uy
        cf[F.GVX, k, r] = out.gvx
        cf[F.GVY, k, r] = out.gvy
        cf[F.Q0, k, r] = out.q0
        cf[F.Q1, k, r] = out.q1
        cf[F.WX, k, r] = out.wx
        cf[F.WY, k, r] = out.wy
        cf[F.TX, k, r] = tx
        cf[F.TY, k, r] = ty
        cf[F.KU, k, r] = ku
        return out

    @wp.func(module=MOD)
    def chain_finish(st: Chain, c0: S, dcoef: S, gf: V4, cf: wp.array3d(dtype=S), r: int):
        """Stores the 2x2 complement of the eliminated chain in cf[CPL, 0:4] (free ends: of dQ_0 =
        (Phi_0 B) dx_1, B in cf[CPL, 4:8]); returns False on a zero pivot or a singular complement."""
        c00 = st.c00
        c01 = st.c01
        c10 = st.c10
        c11 = st.c11
        if wp.static(FREE):
            b00 = c0 - dcoef * gf[0]
            b01 = -dcoef * gf[1]
            b10 = -dcoef * gf[2]
            b11 = c0 - dcoef * gf[3]
            c00 = st.p00 * b00 + st.p01 * b10
            c01 = st.p00 * b01 + st.p01 * b11
            c10 = st.p10 * b00 + st.p11 * b10
            c11 = st.p10 * b01 + st.p11 * b11
            cf[F.CPL, 4, r] = b00
            cf[F.CPL, 5, r] = b01
            cf[F.CPL, 6, r] = b10
            cf[F.CPL, 7, r] = b11
        cf[F.CPL, 0, r] = c00
        cf[F.CPL, 1, r] = c01
        cf[F.CPL, 2, r] = c10
        cf[F.CPL, 3, r] = c11
        return st.ok == 1 and c00 * c11 - c01 * c10 != zero

    return SimpleNamespace(Chain=Chain, chain_start=chain_start, link_weights=link_weights, eliminate=eliminate,
                           eliminate_link=eliminate_link, chain_finish=chain_finish, sweeps=make_sweeps(ctx),
                           rate_sweeps=make_sweeps(ctx, coupled=False))


def _separate(ctx, el, *, flow):
    """The chain's separate passes: ``chain_factor`` (the factors into the global array cf) and
    ``chain_solve`` (the two sweeps with them), every effect the chain takes."""
    S, V2, V4, n, h, half, third, zero, one, two = ctx.consts()
    MOD, FREE, FLOW, rel_tn = ctx.module, ctx.sw.free, ctx.sw.flow, flow.rel_tn
    chain_start, eliminate_link, chain_finish = el.chain_start, el.eliminate_link, el.chain_finish
    back_link, forward_link, end_solve = el.sweeps.back_link, el.sweeps.forward_link, el.sweeps.end_solve

    @wp.func(module=MOD)
    def chain_factor(c0: S, dcoef: S, kel: S, cc: S, lx: S, ly: S, gam: S, om: wp.array2d(dtype=S),
                     u1x: S, u1y: S, cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                     fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S),
                     vt: wp.array2d(dtype=S), vn: wp.array2d(dtype=S), cf: wp.array3d(dtype=S),
                     px: S, py: S, gf: V4, r: int):
        """O(N) factorisation of the step matrix [c0 R + dcoef D + kel K + geometric, -G^T; G, 0].

        The chain is eliminated from the distal end: with e_k = delta theta_k, dV_k the node-velocity
        increment (dV_1 = 0, dV_{k+1} = dV_k + w_k e_k) and dQ_k the increment of the force carried
        across node k+1 (distal force sums plus lam; dQ_N = d lam), each stage keeps
        e_{k+1} = Psi.(dV_{k+1}, e_k) + psi, dQ_k = Phi (dV_{k+1}, e_k) + phi and the tip displacement
        of the links beyond, so that one scalar pivot per link remains; d lam comes from a 2x2
        Schur complement.  dcoef = 1: exact Newton Jacobian at (theta, omega, lam) (needs fx, fy
        from ``drag``); dcoef = 0, kel = 0, c0 = 1: the rate system [R, -G^T; G, 0].  Stores 15
        numbers per link in cf[:, k] and the 2x2 complement in cf[CPL, 0:4] (``layout.GlobalFactors``).
        No pivoting: the pivots are those of the (SPD at small steps) drag + elastic part; False on a
        zero pivot.
        Free ends: no lam (dQ_N = 0) and dW_1 = B dx_1 with B = c0 I - dcoef G; the complement
        stored is dQ_0 = (Phi_0 B) dx_1 (total force), and B goes to cf[CPL, 4:8].  Flow: node
        velocities are relative to u = G x (w_k and the local terms gain the G terms)."""
        vx = u1x
        vy = u1y
        ppx = px
        ppy = py
        for i in range(n):
            c = cs[i, r]
            s = sn[i, r]
            rv = rel_tn(vx, vy, ppx, ppy, c, s, gf)
            vt[i, r] = rv[0]
            vn[i, r] = rv[1]
            if wp.static(FLOW):
                ppx = ppx + h * c
                ppy = ppy + h * s
            vx = vx - h * om[i, r] * s
            vy = vy + h * om[i, r] * c
        qx = lx
        qy = ly
        st = chain_start()
        for j in range(n):
            k = n - 1 - j
            st = eliminate_link(st, k, cs[k, r], sn[k, r], om[k, r], vt[k, r], vn[k, r], qx, qy, c0, dcoef,
                                kel / h, kel * cc, gam, gf, cf, r)
            qx = qx + fx[k, r]
            qy = qy + fy[k, r]
        return chain_finish(st, c0, dcoef, gf, cf, r)

    @wp.func(module=MOD)
    def chain_solve(cf: wp.array3d(dtype=S), x: wp.array2d(dtype=S), r: int):
        """x <- step matrix^-1 x with the factors of ``chain_factor`` (O(N), the two sweeps of
        ``sweeps``)."""
        phx = S(0.0)
        phy = S(0.0)
        ps = S(0.0)
        gx = S(0.0)
        gy = S(0.0)
        for j in range(n):
            k = n - 1 - j
            ps, phx, phy, gx, gy = back_link(ps, phx, phy, gx, gy, x[k, r], cf[F.KU, k, r], cf[F.TX, k, r],
                                             cf[F.TY, k, r], cf[F.IDD, k, r], cf[F.UX, k, r], cf[F.UY, k, r],
                                             cf[F.GVX, k, r], cf[F.GVY, k, r])
            x[k, r] = ps
        bx = x[n, r] - gx
        by = x[n + 1, r] - gy
        if wp.static(FREE):            # rows n, n+1: total-force balance, unknown dx_1
            bx = x[n, r] - phx
            by = x[n + 1, r] - phy
        dlx, dly = end_solve(cf[F.CPL, 0, r], cf[F.CPL, 1, r], cf[F.CPL, 2, r], cf[F.CPL, 3, r], bx, by)
        dvx = S(0.0)
        dvy = S(0.0)
        if wp.static(FREE):
            dvx = cf[F.CPL, 4, r] * dlx + cf[F.CPL, 5, r] * dly
            dvy = cf[F.CPL, 6, r] * dlx + cf[F.CPL, 7, r] * dly
        ep = S(0.0)
        for k in range(n):
            e, dvx, dvy = forward_link(dvx, dvy, ep, x[k, r], cf[F.S0, k, r], cf[F.S1, k, r], cf[F.S2, k, r],
                                       cf[F.Q0, k, r], cf[F.Q1, k, r], dlx, dly, cf[F.WX, k, r], cf[F.WY, k, r])
            x[k, r] = e
            ep = e
        x[n, r] = dlx
        x[n + 1, r] = dly

    return SimpleNamespace(chain_factor=chain_factor, chain_solve=chain_solve)


def _fused(ctx, el, *, drag, torques):
    """The fused Newton iteration of the driven chain (the paper's physics): ``link_residual`` (one
    link's drag and residual), ``fused_link`` (the same from theta_k), ``tip_link`` (one link's part of
    the tip velocity and the end constraint) and ``newton_sweep`` (a Newton iteration in three
    passes)."""
    S, V2, V4, n, h, half, third, zero, one, two = ctx.consts()
    MOD, tiny = ctx.module, ctx.tiny
    fused_segment, coupling, torque_fused = drag.fused_segment, torques.coupling, torques.torque_fused
    chain_start, eliminate_link, chain_finish = el.chain_start, el.eliminate_link, el.chain_finish
    back_link, forward_link, end_solve = el.sweeps.back_link, el.sweeps.forward_link, el.sweeps.end_solve

    @wp.func(module=MOD, inline=True)
    def link_residual(k: int, tk: S, tprev: S, tnext: S, vx: S, vy: S, w: S, c: S, sv: S, qx: S, qy: S, cc: S,
                      gam: S):
        """Link k of the fused sweeps' backward passes (``newton_sweep``, ``rate_sweep``, the on-chip
        kernel): from the velocity (vx, vy) of node k+1, the link's rate w = omega_k and tangent
        (c, sv) = (cos, sin) theta_k and the force (qx, qy) carried across node k+1: returns (node-k
        velocity, its (t, n) components, the drag force of link k and the Newton right-hand side
        x_k = -(drag moment + torques)_k)."""
        vx2, vy2, vt, vn, fx, fy, m = fused_segment(vx, vy, w, c, sv, gam)
        eg = torque_fused(k, tk, tprev, tnext, cc)
        return vx2, vy2, vt, vn, fx, fy, m + h * (-sv * qx + c * qy) - eg

    @wp.func(module=MOD, inline=True)
    def fused_link(k: int, tk: S, tprev: S, tnext: S, bk: S, q: S, sv: S, c0: S, vx: S, vy: S, qx: S, qy: S,
                   cc: S, gam: S):
        """``link_residual`` at the iterate (``newton_sweep``, ``onchip.newton_onchip``), with q =
        sin(theta_k / 2), sv = sin theta_k and omega_k = c0 theta_k + bk: returns (cos theta_k,
        omega_k) and link_residual's values."""
        c = one - two * q * q
        w = c0 * tk + bk
        vx2, vy2, vt, vn, fx, fy, xk = link_residual(k, tk, tprev, tnext, vx, vy, w, c, sv, qx, qy, cc, gam)
        return c, w, vx2, vy2, vt, vn, fx, fy, xk

    @wp.func(module=MOD, inline=True)
    def tip_link(acc: V4, w: S, q: S, sv: S):
        """Link k's part of the fused sweeps' first pass, from its rate w = omega_k, q = sin(theta_k / 2)
        and sv = sin theta_k: acc = (tip velocity, sum of 1 - cos theta, sum of sin theta), accumulated
        from the proximal end's velocity (the end constraint's sums, in units of h)."""
        return V4(acc[0] - h * w * sv, acc[1] + h * w * (one - two * q * q), acc[2] + two * q * q, acc[3] + sv)

    @wp.func(module=MOD)
    def newton_sweep(refactor: bool, c0: S, cc: S, lx: S, ly: S, gam: S, u1x: S, tgx: S, tgy: S,
                     th: wp.array2d(dtype=S), bvec: wp.array2d(dtype=S), cf: wp.array3d(dtype=S),
                     x: wp.array2d(dtype=S), r: int):
        """One Newton iteration of the driven chain in three passes over the links (the paper's
        physics: no flow, noise or free ends), theta updated in place.  Forward: the tip velocity
        and the end-to-end constraint (``tip_link``).  Backward: node velocities rebuilt from the tip
        (V_k = V_{k+1} - h omega_k n_k), drag, residual of link k, and (refactor) the link's
        elimination (``eliminate_link``), consumed at once by the backward sweep, so that neither
        the residual nor the drag forces are stored.  Forward: the forward sweep and the update.
        The same matrix and residual as drag + chain_factor + chain_solve, summed in another order.
        Returns (max |d theta|, max |theta|, sum of the corrections, lam + d lam, ok)."""
        kh = one / h
        acc = V4(u1x, zero, zero, zero)
        for i in range(n):             # half-angle forms: two transcendentals per link and pass
            t = th[i, r]
            q = wp.sin(half * t)
            sv = two * q * wp.cos(half * t)
            acc = tip_link(acc, c0 * t + bvec[i, r], q, sv)
        vx = acc[0]
        vy = acc[1]
        gf = V4(zero, zero, zero, zero)
        st = chain_start()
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
            q = wp.sin(half * tk)
            sv = two * q * wp.cos(half * tk)
            tprev = S(0.0)
            if k > 0:
                tprev = th[k - 1, r]
            c, w, vx, vy, vt, vn, fx, fy, xk = fused_link(k, tk, tprev, tnext, bvec[k, r], q, sv, c0, vx, vy,
                                                          qx, qy, cc, gam)
            kl, ku = coupling(k, kh)
            if refactor:
                st = eliminate_link(st, k, c, sv, w, vt, vn, qx, qy, c0, one, kh, cc, gam, gf, cf, r)
                ps, phx, phy, gx, gy = back_link(ps, phx, phy, gx, gy, xk, ku, c, sv, st.idd, st.ux, st.uy,
                                                 st.gvx, st.gvy)
            else:
                ps, phx, phy, gx, gy = back_link(ps, phx, phy, gx, gy, xk, ku, cf[F.TX, k, r], cf[F.TY, k, r],
                                                 cf[F.IDD, k, r], cf[F.UX, k, r], cf[F.UY, k, r], cf[F.GVX, k, r],
                                                 cf[F.GVY, k, r])
            x[k, r] = ps
            qx = qx + fx
            qy = qy + fy
            tnext = tk
            tk = tprev
        ok = bool(True)
        if refactor:
            ok = chain_finish(st, c0, one, gf, cf, r)
        bx = h * acc[2] - tgx - gx
        by = -(h * acc[3] - tgy) - gy
        dlx, dly = end_solve(cf[F.CPL, 0, r], cf[F.CPL, 1, r], cf[F.CPL, 2, r], cf[F.CPL, 3, r], bx, by)
        dvx = S(0.0)
        dvy = S(0.0)
        ep = S(0.0)
        dmax = S(0.0)
        tmax = S(tiny)
        dsum = S(0.0)           # NaN-propagating (wp.max drops a NaN operand)
        for k in range(n):
            e, dvx, dvy = forward_link(dvx, dvy, ep, x[k, r], cf[F.S0, k, r], cf[F.S1, k, r], cf[F.S2, k, r],
                                       cf[F.Q0, k, r], cf[F.Q1, k, r], dlx, dly, cf[F.WX, k, r], cf[F.WY, k, r])
            ep = e
            tn = th[k, r] + e
            th[k, r] = tn
            dmax = wp.max(dmax, wp.abs(e))
            tmax = wp.max(tmax, wp.abs(tn))
            dsum = dsum + e
        return dmax, tmax, dsum + dlx + dly, V2(lx + dlx, ly + dly), ok

    return SimpleNamespace(link_residual=link_residual, fused_link=fused_link, tip_link=tip_link,
                           newton_sweep=newton_sweep)


def make_solver(ctx, *, drag, flow, torques, forces=()):
    """drag, flow: term namespaces; torques: the composed joint torques (``newton.make_torques``);
    forces: the effect terms (local ones only enter the residual, not this matrix)."""
    S, V2, V4, n, h, half, third, zero, one, two = ctx.consts()
    MOD = ctx.module
    el = _elimination(ctx, flow=flow, torques=torques)
    sp = _separate(ctx, el, flow=flow)
    fu = _fused(ctx, el, drag=drag, torques=torques)
    rate_sweep = make_rate_sweep(ctx, el, fu, drag=drag)
    chain_factor, chain_solve = sp.chain_factor, sp.chain_solve

    @wp.func(module=MOD, inline=True)
    def chain_rates(gam: S, om: wp.array2d(dtype=S), u1x: S, u1y: S, cs: wp.array2d(dtype=S),
                    sn: wp.array2d(dtype=S), fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S),
                    tq: wp.array2d(dtype=S), res: wp.array2d(dtype=S), jac: wp.array3d(dtype=S),
                    piv: wp.array2d(dtype=int), px: S, py: S, gf: V4, ctc: wp.array3d(dtype=S),
                    cpar: wp.array(dtype=S), r: int):
        """Factors the rate system [R, -G^T; G, 0] into jac (tq, res: scratch); False on a zero pivot."""
        return chain_factor(one, zero, zero, zero, zero, zero, gam, om, u1x, u1y, cs, sn, fx, fy, tq, res, jac,
                            px, py, gf, r)

    @wp.func(module=MOD, inline=True)
    def chain_step(c0: S, ccr: S, lx: S, ly: S, gm: S, om: wp.array2d(dtype=S), v0x: S, v0y: S, u1s: S,
                   cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), fx: wp.array2d(dtype=S),
                   fy: wp.array2d(dtype=S), tq: wp.array2d(dtype=S), dfx: wp.array2d(dtype=S),
                   dfy: wp.array2d(dtype=S), dtq: wp.array2d(dtype=S), jac: wp.array3d(dtype=S),
                   piv: wp.array2d(dtype=int), px: S, py: S, gf: V4, ctc: wp.array3d(dtype=S),
                   cpar: wp.array(dtype=S), r: int):
        """Factors the Newton matrix of a step at (theta, omega, lam) into jac (dfx, dfy: scratch)."""
        return chain_factor(c0, one, one, ccr, lx, ly, gm, om, v0x, v0y, cs, sn, fx, fy, dfx, dfy, jac,
                            px, py, gf, r)

    @wp.func(module=MOD, inline=True)
    def chain_apply(jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int), x: wp.array2d(dtype=S), r: int):
        """x <- matrix^-1 x with the factors in jac."""
        chain_solve(jac, x, r)

    return SimpleNamespace(name="chain", factor_rates=chain_rates, factor_step=chain_step, solve=chain_apply,
                           Chain=el.Chain, chain_start=el.chain_start, eliminate=el.eliminate,
                           link_weights=el.link_weights, sweeps=el.sweeps, fused_link=fu.fused_link,
                           tip_link=fu.tip_link, newton_sweep=fu.newton_sweep, rate_sweep=rate_sweep)
