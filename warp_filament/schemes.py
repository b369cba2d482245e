"""Fixed-grid implicit schemes, registered by name.

A scheme turns the batch-wide grid into per-step weight tables that the kernel applies:
``cder[s, j]`` (derivative at tau_{s+1} from theta_{s+1}, theta_s, theta_{s-1}, ...) and
``cpred[s, j]`` (Newton predictor at tau_{s+1} from theta_s, theta_{s-1}, ...), with ``order[s]``
history points; ``predictor`` extrapolates through more of them (``npred[s]``).  Adding a scheme
is adding a function decorated with ``@scheme``.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

SCHEMES: dict[str, "Scheme"] = {}
MAX_HISTORY = 6   # kernel history depth (kernels.params.HISTORY)
# the 2D engine's Newton predictor: extrapolation through order + PREDICTOR_EXTRA history points
# where the history has them (``predictor``; a step that fails from it is retried from the scheme's
# own); 0 with thermal noise, whose rough paths an extrapolation of higher degree follows worse
# (``validate.simulate_args``).  Measured in docs/performance.md.
PREDICTOR_EXTRA = 1


@dataclass(frozen=True)
class Scheme:
    name: str
    order: int
    growth_m: int      # default ratio 1 + 1/m of the geometric start
    doc: str


def scheme(name, order, growth_m, doc):
    SCHEMES[name] = Scheme(name, order, growth_m, doc)


scheme("bdf2", 2, 64, "variable-step BDF2 (A-stable, L-stable); BDF1 on the first step")
scheme("bdf3", 3, 64, "variable-step BDF3 (A(86 deg)-stable); BDF1, BDF2 on the first steps")
scheme("bdf4", 4, 32, "variable-step BDF4 (A(73 deg)-stable); lower orders on the first steps")
scheme("bdf1", 1, 64, "implicit Euler (order 1): a robust baseline for studies")


def _lagrange_columns(nodes: np.ndarray, x: np.ndarray, derivative: bool) -> np.ndarray:
    """Weights w (S, k) with p(x_s) = sum_j w[s, j] y_j (or p'(x_s)) for the interpolant through
    (nodes[s, j], y_j), for S node sets at once: nodes (S, k), x (S,).  The products and sums run
    in the same order for every s as the scalar formula would (so the same bits)."""
    k = nodes.shape[1]
    w = np.empty(nodes.shape)

    def prod(terms):
        r = terms[0] if terms else np.ones_like(x)
        for t in terms[1:]:
            r = r * t
        return r

    for j in range(k):
        others = [m for m in range(k) if m != j]
        denom = prod([nodes[:, j] - nodes[:, m] for m in others])
        if derivative:
            num = 0
            for m in others:
                num = num + prod([x - nodes[:, l] for l in others if l != m])
        else:
            num = prod([x - nodes[:, m] for m in others])
        w[:, j] = num / denom
    return w


def tables(name: str, grid: np.ndarray):
    """(cder (S, K+1), cpred (S, K), order (S,)) for the S = len(grid) - 1 steps of ``grid``
    (tau, float64).  Vectorised over the steps of each order (8 ms for the 6129-step grid of
    Fig. 6, 0.5 s step by step) and cached on (name, the grid's bytes): a sweep's batches share
    one grid, so the tables are built once per sweep; the arrays returned are read-only."""
    if name not in SCHEMES:
        raise ValueError(f"integrator.scheme: unknown scheme {name!r}; choose one of {sorted(SCHEMES)}")
    return _tables(name, np.ascontiguousarray(grid, dtype=np.float64).tobytes())


@lru_cache(maxsize=8)
def _tables(name: str, grid_bytes: bytes):
    grid = np.frombuffer(grid_bytes, dtype=np.float64)
    p = SCHEMES[name].order
    steps = len(grid) - 1
    cder = np.zeros((steps, MAX_HISTORY))
    cpred = np.zeros((steps, MAX_HISTORY))
    order = np.minimum(p, np.arange(1, steps + 1)).astype(np.int32)  # BDF order k of step s (s+1 points of history)
    for k in np.unique(order):
        st = np.flatnonzero(order == k)
        nodes = grid[st[:, None] + 1 - np.arange(k + 1)[None, :]]      # tau_{s+1}, tau_s, ..., tau_{s+1-k}
        x = grid[st + 1]
        cder[st, : k + 1] = _lagrange_columns(nodes, x, derivative=True)
        cpred[st, :k] = _lagrange_columns(nodes[:, 1:], x, derivative=False)   # extrapolate through k points
    for arr in (cder, cpred, order):
        arr.setflags(write=False)
    return cder, cpred, order


def max_predictor_extra(name: str) -> int:
    """The most extra predictor points scheme ``name`` allows: the history ring holds MAX_HISTORY
    states, of which the scheme's order are its own."""
    return MAX_HISTORY - SCHEMES[name].order


def predictor(name: str, grid: np.ndarray, extra: int):
    """(cpx (S, K), npred (S,)): the Newton predictor at tau_{s+1}, the polynomial through the
    npred[s] = min(order[s] + extra, s + 1) points theta_s, theta_{s-1}, ... extrapolated (extra = 0:
    ``tables``' cpred and order, the same arrays).  The converged step does not depend on it; a
    closer start saves Newton iterations where the solution is smooth (docs/performance.md)."""
    if name not in SCHEMES:
        raise ValueError(f"integrator.scheme: unknown scheme {name!r}; choose one of {sorted(SCHEMES)}")
    if not 0 <= extra <= max_predictor_extra(name):
        raise ValueError(f"integrator.predictor_extra: {name} keeps {MAX_HISTORY} history points, so the "
                         f"extra predictor points must be in [0, {max_predictor_extra(name)}], got {extra}")
    return _predictor(name, np.ascontiguousarray(grid, dtype=np.float64).tobytes(), int(extra))


@lru_cache(maxsize=8)
def _predictor(name: str, grid_bytes: bytes, extra: int):
    _, cpred, order = _tables(name, grid_bytes)
    if extra == 0:
        return cpred, order
    grid = np.frombuffer(grid_bytes, dtype=np.float64)
    steps = len(grid) - 1
    npred = np.minimum(order + extra, np.arange(1, steps + 1)).astype(np.int32)
    cpx = cpred.copy()
    for k in np.unique(npred[npred != order]):
        st = np.flatnonzero((npred == k) & (npred != order))
        nodes = grid[st[:, None] - np.arange(k)[None, :]]                # tau_s, ..., tau_{s+1-k}
        cpx[st, :k] = _lagrange_columns(nodes, grid[st + 1], derivative=False)
    for arr in (cpx, npred):
        arr.setflags(write=False)
    return cpx, npred
