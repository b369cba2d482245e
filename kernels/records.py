"""The rate solve and the kernels around the stepping: ``init`` (the batch's start: history slot 0,
lam from the rate solve, the constraint's start) and ``record`` (positions and end forces at a
record).  The rate solve: the instantaneous rates omega and the distal force lam at a state,
[R, -G^T; G, 0] [omega; lam] = [-R_x u1 - grad E; (-2 Bu, 0)], factored by the solver with one
step of iterative refinement (``rate_solve``; the fused variants take ``chain.rate_sweep``:
``end_forces`` dispatches).
"""
from types import SimpleNamespace

import warp as wp

from .scope import unpack


def make_rates(sc):
    """``trig``, ``rate_solve`` and ``end_forces`` of a variant's scope (``scope.step_scope``)."""
    S, V2, V4, n, h, half, third, zero, one, two, MOD, sw, tiny, M, H, OK, NEWTON, NONFINITE, SINGULAR, PROT, \
        FORCES, FREE, FLOW, REUSE, FUSED, UNIQUE, pk, Grid, Runs, State, Scratch, Effects, Newton, drag_f, \
        torque, constraint, targets, proximal_x, at_record, factor_rates, factor_step, solve, newton_sweep, \
        RATE_SWEEP, START, TOTAL, CHECK, PREP, RATE_RES, STEP_RES, ctx = unpack(sc)

    @wp.func(module=MOD)
    def trig(th: wp.array2d(dtype=S), cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), r: int):
        for i in range(n):
            cs[i, r] = wp.cos(th[i, r])
            sn[i, r] = wp.sin(th[i, r])

    @wp.func(module=MOD)
    def rate_solve(th: wp.array2d(dtype=S), bu: S, a: S, cc: S, gam: S,
                   om: wp.array2d(dtype=S), cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                   fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S), tq: wp.array2d(dtype=S),
                   res: wp.array2d(dtype=S), x: wp.array2d(dtype=S),
                   jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int), px: S, py: S, gf: V4,
                   dtq: wp.array2d(dtype=S), ctc: wp.array3d(dtype=S), cpar: wp.array(dtype=S), r: int):
        """Instantaneous solve at state theta: om <- d theta/dt, returns (f0x, f0y, fNx, fNy, ok).

        [R, -G^T; G, 0] [omega; lam] = [-R_x u1 - grad E; (-2 Bu, 0)], one step of iterative
        refinement with the residual evaluated by the O(N) drag recursion.  Free ends: the unknowns
        are omega and the velocity of x_1, the last rows the total-force balance (lam = 0)."""
        u1x = S((one - a) * bu)
        u1y = S(0.0)
        if wp.static(FREE):
            u1x = zero
        trig(th, cs, sn, r)
        if wp.static(PREP is not None):
            PREP(cs, sn, ctc, cpar, r)
        for k in range(n):
            om[k, r] = zero
        ok = factor_rates(gam, om, u1x, u1y, cs, sn, fx, fy, tq, res, jac, piv, px, py, gf, ctc, cpar, r)
        lx = S(0.0)
        ly = S(0.0)
        for sweep in range(2):
            # residual of the current (omega, lam)
            fsum = drag_f(om, u1x, u1y, gam, cs, sn, fx, fy, tq, res, px, py, gf, r)
            for k in range(n):
                x[k, r] = -(res[k, r] + torque(th, cc, k, r) - h * (-sn[k, r] * lx + cs[k, r] * ly))
                if wp.static(RATE_RES is not None):
                    x[k, r] = RATE_RES(x[k, r], k, cs, sn, dtq, ctc, cpar, r)
            if wp.static(FREE):
                x[n, r] = -fsum[0]
                x[n + 1, r] = -fsum[1]
                if wp.static(TOTAL is not None):  # the effects' total force (e.g. body.py's f L)
                    ft = TOTAL(cpar)
                    x[n, r] = x[n, r] - ft[0]
                    x[n + 1, r] = x[n + 1, r] - ft[1]
            else:
                gxo = S(0.0)
                gyo = S(0.0)
                for k in range(n):
                    gxo = gxo - h * sn[k, r] * om[k, r]
                    gyo = gyo + h * cs[k, r] * om[k, r]
                x[n, r] = -(gxo + two * bu)
                x[n + 1, r] = -gyo
            if ok:
                solve(jac, piv, x, r)
            for k in range(n):
                om[k, r] = om[k, r] + x[k, r]
            if wp.static(FREE):
                u1x = u1x + x[n, r]
                u1y = u1y + x[n + 1, r]
            else:
                lx = lx + x[n, r]
                ly = ly + x[n + 1, r]
        fs = drag_f(om, u1x, u1y, gam, cs, sn, fx, fy, tq, res, px, py, gf, r)
        if wp.static(TOTAL is not None):     # f_0 + f_N + drag + the effects' total = 0
            ft = TOTAL(cpar)
            return V4(-fs[0] - lx - ft[0], -fs[1] - ly - ft[1], lx, ly), ok
        return V4(-fs[0] - lx, -fs[1] - ly, lx, ly), ok

    @wp.func(module=MOD)
    def end_forces(th: wp.array2d(dtype=S), bu: S, a: S, cc: S, gam: S,
                   om: wp.array2d(dtype=S), cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                   fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S), tq: wp.array2d(dtype=S),
                   res: wp.array2d(dtype=S), x: wp.array2d(dtype=S),
                   jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int), px: S, py: S, gf: V4,
                   dtq: wp.array2d(dtype=S), ctc: wp.array3d(dtype=S), cpar: wp.array(dtype=S), r: int):
        """``rate_solve``'s ((f0x, f0y, fNx, fNy), ok) at state theta: in the fused variants by
        ``chain.rate_sweep`` (four passes, the same numbers to round-off), else by rate_solve."""
        if wp.static(RATE_SWEEP is not None):
            f, ok = wp.static(RATE_SWEEP)(th, bu, (one - a) * bu, cc, gam, jac, x, om, cs, sn, r)
        else:
            f, ok = rate_solve(th, bu, a, cc, gam, om, cs, sn, fx, fy, tq, res, x, jac, piv, px, py, gf, dtq, ctc,
                               cpar, r)
        return f, ok

    return SimpleNamespace(trig=trig, rate_solve=rate_solve, end_forces=end_forces)


