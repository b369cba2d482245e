"""Diagnostics computed on the host from recorded states.  q has shape (..., N+2) in the order
(x_1, y_1, theta_1, alpha_2..alpha_N); lengths in L, energies in E_b / L."""
from __future__ import annotations

import numpy as np


def segment_angles(q: np.ndarray) -> np.ndarray:
    """theta_i (..., N)."""
    return np.cumsum(q[..., 2:], axis=-1)


def chain_nodes(x1: np.ndarray, tangents: np.ndarray) -> np.ndarray:
    """Nodes x_1..x_{N+1} (..., N+1, dim) of a chain of N links of length h = 1/N (L) along the unit
    tangents (..., N, dim) from x1 (..., dim): x_{i+1} = x_i + h t_i, float64, a running sum along
    the links (each run's nodes depend on its own values only, whatever the batch)."""
    t = np.asarray(tangents, dtype=np.float64)
    start = np.asarray(x1, dtype=np.float64)[..., None, :]
    return np.concatenate([start, start + np.cumsum((1.0 / t.shape[-2]) * t, axis=-2)], axis=-2)


def nodes_from_angles(theta: np.ndarray, x1: np.ndarray) -> np.ndarray:
    """Planar nodes (..., N+1, 2) from the segment angles theta (..., N) (rad) and the proximal end
    x1 (..., 2) (L): ``chain_nodes`` with t_i = (cos theta_i, sin theta_i).  The one home of the node
    positions that classes, diagnostics and the stores' /nodes are computed from."""
    th = np.asarray(theta, dtype=np.float64)
    start = np.asarray(x1, dtype=np.float64)
    n = th.shape[-1]
    out = np.empty(th.shape[:-1] + (n + 1, 2))
    comp = np.empty_like(th)
    for c, f in ((0, np.cos), (1, np.sin)):          # each component along the links (contiguous), in place:
        f(th, out=comp)                              # the bits of chain_nodes, 4x faster at sweep size
        np.multiply(1.0 / n, comp, out=comp)
        np.cumsum(comp, axis=-1, out=comp)
        out[..., 0, c] = start[..., c]
        np.add(start[..., c, None], comp, out=out[..., 1:, c])
    return out


def nodes(q: np.ndarray) -> np.ndarray:
    """Node positions x_1..x_{N+1} (..., N+1, 2) of states q (..., N+2) (``nodes_from_angles``)."""
    q = np.asarray(q, dtype=np.float64)
    return nodes_from_angles(segment_angles(q), q[..., :2])


def elastic_energy(q: np.ndarray, clamp: float = 0.0) -> np.ndarray:
    """E = sum_j alpha_j^2 / (2h) + C theta_1^2 / 2, shape (...)."""
    n = q.shape[-1] - 2
    return 0.5 * n * np.sum(q[..., 3:] ** 2, axis=-1) + 0.5 * clamp * q[..., 2] ** 2


def end_error(q: np.ndarray, t: np.ndarray, bu: float, a: float) -> np.ndarray:
    """|x_end(t) - prescribed|, (..., n_times, 2) for the proximal and distal ends, relative to t = 0."""
    x = nodes(q)
    p0 = x[..., :1, 0, :] + np.stack([(1 - a) * bu * t, 0 * t], axis=-1)
    pn = x[..., :1, -1, :] + np.stack([-(1 + a) * bu * t, 0 * t], axis=-1)
    return np.stack([np.linalg.norm(x[..., 0, :] - p0, axis=-1), np.linalg.norm(x[..., -1, :] - pn, axis=-1)],
                    axis=-1)
