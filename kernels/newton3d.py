"""The 3D Newton step and kernels (``rod3d.build``): the rate solve (forces at a state), the BDF
step in the local chart solved by Newton, and the ``init``, ``advance`` and ``record`` kernels,
whose arguments are the structs of ``params3d`` (docs/model3d.md).  One thread per filament."""
from types import SimpleNamespace

import warp as wp

from .newton import STATUS_NEWTON, STATUS_NONFINITE, STATUS_OK, STATUS_SINGULAR, newton_tally_carried
from .params import HISTORY

STATUS_FOLDED = 5     # Newton failed with a joint rotation folded past 1.8 pi (links wound back on themselves)


def make_linear(c, terms, sc_t, use32: bool):
    """``linear(chart, c0, u1, lam, mu0, mun, cc, em, gm, zeta, tr, tgt, pq, hist, slot, sc, r, refactor)``:
    the residual at the state (``rod3d.make_residual``: the arguments of ``residual``) and sc.x <- the
    solution of J x = -sc.res with the variant's solver.  Chain: the forward pass and the end rows only
    (the elimination sweep computes each torque row itself), always factored, in float32 with
    ``use32``; dense: the whole residual, factored when ``refactor``, else the kept LU factors.
    Returns False on a zero pivot."""
    S, V3, V4, M, MOD = c.S, c.V3, c.V4, c.M, c.MOD
    CHAIN = c.solver == "chain"
    chain = terms.chain32 if use32 else terms.chain
    matrix, lu = terms.matrix, terms.lu
    lu_factor, lu_solve = lu if lu is not None else (None, None)
    residual, forward_pass, end_rows = terms.residual, terms.rows.forward_pass, terms.rows.end_rows
    USE32 = use32

    def linear(chart: bool, c0: S, u1: S, lam: V3, mu0: S, mun: S, cc: S, em: S, gm: S, zeta: S, tr: S, tgt: V3,
               pq: wp.array2d(dtype=V4), hist: wp.array3d(dtype=V4), slot: int, sc: sc_t, r: int, refactor: bool):
        ok = bool(True)
        if wp.static(CHAIN):
            v, g = forward_pass(chart, c0, u1, pq, hist, slot, sc, r)
            end_rows(chart, u1, tgt, v, g, sc, r)
        else:
            residual(chart, c0, u1, lam, mu0, mun, cc, em, gm, zeta, tr, tgt, pq, hist, slot, sc, r)
        if wp.static(CHAIN and USE32):
            ok = chain(chart, c0, lam, mu0, mun, cc, em, gm, zeta, tr, pq, sc.psp, sc.om, sc.tg, sc.vel, sc.res,
                       sc.x, sc.kv32, sc.km32, sc.kl32, sc.kc32, sc.k032, sc.kn32, r)
        elif wp.static(CHAIN):
            ok = chain(chart, c0, lam, mu0, mun, cc, em, gm, zeta, tr, pq, sc.psp, sc.om, sc.tg, sc.vel, sc.res,
                       sc.x, sc.kv, sc.km, sc.kl, sc.kc, sc.k0, sc.kn, r)
        else:
            if refactor:
                matrix(chart, c0, mu0, mun, cc, gm, zeta, tr, pq, sc, r)
                ok = lu_factor(sc.jac, sc.piv, r)
            for i in range(M):
                sc.x[i, r] = -sc.res[i, r]
            if ok:
                lu_solve(sc.jac, sc.piv, sc.x, r)
        return ok

    return wp.func(linear, module=MOD, name="linear32" if use32 else "linear")


