"""Resistive-force drag on a 3D link (docs/model3d.md): force and torque about its proximal node
of a straight link of length h with tangent t, angular velocity w and proximal-node velocity v,
drag coefficients eta_perp = 1, eta_par = gamma, spin drag zeta (per unit length); and the 3x3
blocks of their linearisation.

Newton form (``chart``): the link's unknown is the orientation correction dphi (dt = dphi x t,
d omega = c0 dphi - omega x dphi / 2); rate form: the unknown is omega itself at frozen geometry."""
from types import SimpleNamespace

import warp as wp


def make_drag(c, rot) -> SimpleNamespace:
    S, V3, M33, MOD = c.S, c.V3, c.M33, c.MOD
    h, half, one, third = c.h, c.half, c.one, c.third

    @wp.func(module=MOD)
    def load(t: V3, w: V3, vk: V3, gm: S, zeta: S):
        """(F, tau): the drag force on the link and its torque about the proximal node (E_b / L^2,
        E_b / L), from -(v + (gamma - 1)(v.t) t) - s w x t per unit length, s in [0, h]."""
        vt = wp.dot(vk, t)
        wt = wp.dot(w, t)
        f = -h * (vk + (gm - one) * vt * t) - half * h * h * wp.cross(w, t)
        tq = -half * h * h * wp.cross(t, vk) - third * h * h * h * (w - wt * t) - zeta * h * wt * t
        return f, tq

    @wp.func(module=MOD)
    def unknown_blocks(chart: bool, t: V3, w: V3, c0: S):
        """(T, W): d t and d omega per unit of the link's own unknown (3x3 each)."""
        T = M33()
        W = wp.identity(n=3, dtype=S)
        if chart:
            T = -wp.skew(t)
            W = c0 * wp.identity(n=3, dtype=S) - half * wp.skew(w)
        return T, W

    @wp.func(module=MOD)
    def velocity_change(chart: bool, t: V3, w: V3, c0: S):
        """B: the change h d(omega x t) of the velocity of every node past the link, per unit of its
        own unknown (3x3)."""
        T, W = unknown_blocks(chart, t, w, c0)
        return h * (wp.skew(w) * T - wp.skew(t) * W)

    @wp.func(module=MOD)
    def own_blocks(chart: bool, t: V3, w: V3, vk: V3, gm: S, zeta: S, c0: S):
        """(CF, CT, B): d F, d tau and the velocity change d v imposed on every later node, per unit
        of the link's own unknown (3x3 each)."""
        T, W = unknown_blocks(chart, t, w, c0)
        vt = wp.dot(vk, t)
        wt = wp.dot(w, t)
        rw = wp.transpose(W) * t + wp.transpose(T) * w      # d (omega . t) as a row
        B = h * (wp.skew(w) * T - wp.skew(t) * W)
        CF = -h * (gm - one) * (wp.outer(t, wp.transpose(T) * vk) + vt * T) - half * h * B
        CT = half * h * h * (wp.skew(vk) * T) - third * h * h * h * (W - wp.outer(t, rw) - wt * T) \
            - zeta * h * (wp.outer(t, rw) + wt * T)
        return CF, CT, B

    @wp.func(module=MOD)
    def velocity_blocks(t: V3, gm: S):
        """(AF, AT): d F and d tau per unit change of the proximal-node velocity."""
        AF = -h * (wp.identity(n=3, dtype=S) + (gm - one) * wp.outer(t, t))
        AT = -half * h * h * wp.skew(t)
        return AF, AT

    return SimpleNamespace(load=load, unknown_blocks=unknown_blocks, velocity_change=velocity_change,
                           own_blocks=own_blocks, velocity_blocks=velocity_blocks)
