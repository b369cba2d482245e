"""The BDF Newton step and the three kernels of a variant (``init``, ``advance``, ``record``).

Per run, the unknowns of one implicit step are theta (N) and the distal contact force lam = f_N
(2), solved by Newton's method on

    r_1 = R(theta) omega + R_x(theta) u_1 + grad E(theta) - G(theta)^T lam + (effect terms) = 0   (N)
    r_2 = g(theta) - g*(t) = 0                                                                   (2)

with omega = c0 theta + b the multistep (BDF) derivative, R the generalised drag matrix (SPD),
G = d(x_{N+1} - x_1)/d theta = h n_k and g the end constraint (``terms.drive``).  The residual is
composed from the terms (``terms/``, chained by ``compose.py``): the joint torques grad E (elasticity,
clamp) and the generalised forces of the effects, with their hooks at a step's start and on its
converged state (``scope.step_scope``); the Jacobian and its solve come from one solver
(``solvers/``) behind one interface: ``factor_rates``, ``factor_step``, ``solve``.
Time in the step tables is rescaled, t = t_final * tau.  Arrays are [component, run].
"""
from types import SimpleNamespace
from typing import Any

import warp as wp

from .compose import fold_stiffness, fold_torque
from .params import HISTORY
from .scope import step_scope, unpack

from .status import STATUS_CROSSED, STATUS_NEWTON, STATUS_NONFINITE, STATUS_OK, STATUS_SINGULAR  # noqa: F401


@wp.func
def newton_tally(it: int, dmax: Any, dprev: Any, rate: Any, tmax: Any, rtol: Any, tiny: Any, rate_test: int,
                 est: Any, kappa: Any):
    """One Newton iteration counted, the rule of every engine (2D global and on-chip, 3D):
    (it + 1, the contraction rate dmax / dprev from the second iteration on (else rate as given),
    dprev <- dmax, converged).  Converged: the largest update dmax is within rtol of the largest
    unknown tmax; with rate_test = 1 also when, from the second iteration on, the estimated error
    of the new iterate, rate / (1 - rate) dmax (rate < 1), is within kappa of that (the
    contraction-rate test of modified Newton codes, kappa < 1 as in Hairer and Wanner's RADAU5: it
    saves the iteration that only confirms a converged iterate); with
    rate_test = 2 also at the first iteration, with est (the rate carried over from
    the previous step: ``newton_tally_carried``; >= 1 where none) in place of the rate."""
    r = rate
    if it > 0:
        r = dmax / wp.max(dprev, tiny)
    tol = rtol * tmax
    done = dmax <= tol
    ktol = kappa * tol
    if rate_test != 0 and it > 0 and dmax < dprev:        # rate < 1: r dmax / (1 - r) <= kappa tol
        done = done or r * (dmax + ktol) <= ktol
    if rate_test == 2 and it == 0:                        # est >= 1 never passes
        done = done or est * (dmax + tol) <= tol          # its safety factor in est instead of kappa
    return it + 1, r, dmax, done


@wp.func
def pweight(cpx: wp.array2d(dtype=Any), cpred: wp.array2d(dtype=Any), s: int, j: int, attempt: int):
    """Step s's Newton predictor weight on theta_{s-j}: the first try's (cpx, through npred[s]
    points) or the retry's (cpred, through order[s])."""
    if attempt == 0:
        return cpx[s, j]
    return cpred[s, j]


@wp.func
def ring_predict(ring: wp.array3d(dtype=Any), cpx: wp.array2d(dtype=Any), cpred: wp.array2d(dtype=Any), s: int,
                 kp: int, attempt: int, r: int):
    """The predictor of a 2-vector history ring (lam, xs: [slot, component, run]) at step s through kp
    points, with the weights of try ``attempt`` (``pweight``)."""
    x = ring.dtype(0.0)
    y = ring.dtype(0.0)
    for j in range(kp):
        slot = (s - j) % wp.static(HISTORY)
        w = pweight(cpx, cpred, s, j, attempt)
        x = x + w * ring[slot, 0, r]
        y = y + w * ring[slot, 1, r]
    return x, y


