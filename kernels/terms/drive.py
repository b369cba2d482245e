"""Drive and end constraint: the ends move along e_x at (1 - a) Bu p(tau) and -(1 + a) Bu p(tau)
(effect "drive protocol": p from the per-grid-point tables spd = p, dsp = D = int p; off: p = 1,
D = tau, compiled without the tables), so the end-to-end vector must equal its initial value
shortened by 2 Bu t_final D(tau).  Free ends (effect "free ends"): no drive, no constraint.

``make_drive(ctx)`` gives the end constraint g(theta) = (h sum 2 sin^2(theta/2), h sum sin theta)
(shortening and lateral offset, written without cancellation; ``constraint``), the targets of a
step (``targets``), the proximal end's position (``proximal_x``) and the drive at a record
(``at_record``).  Speeds in L / tau, times in tau (t = t_final * grid tau).
"""
from types import SimpleNamespace

import warp as wp


def make_drive(ctx):
    S, V2, V4, n, h, half, third, zero, one, two = ctx.consts()
    MOD, PROT = ctx.module, ctx.sw.protocol

    @wp.func(module=MOD)
    def constraint(cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), th: wp.array2d(dtype=S), r: int):
        """(shortening h sum 2 sin^2(theta/2), lateral offset h sum sin theta)."""
        sx = S(0.0)
        sy = S(0.0)
        for i in range(n):
            q = wp.sin(half * th[i, r])
            sx = sx + two * q * q
            sy = sy + sn[i, r]
        return V2(h * sx, h * sy)

    @wp.func(module=MOD, inline=True)
    def targets(g0x: S, b: S, T: S, u1x: S, s: int, tau: wp.array(dtype=S), dsp: wp.array(dtype=S),
                spd: wp.array(dtype=S)):
        """(shortening target at grid point s + 1, proximal speed there): g0x + 2 Bu T D, u1x p."""
        tx = g0x + two * b * T * tau[s + 1]
        u1s = u1x
        if wp.static(PROT):
            tx = g0x + two * b * T * dsp[s + 1]
            u1s = u1x * spd[s + 1]
        return tx, u1s

    @wp.func(module=MOD, inline=True)
    def proximal_x(x10: S, a: S, b: S, T: S, s: int, tau: wp.array(dtype=S), dsp: wp.array(dtype=S)):
        """x of the proximal end at grid point s + 1: x_1(0) + (1 - a) Bu T D."""
        px = x10 + (one - a) * b * T * tau[s + 1]
        if wp.static(PROT):
            px = x10 + (one - a) * b * T * dsp[s + 1]
        return px

    @wp.func(module=MOD, inline=True)
    def at_record(tf: S, bu: S, step: int, tau: wp.array(dtype=S), dsp: wp.array(dtype=S), spd: wp.array(dtype=S)):
        """(t_final D at grid point ``step``, Bu p there): the proximal end has moved (1 - a) Bu t_final D."""
        t = tf * tau[step]
        b = bu
        if wp.static(PROT):
            t = tf * dsp[step]
            b = bu * spd[step]
        return t, b

    return SimpleNamespace(name="drive", constraint=constraint, targets=targets, proximal_x=proximal_x,
                           at_record=at_record)
