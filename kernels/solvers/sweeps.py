"""The two sweeps of the chain elimination, one home for every chain variant: the separate solve
(``chain_solve``), the fused Newton iteration in global memory (``newton_sweep``), the fused rate
solve (``rate_sweep``) and the on-chip kernel (``onchip``).

The elimination of link k from the distal end (``chain._elimination``) leaves its pivot inverse idd,
the coefficients s0, s1, s2, q0, q1 of e_k = delta theta_k in the node-velocity increment dV_k,
e_{k-1} and the end unknowns d lam, and the numbers ux, uy, gvx, gvy, wx, wy that carry a link's
part to the next one.  The step matrix is then solved by

- the backward sweep, link by link from the distal end (``back_link``): the constant part of e_k,
  psi_k = (x_k - ku psi_{k+1} + h n_k . phi) idd with n_k = (-sin theta_k, cos theta_k), and the
  constant parts phi of the force carried across node k (phi += (ux, uy) psi_k) and g of the tip
  displacement (g += (gvx, gvy) psi_k);
- the 2x2 complement for the end unknowns (``end_solve``: d lam, or dx_1 for free ends);
- the forward sweep, link by link from the proximal end (``forward_link``): e_k = s0 dV_x + s1 dV_y
  + s2 e_{k-1} + psi_k + q0 d lam_x + q1 d lam_y, then dV += (wx, wy) e_k.

Each routine takes a link's numbers as values: where they are kept (the global factor array,
``layout.GlobalFactors``; the on-chip float32 scratch, ``layout.OnchipFactors``; recomputed from a
trig cache) is the caller's layout, and the precision is that of the ``Ctx`` the routines are built
for (the on-chip kernel's float32 linear algebra takes the float32 chain's).  ``make_sweeps(ctx, coupled=False)``
builds them for the rate system, which has no elastic coupling (ku = s2 = 0: those terms dropped).
"""
from types import SimpleNamespace

import warp as wp


def make_sweeps(ctx, *, coupled: bool = True):
    """``back_link``, ``forward_link`` and ``end_solve`` (``wp.func``s, inlined) in the precision of
    ctx; coupled: the step matrix's elastic coupling terms (ku, s2) are in, else (the rate system)
    left out and those arguments unused."""
    S, MOD, h = ctx.S, ctx.module, ctx.h
    COUPLED = coupled

    def back_link(ps: S, phx: S, phy: S, gx: S, gy: S, xk: S, ku: S, tx: S, ty: S, idd: S, ux: S, uy: S,
                  gvx: S, gvy: S):
        """One link of the backward sweep: from link k+1's psi (ps) and the sums phi (phx, phy), g (gx,
        gy), link k's right-hand side xk, its coupling ku to link k+1, its tangent (tx, ty) = (cos, sin)
        theta_k at the factorisation and its factor numbers: returns (psi_k, phi, g) after link k."""
        p = xk
        if wp.static(COUPLED):
            p = p - ku * ps
        ps = (p - h * ty * phx + h * tx * phy) * idd
        return ps, phx + ux * ps, phy + uy * ps, gx + gvx * ps, gy + gvy * ps

    def forward_link(dvx: S, dvy: S, ep: S, xk: S, s0: S, s1: S, s2: S, q0: S, q1: S, dlx: S, dly: S, wx: S,
                     wy: S):
        """One link of the forward sweep: from the node-velocity increment (dvx, dvy) at node k,
        e_{k-1} (ep), psi_k (xk), link k's factor numbers and the end unknowns (dlx, dly): returns
        (e_k, the increment at node k+1)."""
        a = s0 * dvx + s1 * dvy
        if wp.static(COUPLED):
            a = a + s2 * ep
        e = a + xk + q0 * dlx + q1 * dly
        return e, dvx + wx * e, dvy + wy * e

    def end_solve(c00: S, c01: S, c10: S, c11: S, bx: S, by: S):
        """(dlx, dly) = C^-1 (bx, by) for the 2x2 complement C = ((c00, c01), (c10, c11))."""
        det = c00 * c11 - c01 * c10
        return (c11 * bx - c01 * by) / det, (c00 * by - c10 * bx) / det

    tag = "" if coupled else "_uncoupled"
    out = {}
    for f in (back_link, forward_link, end_solve):
        f.__qualname__ = f"sweeps_{f.__name__}{tag}"     # Warp keys a function by its qualified name
        out[f.__name__] = wp.func(f, module=MOD, inline=True)
    return SimpleNamespace(**out)