# newton_test "carried": the previous step's first rate times this, as the first iteration's estimate
# (CPU device, the 27 accuracy scenes of benchmarks/variants_accuracy.py against the chain, with kappa = 1:
# 1 gave 2.2e-9 L, 4 1.3e-9 L, 16 4.0e-10 L, 64 9.3e-11 L; docs/performance.md)
FIRST_RATE_SAFETY = 16.0
# from the second iteration on, both rate tests accept an estimated error up to RATE_KAPPA x the
# tolerance (kappa = 1 left the ends 1.3e-10 and 2.8e-10 L off the drive on two Bu <= 1 hard cases,
# 0.1 3.2e-12 and 1.2e-12 L; at the first iteration too it made the Fig. 6 batch 13-16 % slower;
# docs/performance.md)
RATE_KAPPA = 0.1


@wp.func
def newton_start(one: Any):
    """A step's Newton state before its first iteration: (converged, iterations, previous correction,
    contraction rate), the rate one (so that iteration 2 refactors), in the precision of one."""
    return bool(False), int(0), type(one)(0.0), one


@wp.func
def newton_tally_carried(it: int, dmax: Any, dprev: Any, rate: Any, tmax: Any, rtol: Any, tiny: Any,
                         rate_test: int, rold: Any, dold: Any, one: Any):
    """``newton_tally`` with the bookkeeping of test 2 (the 2D kernels' call): returns its four values
    and (rold, dold), the last measured first rate of a step (d2 / d1) and its d1, which the kernel
    carries across the steps of a launch (one, zero at the start).  The first iteration's estimate is
    safety x rold, scaled up by how much larger this step's first correction dmax is than dold
    (Newton's rate grows with the correction); one (no estimate) for tests 0 and 1.  safety =
    FIRST_RATE_SAFETY, kappa = RATE_KAPPA, in the precision of one."""
    est = one
    if rate_test == 2 and it == 0:
        est = type(one)(wp.static(FIRST_RATE_SAFETY)) * rold * wp.max(one, dmax / wp.max(dold, tiny))
    it2, r, dmax2, done = newton_tally(it, dmax, dprev, rate, tmax, rtol, tiny, rate_test, est,
                                       type(one)(wp.static(RATE_KAPPA)))
    r1 = rold
    d1 = dold
    if it2 == 2:                      # the step's first rate, just measured
        r1 = r
        d1 = dprev
    return it2, r, dmax2, done, r1, d1


def make_torques(ctx, terms):
    """The joint-torque terms composed (elasticity first, then e.g. the clamp): ``torque`` (dE/dtheta_k
    from the angles th (N, runs), separate-pass order), ``torque_fused`` (from theta_{k-1..k+1}, the
    sweeps' order), ``stiffness`` (diagonal of kel d^2E/dtheta^2 added to d) and ``coupling`` (its
    off-diagonals, from elasticity: the only term coupling neighbours)."""
    S, n, MOD = ctx.S, ctx.n, ctx.module
    T = tuple(terms)
    tsum = fold_torque(ctx, [t.torque for t in T], "joint_torque_sum")
    tsum_fused = fold_torque(ctx, [t.torque_fused for t in T], "joint_torque_fused_sum")
    ssum = fold_stiffness(ctx, [t.stiffness for t in T], "joint_stiffness_sum")

    @wp.func(module=MOD, inline=True)
    def joint_torque(th: wp.array2d(dtype=S), cc: S, k: int, r: int):
        """dE/dtheta_k of every joint-torque term at the angles th."""
        tk = th[k, r]
        tprev = S(0.0)
        tnext = S(0.0)
        if k > 0:
            tprev = th[k - 1, r]
        if k < n - 1:
            tnext = th[k + 1, r]
        return tsum(S(0.0), k, tk, tprev, tnext, cc)

    @wp.func(module=MOD, inline=True)
    def joint_torque_fused(k: int, tk: S, tprev: S, tnext: S, cc: S):
        """dE/dtheta_k from theta_k and its neighbours (tprev unused at k = 0, tnext at k = N-1)."""
        return tsum_fused(S(0.0), k, tk, tprev, tnext, cc)

    return SimpleNamespace(torque=joint_torque, torque_fused=joint_torque_fused, stiffness=ssum,
                           coupling=T[0].coupling)

