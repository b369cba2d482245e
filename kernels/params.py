"""Parameter packs of the kernels: ``wp.struct``s per precision instead of positional lists.

    Grid     the batch's time grid and scheme tables (tau, D, p per grid point; BDF weights)
    Runs     per-run parameters (Bu, a, C, gamma, t_final, x_1(0), noise seeds)
    State    what persists between launches (angles, history rings, end forces, status)
    Scratch  per-iteration work arrays, indexed [..., run]
    Effects  the batch's effect parameters (flow gradient, kT, contact range and strength), packed
             by ``warp_filament.effects`` from its registry
    Newton   the Newton iteration's controls

Shapes (R runs, N segments, H = HISTORY, K grid points, P = max scheme order): Grid.tau, dsp, spd
(K,), cder (K, P+1), cpred, cpx (K, P) (the predictor through order, npred
(K,) points), order, npred; Runs.bu, a, cc, gam, tfin (R,), x1 (2, R), seeds (R,);
State.th (N, R), hist (H, N, R), lam, xs (H, 2, R), g0 (2, R), status, iters (R,); Scratch: (N, R)
vectors, res, x (N+2, R), jac (factor shape, R), piv, ctc (5, N+1, R) with contact else (1, 1, 1);
Effects.flw (4,) = G row-major (1/tau), kt (E_b / L), cpar (4,) = (contact range L, contact strength
E_b / L, body force fx, fy E_b / L^3).
"""

import functools
from types import SimpleNamespace

import warp as wp

HISTORY = 6            # depth of the theta history ring (BDF up to order 5 + its predictor)


@functools.lru_cache(maxsize=None)
def packs(precision: str) -> SimpleNamespace:
    """The structs of one scalar precision ("float64" or "float32")."""
    S = wp.float64 if precision == "float64" else wp.float32
    mod = wp.get_module(f"{__name__}.{precision}")
    wp.set_module_options({"enable_backward": False}, module=mod)

    @wp.struct(None, module=mod)
    class Grid:
        tau: wp.array(dtype=S)
        dsp: wp.array(dtype=S)
        spd: wp.array(dtype=S)
        cder: wp.array2d(dtype=S)
        cpred: wp.array2d(dtype=S)
        cpx: wp.array2d(dtype=S)
        order: wp.array(dtype=int)
        npred: wp.array(dtype=int)

    @wp.struct(None, module=mod)
    class Runs:
        bu: wp.array(dtype=S)
        a: wp.array(dtype=S)
        cc: wp.array(dtype=S)
        gam: wp.array(dtype=S)
        tfin: wp.array(dtype=S)
        x1: wp.array2d(dtype=S)
        seeds: wp.array(dtype=int)

    @wp.struct(None, module=mod)
    class State:
        th: wp.array2d(dtype=S)
        hist: wp.array3d(dtype=S)
        lam: wp.array3d(dtype=S)
        xs: wp.array3d(dtype=S)
        g0: wp.array2d(dtype=S)
        status: wp.array(dtype=int)
        iters: wp.array(dtype=int)

    @wp.struct(None, module=mod)
    class Scratch:
        om: wp.array2d(dtype=S)
        bvec: wp.array2d(dtype=S)
        cs: wp.array2d(dtype=S)
        sn: wp.array2d(dtype=S)
        fx: wp.array2d(dtype=S)
        fy: wp.array2d(dtype=S)
        tq: wp.array2d(dtype=S)
        dfx: wp.array2d(dtype=S)
        dfy: wp.array2d(dtype=S)
        dtq: wp.array2d(dtype=S)
        res: wp.array2d(dtype=S)
        x: wp.array2d(dtype=S)
        jac: wp.array3d(dtype=S)
        piv: wp.array2d(dtype=int)
        ctc: wp.array3d(dtype=S)

    @wp.struct(None, module=mod)
    class Effects:
        flw: wp.array(dtype=S)
        kt: S
        cpar: wp.array(dtype=S)

    @wp.struct(None, module=mod)
    class Newton:
        max_newton: int
        rtol: S
        keep: S
        rate_test: int

    return SimpleNamespace(S=S, Grid=Grid, Runs=Runs, State=State, Scratch=Scratch, Effects=Effects, Newton=Newton)


def fill(cls, **fields):
    """An instance of the struct ``cls`` with ``fields`` set (every field must be given)."""
    inst = cls()
    missing = set(cls.vars) - set(fields)
    if missing:
        raise TypeError(f"{cls.key}: missing fields {sorted(missing)}")
    for key, value in fields.items():
        setattr(inst, key, value)
    return inst
