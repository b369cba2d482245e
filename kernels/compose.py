"""Composition of the terms' ``wp.func``s into one call each, in the builder's order.

A chain of n terms is n functions, level i calling level i-1 and term i through closure variables,
so that Warp's kernel hash sees every term (functions reached only through ``wp.static`` inside an
unrolled loop are not hashed: an edited term would then load a stale cached kernel).  The arithmetic
is that of calling the terms one after the other.  ``None`` for an empty chain.
"""
import warp as wp

from .params import packs
from .status import STATUS_OK


def _named(fn, name, module):
    fn.__qualname__ = name            # Warp keys a function by its qualified name within a module
    return wp.func(fn, module=module, inline=True)


def fold_torque(ctx, fns, name):
    """g -> f_m(...f_1(g, k, tk, tprev, tnext, cc)...): joint-torque accumulators."""
    S, prev = ctx.S, None
    for i, f in enumerate(fns):
        def level(f=f, prev=prev):
            if prev is None:
                def g_(g: S, k: int, tk: S, tprev: S, tnext: S, cc: S):
                    return f(g, k, tk, tprev, tnext, cc)
            else:
                def g_(g: S, k: int, tk: S, tprev: S, tnext: S, cc: S):
                    return f(prev(g, k, tk, tprev, tnext, cc), k, tk, tprev, tnext, cc)
            return g_
        prev = _named(level(), f"{name}_{i}", ctx.module)
    return prev


def fold_stiffness(ctx, fns, name):
    """d -> f_m(...f_1(d, k, kh, kcc)...): stiffness accumulators."""
    S, prev = ctx.S, None
    for i, f in enumerate(fns):
        def level(f=f, prev=prev):
            if prev is None:
                def g_(d: S, k: int, kh: S, kcc: S):
                    return f(d, k, kh, kcc)
            else:
                def g_(d: S, k: int, kh: S, kcc: S):
                    return f(prev(d, k, kh, kcc), k, kh, kcc)
            return g_
        prev = _named(level(), f"{name}_{i}", ctx.module)
    return prev


def fold_residual(ctx, fns, name):
    """x_k -> f_m(...f_1(x_k, k, cs, sn, dtq, ctc, cpar, r)...): the effects' generalised forces in the
    residual (cs, sn: the links' cosines and sines; cpar: Effects.cpar)."""
    S, prev = ctx.S, None
    A2, A3, A1 = wp.array2d(dtype=S), wp.array3d(dtype=S), wp.array(dtype=S)
    for i, f in enumerate(fns):
        def level(f=f, prev=prev):
            if prev is None:
                def g_(xi: S, k: int, cs: A2, sn: A2, dtq: A2, ctc: A3, cpar: A1, r: int):
                    return f(xi, k, cs, sn, dtq, ctc, cpar, r)
            else:
                def g_(xi: S, k: int, cs: A2, sn: A2, dtq: A2, ctc: A3, cpar: A1, r: int):
                    return f(prev(xi, k, cs, sn, dtq, ctc, cpar, r), k, cs, sn, dtq, ctc, cpar, r)
            return g_
        prev = _named(level(), f"{name}_{i}", ctx.module)
    return prev


def fold_prepare(ctx, fns, name):
    """f_1(cs, sn, ctc, cpar, r); ...; f_m(...): the effects' per-state preparations, in order."""
    S, prev = ctx.S, None
    for i, f in enumerate(fns):
        def level(f=f, prev=prev):
            if prev is None:
                def g_(cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), ctc: wp.array3d(dtype=S),
                       cpar: wp.array(dtype=S), r: int):
                    f(cs, sn, ctc, cpar, r)
            else:
                def g_(cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), ctc: wp.array3d(dtype=S),
                       cpar: wp.array(dtype=S), r: int):
                    prev(cs, sn, ctc, cpar, r)
                    f(cs, sn, ctc, cpar, r)
            return g_
        prev = _named(level(), f"{name}_{i}", ctx.module)
    return prev


