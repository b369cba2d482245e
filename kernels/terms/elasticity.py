"""Elasticity (always on): joint j carries the torque alpha_j / h, alpha_j = theta_j - theta_{j-1},
energy E = sum_j alpha_j^2 / (2h) (E_b = L = 1).

``make_elasticity(ctx)`` gives the joint-torque term dE/dtheta_k in two summation orders kept
apart so that results stay bitwise those of the solvers that use them: ``torque`` (divides by h:
the separate-pass Newton iteration and the rate solve) and ``torque_fused`` (multiplies by
kh = 1 / h: the fused and on-chip sweeps); ``stiffness`` adds the diagonal of kel d^2E/dtheta^2
(kh = kel / h per neighbour) and ``coupling`` gives its off-diagonals (kl, ku) = (-kh, -kh), zero
beyond the ends.
"""
from types import SimpleNamespace

import warp as wp


def make_elasticity(ctx):
    S, MOD, n, h = ctx.S, ctx.module, ctx.n, ctx.h

    @wp.func(module=MOD, inline=True)
    def bend_torque(g: S, k: int, tk: S, tprev: S, tnext: S, cc: S):
        """g + dE/dtheta_k = g + (theta_k - theta_{k-1}) / h - (theta_{k+1} - theta_k) / h."""
        if k > 0:
            g = g + (tk - tprev) / h
        if k < n - 1:
            g = g - (tnext - tk) / h
        return g

    @wp.func(module=MOD, inline=True)
    def bend_torque_fused(g: S, k: int, tk: S, tprev: S, tnext: S, cc: S):
        """``bend_torque`` with 1 / h as a factor (the sweeps' order)."""
        kh = S(1.0) / h
        if k > 0:
            g = g + (tk - tprev) * kh
        if k < n - 1:
            g = g - (tnext - tk) * kh
        return g

    @wp.func(module=MOD, inline=True)
    def bend_stiffness(d: S, k: int, kh: S, kcc: S):
        """d + kel d^2E/dtheta_k^2 (kh = kel / h per neighbour)."""
        if k > 0:
            d = d + kh
        if k < n - 1:
            d = d + kh
        return d

    @wp.func(module=MOD, inline=True)
    def bend_coupling(k: int, kh: S):
        """(kel d^2E/dtheta_k dtheta_{k-1}, kel d^2E/dtheta_k dtheta_{k+1}): -kh, 0 beyond an end."""
        kl = S(0.0)
        ku = S(0.0)
        if k > 0:
            kl = -kh
        if k < n - 1:
            ku = -kh
        return kl, ku

    return SimpleNamespace(name="elasticity", torque=bend_torque, torque_fused=bend_torque_fused,
                           stiffness=bend_stiffness, coupling=bend_coupling)
