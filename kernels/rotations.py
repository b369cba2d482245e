"""Rotations of the 3D rod (docs/model3d.md): unit quaternions q = (w, x, y, z) of the link
rotations P, their exponential and logarithm, and the left / right Jacobians of SO(3) with their
inverses, as ``wp.func``s of one 3D variant (``make_rotations(c)``, c: the variant's context from
``rod3d.context``).  Vectors are world-frame unless named body-frame; angles in radians.
"""
from types import SimpleNamespace

import warp as wp


def make_rotations(c) -> SimpleNamespace:
    """The rotation functions in the scalar type and module of the context ``c``."""
    S, V3, V4, MOD = c.S, c.V3, c.V4, c.MOD
    zero, half, one, two, sixth, twelfth = c.zero, c.half, c.one, c.two, c.sixth, c.twelfth

    @wp.func(module=MOD)
    def qmul(a: V4, b: V4):
        return V4(a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
                  a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
                  a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
                  a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0])

    @wp.func(module=MOD)
    def qconj(a: V4):
        return V4(a[0], -a[1], -a[2], -a[3])

    @wp.func(module=MOD)
    def qrot(q: V4, v: V3):
        """P v for the unit quaternion q: v + 2 w (u x v) + 2 u x (u x v)."""
        u = V3(q[1], q[2], q[3])
        cr = wp.cross(u, v)
        return v + two * q[0] * cr + two * wp.cross(u, cr)

    @wp.func(module=MOD)
    def tangent(q: V4):
        """t = P e_x; its x component is 1 - 2 (y^2 + z^2)."""
        return V3(one - two * (q[2] * q[2] + q[3] * q[3]), two * (q[1] * q[2] + q[0] * q[3]),
                  two * (q[1] * q[3] - q[0] * q[2]))

    @wp.func(module=MOD)
    def director1(q: V4):
        """d1 = P e_y."""
        return V3(two * (q[1] * q[2] - q[0] * q[3]), one - two * (q[1] * q[1] + q[3] * q[3]),
                  two * (q[2] * q[3] + q[0] * q[1]))

    @wp.func(module=MOD)
    def qexp(v: V3):
        th = wp.length(v)
        hf = half * th
        s = half - th * th / S(48.0)
        if th > S(1e-4):
            s = wp.sin(hf) / th
        return V4(wp.cos(hf), s * v[0], s * v[1], s * v[2])

    @wp.func(module=MOD)
    def qlog(q: V4):
        """Rotation vector of a unit quaternion (shortest rotation)."""
        w = q[0]
        u = V3(q[1], q[2], q[3])
        if w < zero:
            w = -w
            u = -u
        s = wp.length(u)
        fac = two / w * (one - s * s / (S(3.0) * w * w))
        if s > S(1e-4) * w:
            fac = two * wp.atan2(s, w) / s
        return fac * u

    @wp.func(module=MOD)
    def qnormalize(q: V4):
        return q / wp.sqrt(wp.dot(q, q))

    @wp.func(module=MOD)
    def jl_apply(xi: V3, v: V3):
        """J_l(xi) v = v + (1 - cos th)/th^2 xi x v + (th - sin th)/th^3 xi x (xi x v)."""
        th = wp.length(xi)
        t2 = th * th
        a = half - t2 / S(24.0)
        b = sixth - t2 / S(120.0) + t2 * t2 / S(5040.0) - t2 * t2 * t2 / S(362880.0)
        if th > S(1e-4):
            sh = wp.sin(half * th)
            a = two * sh * sh / t2
        if th > S(0.05):
            b = (th - wp.sin(th)) / (t2 * th)
        cr = wp.cross(xi, v)
        return v + a * cr + b * wp.cross(xi, cr)

    @wp.func(module=MOD)
    def jinv_coef(th: S):
        """1/th^2 - (1 + cos th) / (2 th sin th), the psi^^2 coefficient of J^{-1}."""
        t2 = th * th
        cf = twelfth + t2 / S(720.0) + t2 * t2 / S(30240.0) + t2 * t2 * t2 / S(1209600.0)
        if th > S(0.05):
            cf = one / t2 - (one + wp.cos(th)) / (two * th * wp.sin(th))
        return cf

    @wp.func(module=MOD)
    def jinv_dcoef(th: S):
        """c'(th) / th for c = ``jinv_coef``: -2/th^4 + csc^2(th/2) / (4 th^2) + cot(th/2) / (2 th^3);
        its Taylor series below th = 1/2 (five terms: relative error below 1e-8 there)."""
        t2 = th * th
        cf = S(1.0 / 360.0) + t2 * (S(1.0 / 7560.0) + t2 * (S(1.0 / 201600.0) + t2 * (S(1.0 / 5987520.0)
                                                                                       + t2 * S(691.0 / 130767436800.0))))
        if th > half:
            sh = wp.sin(half * th)
            cf = -two / (t2 * t2) + one / (S(4.0) * t2 * sh * sh) + wp.cos(half * th) / (two * t2 * th * sh)
        return cf

    @wp.func(module=MOD)
    def jlinv_apply(x: V3, v: V3):
        cr = wp.cross(x, v)
        return v - half * cr + jinv_coef(wp.length(x)) * wp.cross(x, cr)

    @wp.func(module=MOD)
    def jrinv_apply(x: V3, v: V3):
        cr = wp.cross(x, v)
        return v + half * cr + jinv_coef(wp.length(x)) * wp.cross(x, cr)

    @wp.func(module=MOD)
    def jinv_pair_c(x: V3, cf: S):
        """``jinv_pair`` with its coefficient cf = jinv_coef(|x|) given (a caller that needs it too)."""
        sk = wp.skew(x)
        sq = cf * (sk * sk)
        eye = wp.identity(n=3, dtype=S)
        return eye - half * sk + sq, eye + half * sk + sq

    @wp.func(module=MOD)
    def jinv_pair(x: V3):
        """(J_l^{-1}(x), J_r^{-1}(x)) as matrices: I -+ x^/2 + c(|x|) x^^2 (one coefficient for both)."""
        return jinv_pair_c(x, jinv_coef(wp.length(x)))

    return SimpleNamespace(qmul=qmul, qconj=qconj, qrot=qrot, tangent=tangent, director1=director1, qexp=qexp,
                           qlog=qlog, qnormalize=qnormalize, jl_apply=jl_apply, jinv_coef=jinv_coef,
                           jinv_dcoef=jinv_dcoef, jlinv_apply=jlinv_apply, jrinv_apply=jrinv_apply, jinv_pair=jinv_pair,
                           jinv_pair_c=jinv_pair_c)