def make_record_kernels(sc, rt):
    """The ``init`` and ``record`` kernels of a variant's scope; rt: ``make_rates``."""
    S, V2, V4, n, h, half, third, zero, one, two, MOD, sw, tiny, M, H, OK, NEWTON, NONFINITE, SINGULAR, PROT, \
        FORCES, FREE, FLOW, REUSE, FUSED, UNIQUE, pk, Grid, Runs, State, Scratch, Effects, Newton, drag_f, \
        torque, constraint, targets, proximal_x, at_record, factor_rates, factor_step, solve, newton_sweep, \
        RATE_SWEEP, START, TOTAL, CHECK, PREP, RATE_RES, STEP_RES, ctx = unpack(sc)
    end_forces = rt.end_forces

    @wp.kernel(module="unique", module_options=UNIQUE)
    def init(grid: Grid, runs: Runs, state: State, scr: Scratch, eff: Effects):
        """History slot 0 <- theta(0), lam <- contact force at t = 0, g0 <- constraint at t = 0."""
        spd = grid.spd
        bu = runs.bu
        a = runs.a
        cc = runs.cc
        gam = runs.gam
        x1 = runs.x1
        th = state.th
        hist = state.hist
        lam = state.lam
        xs = state.xs
        g0 = state.g0
        status = state.status
        om = scr.om
        cs = scr.cs
        sn = scr.sn
        fx = scr.fx
        fy = scr.fy
        tq = scr.tq
        dtq = scr.dtq
        res = scr.res
        x = scr.x
        jac = scr.jac
        piv = scr.piv
        ctc = scr.ctc
        flw = eff.flw
        cpar = eff.cpar
        r = wp.tid()
        b = bu[r]
        if wp.static(PROT):
            b = b * spd[0]
        gf = V4(flw[0], flw[1], flw[2], flw[3])
        f, ok = end_forces(th, b, a[r], cc[r], gam[r], om, cs, sn, fx, fy, tq, res, x, jac, piv,
                           x1[0, r], x1[1, r], gf, dtq, ctc, cpar, r)
        for i in range(n):
            hist[0, i, r] = th[i, r]
        xs[0, 0, r] = x1[0, r]
        xs[0, 1, r] = x1[1, r]
        for j in range(H):
            lam[j, 0, r] = f[2]
            lam[j, 1, r] = f[3]
        gv = constraint(cs, sn, th, r)
        g0[0, r] = gv[0]
        g0[1, r] = gv[1]
        status[r] = OK
        if not ok:
            status[r] = SINGULAR

    @wp.kernel(module="unique", module_options=UNIQUE)
    def record(step: int, slot_out: int, grid: Grid, runs: Runs, state: State, scr: Scratch, eff: Effects, q_out: wp.array3d(dtype=S), f_out: wp.array3d(dtype=S)):
        """q_out[r, slot_out] <- (x_1, y_1, theta_1, alpha_2..alpha_N) at grid point ``step``; f_out <- forces."""
        tau = grid.tau
        dsp = grid.dsp
        spd = grid.spd
        bu = runs.bu
        a = runs.a
        cc = runs.cc
        gam = runs.gam
        tfin = runs.tfin
        x1 = runs.x1
        th = state.th
        hist = state.hist
        xs = state.xs
        status = state.status
        om = scr.om
        cs = scr.cs
        sn = scr.sn
        fx = scr.fx
        fy = scr.fy
        tq = scr.tq
        dtq = scr.dtq
        res = scr.res
        x = scr.x
        jac = scr.jac
        piv = scr.piv
        ctc = scr.ctc
        flw = eff.flw
        cpar = eff.cpar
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
        t, b = at_record(tfin[r], bu[r], step, tau, dsp, spd)
        q_out[r, slot_out, 0] = x1[0, r] + (one - a[r]) * bu[r] * t
        q_out[r, slot_out, 1] = x1[1, r]
        if wp.static(FREE):
            q_out[r, slot_out, 0] = xs[slot, 0, r]
            q_out[r, slot_out, 1] = xs[slot, 1, r]
        gf = V4(flw[0], flw[1], flw[2], flw[3])
        q_out[r, slot_out, 2] = th[0, r]
        for i in range(1, n):
            q_out[r, slot_out, i + 2] = th[i, r] - th[i - 1, r]
        if wp.static(FORCES):
            f, ok = end_forces(th, b, a[r], cc[r], gam[r], om, cs, sn, fx, fy, tq, res, x, jac, piv,
                               q_out[r, slot_out, 0], q_out[r, slot_out, 1], gf, dtq, ctc, cpar, r)
            for i in range(4):
                if ok:
                    f_out[r, slot_out, i] = f[i]
                else:                          # singular rate system at this state: no force to report
                    f_out[r, slot_out, i] = S(wp.nan)
        else:
            for i in range(4):
                f_out[r, slot_out, i] = S(wp.nan)

    return init, record
