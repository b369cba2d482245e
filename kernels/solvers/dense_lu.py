"""Dense LU solver (the reference): the step matrix assembled (N+2)^2 per run (drag Jacobian, the
joint-torque terms' stiffness, the end constraint's blocks and every Jacobian term of the effects,
e.g. steric contact) and factored by LU with partial pivoting, O(N^3).

``make_solver(ctx, drag=, flow=, torques=, forces=)`` returns the solver interface (``factor_rates``,
``factor_step``, ``solve``: the same as ``chain``'s).  Every effect term with a ``jacobian``
(cs, sn, ctc, cpar, jac, r) adds it to the matrix, in the order of ``forces``.
"""
from types import SimpleNamespace

import warp as wp

from ..compose import fold_jacobian


def factor_shape(n: int) -> tuple:
    """Per-run factor storage (without the run axis): the (N+2) x (N+2) matrix."""
    return (n + 2, n + 2)


def make_lu(S, M: int, module, zero, one):
    """(lu_factor, lu_solve): in-place LU with partial pivoting of an M x M matrix per run,
    jac (M, M, runs), pivots piv (M, runs), and the solve of x (M, runs) with its factors; the one
    dense LU of the 2D (M = N + 2) and 3D engines."""

    @wp.func(module=module)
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

    @wp.func(module=module)
    def lu_solve(jac: wp.array3d(dtype=S), piv: wp.array2d(dtype=int), x: wp.array2d(dtype=S), r: int):
        """x <- matrix^-1 x with the LU factors in jac, piv (the solver's ``solve``)."""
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
    return lu_factor, lu_solve


def make_solver(ctx, *, drag, torques, forces=(), flow=None):
    S, V2, V4, n, h, half, third, zero, one, two = ctx.consts()
    MOD, CLOSED_D = ctx.module, ctx.sw.closed_jacobian
    M = n + 2
    stiffness, coupling = torques.stiffness, torques.coupling
    drag_matrix, drag_jacobian, drag_dtheta = drag.drag_matrix, drag.drag_jacobian, drag.drag_dtheta
    JT = fold_jacobian(ctx, [t.jacobian for t in forces if hasattr(t, "jacobian")], "effects_jacobian")

    @wp.func(module=MOD)
    def add_stiffness(kel: S, cc: S, lx: S, ly: S, cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S),
                      jac: wp.array3d(dtype=S), r: int):
        """Adds kel * (Hessian of the joint-torque terms), -lam . d^2 g/d theta^2 and the +-G blocks to jac."""
        kh = kel / h
        kcc = kel * cc
        for k in range(n):
            d = h * (lx * cs[k, r] + ly * sn[k, r])
            kl, ku = coupling(k, kh)
            if k > 0:
                jac[k, k - 1, r] = jac[k, k - 1, r] + kl
            if k < n - 1:
                jac[k, k + 1, r] = jac[k, k + 1, r] + ku
            d = stiffness(d, k, kh, kcc)          # elastic (+ clamp) stiffness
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

    lu_factor, lu_solve = make_lu(S, M, MOD, zero, one)

    @wp.func(module=MOD, inline=True)       # the interface layer costs nothing
    def dense_rates(gam: S, om: wp.array2d(dtype=S), u1x: S, u1y: S, cs: wp.array2d(dtype=S),
                    sn: wp.array2d(dtype=S), fx: wp.array2d(dtype=S), fy: wp.array2d(dtype=S),
                    tq: wp.array2d(dtype=S), res: wp.array2d(dtype=S), jac: wp.array3d(dtype=S),
                    piv: wp.array2d(dtype=int), px: S, py: S, gf: V4, ctc: wp.array3d(dtype=S),
                    cpar: wp.array(dtype=S), r: int):
        """Assembles and factors the rate system [R, -G^T; G, 0]; False on a zero pivot."""
        drag_matrix(one, gam, cs, sn, jac, r)
        add_stiffness(zero, zero, zero, zero, cs, sn, jac, r)
        return lu_factor(jac, piv, r)

    @wp.func(module=MOD, inline=True)       # the interface layer costs nothing
    def dense_step(c0: S, ccr: S, lx: S, ly: S, gm: S, om: wp.array2d(dtype=S), v0x: S, v0y: S, u1s: S,
                   cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), fx: wp.array2d(dtype=S),
                   fy: wp.array2d(dtype=S), tq: wp.array2d(dtype=S), dfx: wp.array2d(dtype=S),
                   dfy: wp.array2d(dtype=S), dtq: wp.array2d(dtype=S), jac: wp.array3d(dtype=S),
                   piv: wp.array2d(dtype=int), px: S, py: S, gf: V4, ctc: wp.array3d(dtype=S),
                   cpar: wp.array(dtype=S), r: int):
        """Assembles the Newton matrix of a step at (theta, omega, lam) and factors it (tq, dtq, dfx,
        dfy: scratch; needs fx, fy from ``drag`` at the same omega)."""
        if wp.static(CLOSED_D):
            drag_jacobian(c0, gm, om, u1s, zero, cs, sn, fx, fy, dfx, dfy, tq, dtq, jac, r)
        else:
            drag_matrix(c0, gm, cs, sn, jac, r)
            for l in range(n):
                drag_dtheta(om, u1s, zero, gm, l, cs, sn, fx, fy, dfx, dfy, dtq, jac, r)
        add_stiffness(one, ccr, lx, ly, cs, sn, jac, r)
        if wp.static(JT is not None):
            JT(cs, sn, ctc, cpar, jac, r)
        return lu_factor(jac, piv, r)

    return SimpleNamespace(name="dense", factor_rates=dense_rates, factor_step=dense_step, solve=lu_solve)
