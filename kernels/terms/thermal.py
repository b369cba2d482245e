"""Thermal noise (effect "thermal noise"): Brownian forces with the RFT drag's covariance, drawn at
the start of each step on the orientation there (Ito; implicit Euler only).  Per segment
F = sqrt(2 kT h / dt) (sqrt(gam) xi_1 t + xi_2 n), moment about its first node
sqrt(2 kT / dt) h^1.5 (xi_2 / 2 + xi_3 / sqrt 12); kT in units of E_b / L, dt in tau.

``make_thermal(ctx)`` gives ``draw`` (the generalised Brownian torques into dtq (N, runs), returns
the total force), the step-start hook ``start`` (``draw`` with kT from Effects.kt) and the residual
term ``residual`` (adds them).
"""
from types import SimpleNamespace

import warp as wp

from ..params import packs


def make_thermal(ctx):
    S, V2, V4, n, h, half, third, zero, one, two = ctx.consts()
    MOD, isq12 = ctx.module, ctx.isq12
    Effects = packs(ctx.precision).Effects

    @wp.func(module=MOD)
    def draw(seed: int, s: int, dt: S, kt: S, gm: S, hist: wp.array3d(dtype=S), slot0: int,
             dtq: wp.array2d(dtype=S), r: int):
        """dtq[k] <- generalised Brownian torque conjugate to theta_k for step s (stream seed, s),
        on the angles hist[slot0]; returns the total Brownian force (srx, sry)."""
        rng = wp.rand_init(seed, s)
        af = wp.sqrt(two * kt * h / dt)
        am = wp.sqrt(two * kt / dt) * h * wp.sqrt(h)
        sg = wp.sqrt(gm)
        srx = S(0.0)
        sry = S(0.0)
        for j in range(n):
            kk = n - 1 - j
            c = wp.cos(hist[slot0, kk, r])
            sv = wp.sin(hist[slot0, kk, r])
            x1n = S(wp.randn(rng))
            x2n = S(wp.randn(rng))
            x3n = S(wp.randn(rng))
            dtq[kk, r] = am * (half * x2n + isq12 * x3n) + h * (-sv * srx + c * sry)
            srx = srx + af * (sg * x1n * c - x2n * sv)
            sry = sry + af * (sg * x1n * sv + x2n * c)
        return V2(srx, sry)

    @wp.func(module=MOD, inline=True)
    def thermal_start(eff: Effects, seed: int, s: int, dt: S, gm: S, hist: wp.array3d(dtype=S), slot0: int,
                      dtq: wp.array2d(dtype=S), r: int):
        """The step-start hook: ``draw`` at the batch's kT (eff.kt)."""
        return draw(seed, s, dt, eff.kt, gm, hist, slot0, dtq, r)

    @wp.func(module=MOD, inline=True)
    def thermal_residual(xi: S, i: int, cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), dtq: wp.array2d(dtype=S),
                         ctc: wp.array3d(dtype=S), cpar: wp.array(dtype=S), r: int):
        """Newton right-hand side of link i plus its Brownian torque."""
        return xi + dtq[i, r]

    return SimpleNamespace(name="thermal", draw=draw, start=thermal_start, residual=thermal_residual,
                           in_rates=False)
