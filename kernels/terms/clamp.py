"""Clamp (effect "clamp"): the torque -C theta_1 on the proximal segment, energy C theta_1^2 / 2.

``make_clamp(ctx)`` gives the joint-torque term (``torque``, ``torque_fused``: the residual's
dE/dtheta_k, nonzero at k = 0) and its stiffness (``stiffness``: d^2E/dtheta_k^2 times the
Newton weight kel, folded into kcc = kel C by the caller).  C in units of E_b / L.
"""
from types import SimpleNamespace

import warp as wp


def make_clamp(ctx):
    S, MOD = ctx.S, ctx.module

    @wp.func(module=MOD, inline=True)
    def clamp_torque(g: S, k: int, tk: S, tprev: S, tnext: S, cc: S):
        """g + dE_clamp/dtheta_k: g + C theta_1 at k = 0."""
        if k == 0:
            g = g + cc * tk
        return g

    @wp.func(module=MOD, inline=True)
    def clamp_stiffness(d: S, k: int, kh: S, kcc: S):
        """d + kel C at k = 0 (kcc = kel C)."""
        if k == 0:
            d = d + kcc
        return d

    return SimpleNamespace(name="clamp", torque=clamp_torque, torque_fused=clamp_torque, stiffness=clamp_stiffness)