def _passes(sc, trig):
    """``newton_passes``: one Newton iteration in separate passes (every solver and effect)."""
    S, V2, V4, n, h, half, third, zero, one, two, MOD, sw, tiny, M, H, OK, NEWTON, NONFINITE, SINGULAR, PROT, \
        FORCES, FREE, FLOW, REUSE, FUSED, UNIQUE, pk, Grid, Runs, State, Scratch, Effects, Newton, drag_f, \
        torque, constraint, targets, proximal_x, at_record, factor_rates, factor_step, solve, newton_sweep, \
        RATE_SWEEP, START, TOTAL, CHECK, PREP, RATE_RES, STEP_RES, ctx = unpack(sc)

    @wp.func(module=MOD)
    def newton_passes(refactor: bool, c0: S, ccr: S, lx: S, ly: S, gm: S, u1s: S, tx: S, ty: S, px: S, py: S,
                      bxs: S, bys: S, stx: S, sty: S, gf: V4, th: wp.array2d(dtype=S), bvec: wp.array2d(dtype=S),
                      om: wp.array2d(dtype=S), cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                      fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S), tq: wp.array2d(dtype=S),
                      dfx: wp.array2d(dtype=S), dfy: wp.array2d(dtype=S), dtq: wp.array2d(dtype=S),
                      res: wp.array2d(dtype=S), x: wp.array2d(dtype=S), jac: wp.array3d(dtype=S),
                      piv: wp.array2d(dtype=int), ctc: wp.array3d(dtype=S), cpar: wp.array(dtype=S), r: int):
        """One Newton iteration in separate passes (every solver and effect; ``chain.newton_sweep`` is
        the fused form of the chain's): trig, drag, residual, constraint, (refactor) the Jacobian and its
        factors, the solve, theta updated in place; the force (or free-end) correction is left in
        x[n:n+2]; (stx, sty): the total force of the effects' step-start hooks (``START``), which the
        free-end rows subtract.  Returns (max |correction|, max |theta|, sum of the corrections, ok)."""
        trig(th, cs, sn, r)
        for i in range(n):
            om[i, r] = c0 * th[i, r] + bvec[i, r]
        v0x = u1s
        v0y = S(0.0)
        if wp.static(FREE):
            v0x = c0 * px + bxs
            v0y = c0 * py + bys
        fsum = drag_f(om, v0x, v0y, gm, cs, sn, fx, fy, tq, res, px, py, gf, r)
        if wp.static(PREP is not None):
            PREP(cs, sn, ctc, cpar, r)
        for i in range(n):
            x[i, r] = -(res[i, r] + torque(th, ccr, i, r) - h * (-sn[i, r] * lx + cs[i, r] * ly))
            if wp.static(STEP_RES is not None):
                x[i, r] = STEP_RES(x[i, r], i, cs, sn, dtq, ctc, cpar, r)
        if wp.static(FREE):
            x[n, r] = -(fsum[0] + stx)    # total force on the filament vanishes
            x[n + 1, r] = -(fsum[1] + sty)
            if wp.static(TOTAL is not None):      # the effects' total force (e.g. body.py's f L)
                ft = TOTAL(cpar)
                x[n, r] = x[n, r] - ft[0]
                x[n + 1, r] = x[n + 1, r] - ft[1]
        else:
            gv = constraint(cs, sn, th, r)
            x[n, r] = gv[0] - tx          # x_{N+1} - x_1 = 1 - shortening: residual sign as G
            x[n + 1, r] = -(gv[1] - ty)
        ok = bool(True)
        if refactor:
            ok = factor_step(c0, ccr, lx, ly, gm, om, v0x, v0y, u1s, cs, sn, fx, fy, tq, dfx, dfy, dtq, jac, piv,
                             px, py, gf, ctc, cpar, r)
        dmax = S(0.0)
        tmax = S(tiny)
        dsum = S(0.0)          # NaN-propagating (wp.max drops a NaN operand)
        if ok:
            solve(jac, piv, x, r)
            for i in range(n):
                th[i, r] = th[i, r] + x[i, r]
                dmax = wp.max(dmax, wp.abs(x[i, r]))
                tmax = wp.max(tmax, wp.abs(th[i, r]))
                dsum = dsum + x[i, r]
            if wp.static(FREE):
                dmax = wp.max(dmax, wp.max(wp.abs(x[n, r]), wp.abs(x[n + 1, r])))
            dsum = dsum + x[n, r] + x[n + 1, r]
        return dmax, tmax, dsum, ok

    return newton_passes