def make_rate_solve(c, terms, linear, sc_t):
    """``rate_solve``: the instantaneous system at a state (init's f_N, the records' forces)."""
    S, V3, V4, n, NF, MOD = c.S, c.V3, c.V4, c.n, c.NF, c.MOD
    zero, one, two, HELD = c.zero, c.one, c.two, c.held
    residual = terms.residual

    @wp.func(module=MOD)
    def rate_solve(u1: S, bu: S, cc: S, em: S, gm: S, zeta: S, tr: S, pq: wp.array2d(dtype=V4),
                   hist: wp.array3d(dtype=V4), sc: sc_t, r: int):
        """sc.om <- omega at the state pq; returns (f_0, f_N, (mu_0, mu_N, ok)) (the state's precision:
        the rate system at a nearly straight start is far too ill-conditioned for float32)."""
        zv = V3(zero, zero, zero)
        for i in range(n):
            sc.om[i, r] = zv
        tgt = V3(two * bu, zero, zero)
        ok = linear(False, zero, u1, zv, zero, zero, cc, em, gm, zeta, tr, tgt, pq, hist, 0, sc, r, True)
        okf = zero
        fn = zv
        f0 = zv
        mu = zv
        if ok:
            okf = one
            for i in range(n):
                sc.om[i, r] = V3(sc.x[3 * i, r], sc.x[3 * i + 1, r], sc.x[3 * i + 2, r])
            fn = V3(sc.x[NF, r], sc.x[NF + 1, r], sc.x[NF + 2, r])
            if wp.static(HELD):
                mu = V3(sc.x[NF + 3, r], sc.x[NF + 4, r], zero)
            fd = residual(False, zero, u1, fn, mu[0], mu[1], cc, em, gm, zeta, tr, tgt, pq, hist, 0, sc, r)
            f0 = -fd - fn
        return f0, fn, V3(mu[0], mu[1], okf)

    return rate_solve


def make_predictor(c, rot, sc_t):
    """``predict``: the chart about p^(s): the predicted orientations into pq and the history part
    b of the BDF derivative into sc.bv; returns (f_N, mu) predicted."""
    S, V3, V4, n, MOD, zero = c.S, c.V3, c.V4, c.n, c.MOD, c.zero
    H = HISTORY
    qlog, qmul, qconj, qexp, qnormalize = rot.qlog, rot.qmul, rot.qconj, rot.qexp, rot.qnormalize

    @wp.func(module=MOD)
    def predict(s: int, k: int, T: S, cder: wp.array2d(dtype=S), cpred: wp.array2d(dtype=S),
                pq: wp.array2d(dtype=V4), hist: wp.array3d(dtype=V4), lamh: wp.array2d(dtype=V3),
                muh: wp.array2d(dtype=V3), sc: sc_t, r: int):
        slot0 = s % H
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
            sc.bv[i, r] = qv / T
        lam = V3(zero, zero, zero)
        mu = V3(zero, zero, zero)
        for j in range(k):
            slot = (s - j) % H
            lam = lam + cpred[s, j] * lamh[slot, r]
            mu = mu + cpred[s, j] * muh[slot, r]
        return lam, mu

    return predict


def make_update(c, rot, sc_t):
    """``update``: pq <- exp(dphi_i) pq_i from sc.x; returns (largest |dphi|, largest link angle,
    the sum of the corrections (a finiteness probe))."""
    S, V3, V4, n, MOD, two = c.S, c.V3, c.V4, c.n, c.MOD, c.two
    tiny = c.tiny
    qmul, qexp, qnormalize = rot.qmul, rot.qexp, rot.qnormalize

    @wp.func(module=MOD)
    def update(pq: wp.array2d(dtype=V4), sc: sc_t, r: int):
        dmax = S(0.0)
        tmax = S(tiny)
        dsum = S(0.0)
        for i in range(n):
            d = V3(sc.x[3 * i, r], sc.x[3 * i + 1, r], sc.x[3 * i + 2, r])
            q = qnormalize(qmul(qexp(d), pq[i, r]))
            pq[i, r] = q
            dmax = wp.max(dmax, wp.length(d))
            tmax = wp.max(tmax, two * wp.atan2(wp.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3]), wp.abs(q[0])))
            dsum = dsum + d[0] + d[1] + d[2]
        return dmax, tmax, dsum

    return update


