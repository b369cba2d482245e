"""Fixed-grid implicit schemes, registered by name.

A scheme turns the batch-wide grid into per-step weight tables that the kernel applies:
``cder[s, j]`` (derivative at tau_{s+1} from theta_{s+1}, theta_s, theta_{s-1}, ...) and
``cpred[s, j]`` (Newton predictor at tau_{s+1} from theta_s, theta_{s-1}, ...), with ``order[s]``
history points.  Adding a scheme is adding a function decorated with ``@scheme``.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

SCHEMES: dict[str, "Scheme"] = {}
MAX_HISTORY = 6   # kernel history depth (kernels.filament.HISTORY)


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


def _lagrange_weights(nodes: np.ndarray, x: float, derivative: bool) -> np.ndarray:
    """Weights w_j with p(x) = sum w_j y_j (or p'(x)) for the interpolant through (nodes_j, y_j)."""
    k = len(nodes)
    w = np.zeros(k)
    for j in range(k):
        others = [m for m in range(k) if m != j]
        denom = np.prod([nodes[j] - nodes[m] for m in others])
        if derivative:
            w[j] = sum(np.prod([x - nodes[l] for l in others if l != m]) for m in others) / denom
        else:
            w[j] = np.prod([x - nodes[m] for m in others]) / denom
    return w


def tables(name: str, grid: np.ndarray):
    """(cder (S, K+1), cpred (S, K), order (S,)) for the S = len(grid) - 1 steps of ``grid``
    (tau, float64).  Cached on (name, the grid's bytes): a sweep's batches share one grid, so the
    tables are built once per sweep (1 s for the 6000-step grid of Fig. 6); the arrays returned
    are read-only."""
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
    order = np.zeros(steps, dtype=np.int32)
    for s in range(steps):
        k = min(p, s + 1)                        # BDF order on this step (history s+1 points)
        nodes = grid[s + 1 - k: s + 2][::-1]     # tau_{s+1}, tau_s, ..., tau_{s+1-k}
        cder[s, : k + 1] = _lagrange_weights(nodes, grid[s + 1], derivative=True)
        kp = min(k, s + 1)                       # predictor: extrapolate through k points
        pn = grid[s + 1 - kp: s + 1][::-1]       # tau_s, ..., tau_{s+1-kp}
        cpred[s, :kp] = _lagrange_weights(pn, grid[s + 1], derivative=False)
        order[s] = k
    for arr in (cder, cpred, order):
        arr.setflags(write=False)
    return cder, cpred, order
