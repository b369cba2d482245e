"""Parameter packs of the 3D kernels (``rod3d``): ``wp.struct``s per state precision, as
``params.packs`` for 2D; the Newton controls are 2D's ``Newton``.

    Grid3     the time grid and scheme tables: tau (K,), cder (K, P+1), cpred (K, P), order (K,)
    Runs3     per-run parameters (R,): bu, a, cc (C), gam (gamma), zeta (spin drag), tr (twist
              ratio), em (end moment M), tfin (t_final); x1 (R,) proximal ends (vec3)
    State3    what persists between launches: pq (N, R) link quaternions, hist (H, N, R) their
              ring, lamh, muh (H, R) f_N and (mu_0, mu_N, 0) rings, g0 (R,) the end constraint at
              t = 0, status, iters (R,)
    Scratch3  per-iteration work indexed [..., run]: bv, om, tg, vel (N+1), sfn, lev, phw, psp
              (N, R) vec3; res, x (M, R); jac (M, M, R), piv (M, R) (dense; else 1-sized); the
              chain's factors kv, km, kl (N, R) 3x3, kc, k0, kn (N, R) vec3 (k0, kn: held twist),
              and the same in float32 (kv32 ... kn32; with solve32, else 1-sized)
    Records3  p_out (R, T, N) quaternions, x_out (R, T, N+1) nodes, d1_out (R, T, N) directors,
              f_out (R, 6 T) end forces (f_0, f_N)
"""
import functools
from types import SimpleNamespace

import warp as wp

from .params import packs


@functools.lru_cache(maxsize=None)
def packs3d(precision: str) -> SimpleNamespace:
    """The structs of one state precision ("float64" | "float32")."""
    S = wp.float64 if precision == "float64" else wp.float32
    V3, V4, M33 = (wp.vec3d, wp.vec4d, wp.mat33d) if precision == "float64" else (wp.vec3f, wp.vec4f, wp.mat33f)
    mod = wp.get_module(f"{__name__}.{precision}")
    wp.set_module_options({"enable_backward": False}, module=mod)

    @wp.struct(None, module=mod)
    class Grid3:
        tau: wp.array(dtype=S)
        cder: wp.array2d(dtype=S)
        cpred: wp.array2d(dtype=S)
        order: wp.array(dtype=int)

    @wp.struct(None, module=mod)
    class Runs3:
        bu: wp.array(dtype=S)
        a: wp.array(dtype=S)
        cc: wp.array(dtype=S)
        gam: wp.array(dtype=S)
        zeta: wp.array(dtype=S)
        tr: wp.array(dtype=S)
        em: wp.array(dtype=S)
        tfin: wp.array(dtype=S)
        x1: wp.array(dtype=V3)

    @wp.struct(None, module=mod)
    class State3:
        pq: wp.array2d(dtype=V4)
        hist: wp.array3d(dtype=V4)
        lamh: wp.array2d(dtype=V3)
        muh: wp.array2d(dtype=V3)
        g0: wp.array(dtype=V3)
        status: wp.array(dtype=int)
        iters: wp.array(dtype=int)

    @wp.struct(None, module=mod)
    class Scratch3:
        bv: wp.array2d(dtype=V3)
        om: wp.array2d(dtype=V3)
        tg: wp.array2d(dtype=V3)
        vel: wp.array2d(dtype=V3)
        sfn: wp.array2d(dtype=V3)
        lev: wp.array2d(dtype=V3)
        phw: wp.array2d(dtype=V3)
        psp: wp.array2d(dtype=V3)
        res: wp.array2d(dtype=S)
        x: wp.array2d(dtype=S)
        jac: wp.array3d(dtype=S)
        piv: wp.array2d(dtype=int)
        kv: wp.array2d(dtype=M33)
        km: wp.array2d(dtype=M33)
        kl: wp.array2d(dtype=M33)
        kc: wp.array2d(dtype=V3)
        k0: wp.array2d(dtype=V3)
        kn: wp.array2d(dtype=V3)
        kv32: wp.array2d(dtype=wp.mat33f)
        km32: wp.array2d(dtype=wp.mat33f)
        kl32: wp.array2d(dtype=wp.mat33f)
        kc32: wp.array2d(dtype=wp.vec3f)
        k032: wp.array2d(dtype=wp.vec3f)
        kn32: wp.array2d(dtype=wp.vec3f)

    @wp.struct(None, module=mod)
    class Records3:
        p_out: wp.array3d(dtype=V4)
        x_out: wp.array3d(dtype=V3)
        d1_out: wp.array3d(dtype=V3)
        f_out: wp.array2d(dtype=S)

    return SimpleNamespace(S=S, V3=V3, V4=V4, M33=M33, Grid3=Grid3, Runs3=Runs3, State3=State3,
                           Scratch3=Scratch3, Records3=Records3, Newton=packs(precision).Newton)