def make_advance(c, pk, terms, linear, predict, update, name: str):
    """The ``advance`` kernel on the Newton solve ``linear`` (``make_linear``), named ``name``;
    predict, update: ``make_predictor``'s and ``make_update``'s."""
    S, V3, n, NF, MOD = c.S, c.V3, c.n, c.NF, c.MOD
    zero, one, two, tiny, fold_pi = c.zero, c.one, c.two, c.tiny, c.fold_pi
    HELD, REUSE = c.held, c.reuse
    H = HISTORY
    OK, NEWTON, NONFINITE, SINGULAR, FOLDED = STATUS_OK, STATUS_NEWTON, STATUS_NONFINITE, STATUS_SINGULAR, \
        STATUS_FOLDED
    Grid3, Runs3, State3, Scratch3, Newton = pk.Grid3, pk.Runs3, pk.State3, pk.Scratch3, pk.Newton
    accept_psi = terms.elastic.accept_psi

    def advance(step_begin: int, step_end: int, grid: Grid3, runs: Runs3, state: State3, sc: Scratch3,
                nw: Newton):
        """Advance every live run from grid point step_begin to step_end (BDF-k in the local chart +
        Newton); the same tables as the 2D kernels (cder, cpred, order)."""
        r = wp.tid()
        if state.status[r] != OK:
            return
        pq = state.pq
        T = runs.tfin[r]
        b = runs.bu[r]
        u1 = (one - runs.a[r]) * b
        ccr = runs.cc[r]
        emr = runs.em[r]
        gm = runs.gam[r]
        zr = runs.zeta[r]
        trr = runs.tr[r]
        rold = one                   # the carried first rate of the Newton test (``newton_tally_carried``)
        dold = zero
        for s in range(step_begin, step_end):
            k = grid.order[s]
            c0 = grid.cder[s, 0] / T
            lam, mu = predict(s, k, T, grid.cder, grid.cpred, pq, state.hist, state.lamh, state.muh, sc, r)
            g = state.g0[r]
            tgt = V3(g[0] + two * b * T * grid.tau[s + 1], g[1], g[2])
            converged = bool(False)
            it = int(0)
            dprev = S(0.0)
            rate = S(1.0)
            while it < nw.max_newton and not converged:
                refactor = it == 0 or rate > nw.keep or not wp.static(REUSE)
                if not linear(True, c0, u1, lam, mu[0], mu[1], ccr, emr, gm, zr, trr, tgt, pq, state.hist, s % H, sc, r,
                              refactor):
                    state.status[r] = SINGULAR
                    return
                dmax, tmax, dsum = update(pq, sc, r)
                lam = lam + V3(sc.x[NF, r], sc.x[NF + 1, r], sc.x[NF + 2, r])
                if wp.static(HELD):
                    mu = mu + V3(sc.x[NF + 3, r], sc.x[NF + 4, r], zero)
                it, rate, dprev, converged, rold, dold = newton_tally_carried(
                    it, dmax, dprev, rate, tmax, nw.rtol, S(tiny), nw.rate_test, rold, dold, one)
                if not wp.isfinite(dsum) or not wp.isfinite(lam[0] + lam[1] + lam[2]):
                    state.status[r] = NONFINITE
                    return
            state.iters[r] = wp.max(state.iters[r], it)
            if not converged:
                state.status[r] = NEWTON
                # the cause named where a joint of the last accepted state has folded near 2 pi (the
                # continued branch's limit: J^{-1} is singular there)
                for i in range(1, n):
                    if wp.length(sc.psp[i, r]) > fold_pi:
                        state.status[r] = FOLDED
                return
            accept_psi(pq, sc.psp, r)
            slot = (s + 1) % H
            for i in range(n):
                state.hist[slot, i, r] = pq[i, r]
            state.lamh[slot, r] = lam
            state.muh[slot, r] = mu

    return wp.kernel(advance, module=MOD, name=name)