def fold_jacobian(ctx, fns, name):
    """f_1(cs, sn, ctc, cpar, jac, r); ...: the effects' terms added to a dense Jacobian, in order."""
    S, prev = ctx.S, None
    for i, f in enumerate(fns):
        def level(f=f, prev=prev):
            if prev is None:
                def g_(cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), ctc: wp.array3d(dtype=S),
                       cpar: wp.array(dtype=S), jac: wp.array3d(dtype=S), r: int):
                    f(cs, sn, ctc, cpar, jac, r)
            else:
                def g_(cs: wp.array2d(dtype=S), sn: wp.array2d(dtype=S), ctc: wp.array3d(dtype=S),
                       cpar: wp.array(dtype=S), jac: wp.array3d(dtype=S), r: int):
                    prev(cs, sn, ctc, cpar, jac, r)
                    f(cs, sn, ctc, cpar, jac, r)
            return g_
        prev = _named(level(), f"{name}_{i}", ctx.module)
    return prev


def fold_total(ctx, fns, name):
    """cpar -> f_1(cpar) + ... + f_m(cpar): the effects' total forces on the filament (V2), for the
    force balance of free ends and the end forces of the rate solve; one term is its own total (no
    addition)."""
    S, prev = ctx.S, None
    for i, f in enumerate(fns):
        def level(f=f, prev=prev):
            if prev is None:
                def g_(cpar: wp.array(dtype=S)):
                    return f(cpar)
            else:
                def g_(cpar: wp.array(dtype=S)):
                    return prev(cpar) + f(cpar)
            return g_
        prev = _named(level(), f"{name}_{i}", ctx.module)
    return prev


def fold_start(ctx, fns, name):
    """(eff, seed, s, dt, gm, hist, slot, dtq, r) -> f_1(...) + ... + f_m(...): the effects' step-start
    hooks (forces drawn once per step on the angles hist[slot], e.g. thermal.py's Brownian forces into
    its scratch dtq), each returning its total force on the filament (V2), summed."""
    S, prev = ctx.S, None
    Effects, A2, A3 = packs(ctx.precision).Effects, wp.array2d(dtype=S), wp.array3d(dtype=S)
    for i, f in enumerate(fns):
        def level(f=f, prev=prev):
            if prev is None:
                def g_(eff: Effects, seed: int, s: int, dt: S, gm: S, hist: A3, slot: int, dtq: A2, r: int):
                    return f(eff, seed, s, dt, gm, hist, slot, dtq, r)
            else:
                def g_(eff: Effects, seed: int, s: int, dt: S, gm: S, hist: A3, slot: int, dtq: A2, r: int):
                    return prev(eff, seed, s, dt, gm, hist, slot, dtq, r) + f(eff, seed, s, dt, gm, hist, slot, dtq, r)
            return g_
        prev = _named(level(), f"{name}_{i}", ctx.module)
    return prev


def fold_check(ctx, fns, name):
    """(th, cs, sn, ctc, cpar, r) -> the first of f_1(...), ..., f_m(...) that is not STATUS_OK (else
    STATUS_OK): the effects' checks of a converged step (cs, sn: its cos, sin), e.g. contact.py's
    crossing; a status other than STATUS_OK stops the run with it."""
    S, prev = ctx.S, None
    A2, A3, A1 = wp.array2d(dtype=S), wp.array3d(dtype=S), wp.array(dtype=S)
    for i, f in enumerate(fns):
        def level(f=f, prev=prev):
            if prev is None:
                def g_(th: A2, cs: A2, sn: A2, ctc: A3, cpar: A1, r: int):
                    return f(th, cs, sn, ctc, cpar, r)
            else:
                def g_(th: A2, cs: A2, sn: A2, ctc: A3, cpar: A1, r: int):
                    code = prev(th, cs, sn, ctc, cpar, r)
                    if code == STATUS_OK:
                        code = f(th, cs, sn, ctc, cpar, r)
                    return code
            return g_
        prev = _named(level(), f"{name}_{i}", ctx.module)
    return prev
