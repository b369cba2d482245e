"""Background flow (effect "background flow"): a linear flow u = G x (G per batch, gf = row-major
(gxx, gxy, gyx, gyy), units 1/tau); the drag acts on the velocity relative to the flow.

Along segment i the relative velocity is W_i + s (omega_i n_i - G t_i), W_i = V_i - G x_i, which
adds h^2/2 D G t to F_i and h^3/3 n.G t to its moment (D = gam t t^T + n n^T).
``make_flow(ctx)`` gives the relative (t, n) velocity of a node (``rel_tn``; the plain velocity when
the effect is off), the extra segment force and moment (``segment_drag``) and the extra terms of
one link's row of the chain elimination (``link_jacobian``).
"""
from types import SimpleNamespace

import warp as wp


def make_flow(ctx):
    S, V2, V4, n, h, half, third, zero, one, two = ctx.consts()
    MOD, FLOW = ctx.module, ctx.sw.flow

    @wp.func(module=MOD, inline=True)
    def rel_tn(vx: S, vy: S, qx: S, qy: S, c: S, s: S, gf: V4):
        """(t, n) components of a node's velocity (vx, vy), relative to the flow u = G x at the node
        position (qx, qy) when the flow effect is compiled in."""
        wx = vx
        wy = vy
        if wp.static(FLOW):
            wx = vx - (gf[0] * qx + gf[1] * qy)
            wy = vy - (gf[2] * qx + gf[3] * qy)
        return V2(wx * c + wy * s, -wx * s + wy * c)

    @wp.func(module=MOD, inline=True)
    def segment_drag(c: S, s: S, gam: S, gf: V4):
        """(dFx, dFy, dtau): the flow's extra drag force on a segment of tangent (c, s) and its moment."""
        gtx = gf[0] * c + gf[1] * s          # G t
        gty = gf[2] * c + gf[3] * s
        tgt = c * gtx + s * gty              # t.G t
        ngt = -s * gtx + c * gty             # n.G t
        return half * h * h * (gam * tgt * c - ngt * s), half * h * h * (gam * tgt * s + ngt * c), \
            third * h * h * h * ngt

    @wp.func(module=MOD, inline=True)
    def link_jacobian(tx: S, ty: S, nx: S, ny: S, dcoef: S, gam: S, gf: V4):
        """The flow's terms in one link of the chain elimination: (dwx, dwy) subtracted from the
        node-velocity coefficient w_k, (ftx, fty) added to dF_k / d theta_k, fd to its pivot."""
        h2 = h * h
        h3 = h2 * h
        g1 = gam - one
        gnx = gf[0] * nx + gf[1] * ny      # G n
        gny = gf[2] * nx + gf[3] * ny
        gtx = gf[0] * tx + gf[1] * ty      # G t
        gty = gf[2] * tx + gf[3] * ty
        tgt = tx * gtx + ty * gty
        ngt = nx * gtx + ny * gty
        tgn = tx * gnx + ty * gny
        ngn = nx * gnx + ny * gny
        ftx = dcoef * half * h2 * (g1 * (nx * tgt + tx * ngt) + gam * tgn * tx + ngn * nx)
        fty = dcoef * half * h2 * (g1 * (ny * tgt + ty * ngt) + gam * tgn * ty + ngn * ny)
        fd = dcoef * third * h3 * (tgt - ngn)
        return h * dcoef * gnx, h * dcoef * gny, ftx, fty, fd

    return SimpleNamespace(name="flow", rel_tn=rel_tn, segment_drag=segment_drag, link_jacobian=link_jacobian)