def make_kernels(c, pk, terms, probe: bool) -> SimpleNamespace:
    """The kernels ``init``, ``advance``, ``record`` (and, with ``probe``, the tests' kernels)."""
    S, V3, V4, n, MOD = c.S, c.V3, c.V4, c.n, c.MOD
    zero, one, two, h = c.zero, c.one, c.two, c.h
    FORCES = c.forces
    H = HISTORY
    OK, SINGULAR = STATUS_OK, STATUS_SINGULAR
    Grid3, Runs3, State3, Scratch3, Records3 = pk.Grid3, pk.Runs3, pk.State3, pk.Scratch3, pk.Records3
    rot = terms.rot
    tangent, director1 = rot.tangent, rot.director1
    accept_psi = terms.elastic.accept_psi
    linear = make_linear(c, terms, Scratch3, False)
    rate_solve = make_rate_solve(c, terms, linear, Scratch3)

    @wp.kernel(module=MOD)
    def init(runs: Runs3, state: State3, sc: Scratch3):
        """History slot 0 <- p(0); f_N, mu histories <- the rate system's values at t = 0; g0 <- the
        end-to-end constraint at t = 0 (shortening, y, z)."""
        r = wp.tid()
        b = runs.bu[r]
        gx = zero
        gy = zero
        gz = zero
        for i in range(n):
            q = state.pq[i, r]
            state.hist[0, i, r] = q
            t = tangent(q)
            gx = gx + two * (q[2] * q[2] + q[3] * q[3])
            gy = gy + t[1]
            gz = gz + t[2]
        state.g0[r] = V3(h * gx, h * gy, h * gz)
        for k in range(n):
            sc.psp[k, r] = V3(zero, zero, zero)
        accept_psi(state.pq, sc.psp, r)              # the principal branch at t = 0
        f0, fn, mu = rate_solve((one - runs.a[r]) * b, b, runs.cc[r], runs.em[r], runs.gam[r], runs.zeta[r],
                                runs.tr[r], state.pq, state.hist, sc, r)
        for j in range(H):
            state.lamh[j, r] = fn
            state.muh[j, r] = V3(mu[0], mu[1], zero)
        state.status[r] = OK
        if mu[2] == zero:
            state.status[r] = SINGULAR

    @wp.kernel(module=MOD)
    def record(step: int, slot_out: int, grid: Grid3, runs: Runs3, state: State3, sc: Scratch3, out: Records3):
        """Record slot_out of every run at grid point ``step``: quaternions p_out[r, slot] (N), nodes
        x_out (N+1), directors d1_out (N), forces f_out[r, 6 slot + (f_0, f_N)] (NaN for a failed run or
        with forces compiled out)."""
        r = wp.tid()
        nan = S(wp.nan)
        if state.status[r] != OK:
            for i in range(n):
                out.p_out[r, slot_out, i] = V4(nan, nan, nan, nan)
                out.d1_out[r, slot_out, i] = V3(nan, nan, nan)
            for i in range(n + 1):
                out.x_out[r, slot_out, i] = V3(nan, nan, nan)
            for cmp in range(6):
                out.f_out[r, 6 * slot_out + cmp] = nan
            return
        slot = step % H
        b = runs.bu[r]
        t = runs.tfin[r] * grid.tau[step]
        xp = runs.x1[r] + V3((one - runs.a[r]) * b * t, zero, zero)
        for i in range(n):
            q = state.hist[slot, i, r]
            state.pq[i, r] = q
            out.p_out[r, slot_out, i] = q
            out.d1_out[r, slot_out, i] = director1(q)
            out.x_out[r, slot_out, i] = xp
            xp = xp + h * tangent(q)
        out.x_out[r, slot_out, n] = xp
        for cmp in range(6):
            out.f_out[r, 6 * slot_out + cmp] = nan
        if wp.static(FORCES):
            f0, fn, mu = rate_solve((one - runs.a[r]) * b, b, runs.cc[r], runs.em[r], runs.gam[r], runs.zeta[r],
                                    runs.tr[r], state.pq, state.hist, sc, r)
            if mu[2] != zero:
                for cmp in range(3):
                    out.f_out[r, 6 * slot_out + cmp] = f0[cmp]
                    out.f_out[r, 6 * slot_out + 3 + cmp] = fn[cmp]

    predict, update = make_predictor(c, rot, Scratch3), make_update(c, rot, Scratch3)
    advance = make_advance(c, pk, terms, linear, predict, update, "advance")
    advance32 = make_advance(c, pk, terms, make_linear(c, terms, Scratch3, True), predict, update, "advance32") \
        if terms.chain32 is not None else None
    k = SimpleNamespace(init=init, advance=advance, advance32=advance32, record=record, probe=None, probe_terms=None)
    if probe:
        from .probe3d import make_probes
        k.probe, k.probe_terms = make_probes(c, pk, terms)
    return k