def _advance(sc, rt, newton_passes):
    """The ``advance`` kernel: steps step_begin..step_end of every run (predictor, Newton iteration
    with the solver's fused sweep or ``newton_passes``, the acceptance test, the history rings)."""
    S, V2, V4, n, h, half, third, zero, one, two, MOD, sw, tiny, M, H, OK, NEWTON, NONFINITE, SINGULAR, PROT, \
        FORCES, FREE, FLOW, REUSE, FUSED, UNIQUE, pk, Grid, Runs, State, Scratch, Effects, Newton, drag_f, \
        torque, constraint, targets, proximal_x, at_record, factor_rates, factor_step, solve, newton_sweep, \
        RATE_SWEEP, START, TOTAL, CHECK, PREP, RATE_RES, STEP_RES, ctx = unpack(sc)
    trig = rt.trig

    @wp.kernel(module="unique", module_options=UNIQUE)
    def advance(step_begin: int, step_end: int, grid: Grid, runs: Runs, state: State, scr: Scratch, eff: Effects, nwt: Newton):
        """Advance every live run from grid point step_begin to step_end (BDF-k + Newton).

        Step s goes from tau[s] to tau[s+1]; cder[s, j] are the BDF derivative weights on
        (theta_{s+1}, theta_s, theta_{s-1}, ...) in tau units, cpx[s, j] the Newton predictor's weights on
        (theta_s, theta_{s-1}, ...) through npred[s] of them, cpred[s, j] through order[s] (the retry's;
        order[s] history points enter cder)."""
        tau = grid.tau
        dsp = grid.dsp
        spd = grid.spd
        cder = grid.cder
        cpred = grid.cpred
        cpx = grid.cpx
        order = grid.order
        npred = grid.npred
        bu = runs.bu
        a = runs.a
        cc = runs.cc
        gam = runs.gam
        tfin = runs.tfin
        x1 = runs.x1
        rseed = runs.seeds
        th = state.th
        hist = state.hist
        lam = state.lam
        xs = state.xs
        g0 = state.g0
        status = state.status
        iters = state.iters
        om = scr.om
        bvec = scr.bvec
        cs = scr.cs
        sn = scr.sn
        fx = scr.fx
        fy = scr.fy
        tq = scr.tq
        dfx = scr.dfx
        dfy = scr.dfy
        dtq = scr.dtq
        res = scr.res
        x = scr.x
        jac = scr.jac
        piv = scr.piv
        ctc = scr.ctc
        flw = eff.flw
        cpar = eff.cpar
        max_newton = nwt.max_newton
        newton_rtol = nwt.rtol
        newton_keep = nwt.keep
        r = wp.tid()
        if status[r] != OK:
            return
        T = tfin[r]
        b = bu[r]
        gm = gam[r]
        ccr = cc[r]
        u1x = (one - a[r]) * b
        gf = V4(flw[0], flw[1], flw[2], flw[3])
        px = S(0.0)
        py = S(0.0)
        bxs = S(0.0)
        bys = S(0.0)
        stx = S(0.0)
        sty = S(0.0)
        rold = one                 # newton_test "carried": the last measured first rate (d2 / d1) and its d1
        dold = zero
        for s in range(step_begin, step_end):
            k = order[s]
            kp = npred[s]                 # predictor points (>= k)
            c0 = cder[s, 0] / T
            if wp.static(START is not None):   # the effects' forces of this step (their start hooks)
                dt = T * (tau[s + 1] - tau[s])
                sr = START(eff, rseed[r], s, dt, gm, hist, s % H, dtq, r)
                stx = sr[0]
                sty = sr[1]
            # Newton from the predictor through kp points; where that fails with kp > k, once more
            # from the one through k points (a closer start where the motion is smooth, the robust one
            # where it is not: docs/performance.md)
            spent = int(0)
            fail = int(OK)
            rold0 = rold
            dold0 = dold
            attempt = int(0)
            lx = S(0.0)
            ly = S(0.0)
            converged = bool(False)
            it = int(0)
            while attempt < 2:
                # predictor and the history part of the derivative
                for i in range(n):
                    p = S(0.0)
                    q = S(0.0)
                    for j in range(kp):
                        slot = (s - j) % H
                        p = p + pweight(cpx, cpred, s, j, attempt) * hist[slot, i, r]
                        if j < k:
                            q = q + cder[s, j + 1] * hist[slot, i, r]
                    th[i, r] = p
                    bvec[i, r] = q / T
                # contact force: extrapolate on the same weights
                lx, ly = ring_predict(lam, cpx, cpred, s, kp, attempt, r)
                tx, u1s = targets(g0[0, r], b, T, u1x, s, tau, dsp, spd)
                ty = g0[1, r]
                # node-1 position (needed by the flow) and, for free ends, its predictor and history
                # derivative
                if wp.static(FLOW and not FREE):
                    px = proximal_x(x1[0, r], a[r], b, T, s, tau, dsp)
                    py = x1[1, r]
                if wp.static(FREE):
                    px, py = ring_predict(xs, cpx, cpred, s, kp, attempt, r)
                    bxs = S(0.0)
                    bys = S(0.0)
                    for j in range(k):
                        slot = (s - j) % H
                        bxs = bxs + cder[s, j + 1] * xs[slot, 0, r] / T
                        bys = bys + cder[s, j + 1] * xs[slot, 1, r] / T
                converged, it, dprev, rate = newton_start(one)
                while it < max_newton and not converged:
                    # simplified Newton: keep the step's factors while the corrections contract fast
                    # enough (carrying them to the next step was measured slower: more iterations)
                    refactor = it == 0 or rate > newton_keep or not wp.static(REUSE)
                    dmax = S(0.0)
                    tmax = S(tiny)
                    dsum = S(0.0)
                    ok = bool(True)
                    if wp.static(FUSED):
                        dmax, tmax, dsum, lam2, ok = newton_sweep(refactor, c0, ccr, lx, ly, gm, u1s, tx, ty,
                                                                  th, bvec, jac, x, r)
                        lx = lam2[0]
                        ly = lam2[1]
                    else:
                        dmax, tmax, dsum, ok = newton_passes(refactor, c0, ccr, lx, ly, gm, u1s, tx, ty, px, py, bxs,
                                                             bys, stx, sty, gf, th, bvec, om, cs, sn, fx, fy, tq, dfx,
                                                             dfy, dtq, res, x, jac, piv, ctc, cpar, r)
                        if wp.static(FREE):
                            px = px + x[n, r]
                            py = py + x[n + 1, r]
                        else:
                            lx = lx + x[n, r]
                            ly = ly + x[n + 1, r]
                    if not ok:
                        fail = SINGULAR
                        break
                    it, rate, dprev, converged, rold, dold = newton_tally_carried(
                        it, dmax, dprev, rate, tmax, newton_rtol, S(tiny), nwt.rate_test, rold, dold, one)
                    if not wp.isfinite(dsum) or not wp.isfinite(lx) or not wp.isfinite(ly) or not wp.isfinite(px + py):
                        fail = NONFINITE
                        break
                spent = spent + it
                if fail == OK and not converged:
                    fail = NEWTON
                if fail == OK or kp == k:
                    break
                kp = k                        # the retry, with the carried rate of before the first try
                fail = OK
                rold = rold0
                dold = dold0
                attempt = attempt + 1
            if fail == SINGULAR or fail == NONFINITE:
                status[r] = fail
                return
            iters[r] = wp.max(iters[r], spent)
            if fail == NEWTON:
                status[r] = fail
                return
            if wp.static(CHECK is not None):   # the effects' checks of the converged step
                trig(th, cs, sn, r)
                code = CHECK(th, cs, sn, ctc, cpar, r)
                if code != OK:
                    status[r] = code
                    return
            slot = (s + 1) % H
            for i in range(n):
                hist[slot, i, r] = th[i, r]
            lam[slot, 0, r] = lx
            lam[slot, 1, r] = ly
            if wp.static(FREE):
                xs[slot, 0, r] = px
                xs[slot, 1, r] = py

    return advance


def make_newton(ctx, *, drag, drive, torques, forces, solver):
    """The kernels of a variant (``init``, ``advance``, ``record``; arguments: the structs of
    ``params.packs``).  The arguments as ``scope.step_scope``'s."""
    from .records import make_rates, make_record_kernels

    sc = step_scope(ctx, drag=drag, drive=drive, torques=torques, forces=forces, solver=solver)
    rt = make_rates(sc)
    newton_passes = _passes(sc, rt.trig)
    advance = _advance(sc, rt, newton_passes)
    init, record = make_record_kernels(sc, rt)
    return SimpleNamespace(init=init, advance=advance, record=record, trig=rt.trig, rate_solve=rt.rate_solve,
                           newton_passes=newton_passes)
