"""Diagnostics computed on the host from recorded states.  q has shape (..., N+2) in the order
(x_1, y_1, theta_1, alpha_2..alpha_N); lengths in L, energies in E_b / L."""
from __future__ import annotations

import numpy as np


def segment_angles(q: np.ndarray) -> np.ndarray:
    """theta_i (..., N)."""
    return np.cumsum(q[..., 2:], axis=-1)


def nodes(q: np.ndarray) -> np.ndarray:
    """Node positions x_1..x_{N+1}, shape (..., N+1, 2)."""
    th = segment_angles(q)
    h = 1.0 / th.shape[-1]
    steps = h * np.stack([np.cos(th), np.sin(th)], axis=-1)
    start = q[..., None, :2]
    return np.concatenate([start, start + np.cumsum(steps, axis=-2)], axis=-2)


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
