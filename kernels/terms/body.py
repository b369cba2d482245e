"""Uniform body force (effect "body force"): a force f = (fx, fy) per unit length on every link
(gravity on a filament denser than the fluid, an electric field on a charged one), in E_b / L^3.

Link j carries f h at its midpoint, so the generalised force conjugate to theta_k is the work rate
of the links beyond k and half of link k's, Q_k = h^2 (N - k - 1/2) n_k . f (k = 0..N-1, n_k the
link normal); the total force on the filament is f L = f.  The Newton residual subtracts Q_k
(``residual`` adds it to the right-hand side), the dense Jacobian adds -dQ_k/dtheta_k =
h^2 (N - k - 1/2) t_k . f on its diagonal (the chain solver leaves it out of its matrix: a modified
Newton step).  f sits in Effects.cpar[2:4].

``make_body(ctx)`` gives ``residual``, ``jacobian`` and ``total`` (the total force, for the
force balance of free ends and the end forces of driven ones).
"""
from types import SimpleNamespace

import warp as wp


def make_body(ctx):
    S, V2, V4, n, h, half, third, zero, one, two = ctx.consts()
    MOD = ctx.module

    @wp.func(module=MOD, inline=True)
    def body_residual(xi: S, k: int, cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), dtq: wp.array2d(dtype=S),
                      ctc: wp.array3d(dtype=S), cpar: wp.array(dtype=S), r: int):
        """Newton right-hand side of link k plus Q_k = h^2 (N - k - 1/2) n_k . f."""
        arm = h * h * (S(n - k) - half)
        return xi + arm * (-sn[k, r] * cpar[2] + cs[k, r] * cpar[3])

    @wp.func(module=MOD)
    def body_jacobian(cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), ctc: wp.array3d(dtype=S),
                      cpar: wp.array(dtype=S), jac: wp.array3d(dtype=S), r: int):
        """jac[k, k] += -dQ_k / dtheta_k = h^2 (N - k - 1/2) t_k . f (dense Jacobian of the residual)."""
        for k in range(n):
            arm = h * h * (S(n - k) - half)
            jac[k, k, r] = jac[k, k, r] + arm * (cs[k, r] * cpar[2] + sn[k, r] * cpar[3])

    @wp.func(module=MOD, inline=True)
    def body_total(cpar: wp.array(dtype=S)):
        """The total body force f L on the filament (L = 1)."""
        return V2(cpar[2], cpar[3])

    return SimpleNamespace(name="body", residual=body_residual, jacobian=body_jacobian, total=body_total,
                           in_rates=True)
