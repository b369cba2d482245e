"""The batch-wide time grid in rescaled time tau = t / t_final, tau in [0, 1].

``steps`` uniform steps of 1/steps, except that the first ``m + 1`` of them are replaced by a
geometric sequence of ratio about 1 + 1/m that starts at ``first_step`` and whose last step is
exactly 1/steps, so that the step size is continuous where the uniform part begins and every
uniform grid point (hence every record time that is a multiple of 1/steps) is a grid point.
The geometric start resolves the singular onset, where the buckling amplitude grows like
sqrt(Bu t) from the 1e-7 noise: each geometric step multiplies t by the same factor, so the
self-similar start is taken with the same relative accuracy from 1e-16 up.

``points``: times that must be grid points whatever the records (the classifier's settle time
``classify.SETTLE_TAU``): inside the geometric start the nearest point moves onto them (as for
record times); in the uniform part a time that is not a multiple of 1/steps is inserted as one more
grid point, splitting its uniform step in two (the variable-step schemes take any grid), so the
grid then has one step more than ``steps`` + the geometric start.
"""
from __future__ import annotations

import numpy as np


def geometric_ratio(n_steps: int, span: float) -> float:
    """Ratio r of n_steps geometric steps, the last one 1, that add up to ``span`` (in units of it)."""
    lo, hi = 1.0 + 1e-12, 4.0
    for _ in range(200):
        r = 0.5 * (lo + hi)
        total = (1.0 - r ** (-n_steps)) / (1.0 - 1.0 / r)
        lo, hi = (r, hi) if total > span else (lo, r)
    return 0.5 * (lo + hi)


def make_grid(steps: int, first_step: float = 1e-16, growth_m: int = 4, n_times: int = 2,
              points=()) -> np.ndarray:
    """Grid points tau_0 = 0 < tau_1 < ... = 1 (float64 array).

    steps: uniform steps on [0, 1]; first_step: first step (units of t_final);
    growth_m: the geometric part covers [0, (m+1)/steps] with ratio ~ 1 + 1/m;
    n_times: record times j/(n_times-1) that fall inside the geometric part are made grid points
    by moving the nearest geometric point onto them (the neighbouring steps change by < 1.5x);
    points: times in (0, 1) that must be grid points too (module docstring)."""
    if steps < growth_m + 2:
        raise ValueError(f"integrator.uniform_steps must be at least growth_m + 2 = {growth_m + 2}, got {steps}")
    dtau = 1.0 / steps
    if not 0.0 < first_step < dtau:
        raise ValueError(f"integrator.first_step must be in (0, 1/steps), got {first_step}")
    span = growth_m + 1
    r0 = 1.0 + 1.0 / growth_m
    count = int(np.ceil(np.log(dtau / first_step) / np.log(r0))) + 1
    r = geometric_ratio(count, span)
    geo = dtau * r ** (-np.arange(count)[::-1].astype(float))
    pts = np.concatenate(([0.0], np.cumsum(geo)))
    pts[-1] = span * dtau
    uniform = dtau * np.arange(span + 1, steps + 1)
    grid = np.concatenate((pts, uniform))
    grid[-1] = 1.0
    if n_times > 1:
        for want in np.linspace(0.0, 1.0, n_times):
            if 0.0 < want < pts[-1]:
                i = int(np.argmin(np.abs(grid - want)))
                grid[i] = want
    for want in points:
        want = float(want)
        if not 0.0 < want < 1.0:
            raise ValueError(f"grid point {want!r} must lie inside (0, 1)")
        i = int(np.argmin(np.abs(grid - want)))
        if abs(grid[i] - want) <= 1e-12:
            continue                                        # already a grid point (its bits kept)
        if want < pts[-1]:
            grid[i] = want                                  # the geometric start: move its nearest point
        else:
            grid = np.insert(grid, int(np.searchsorted(grid, want)), want)   # split a uniform step
    return grid


def run_grid(steps: int, first_step: float, growth_m: int, n_times: int) -> np.ndarray:
    """The grid a run integrates (2D and 3D): ``make_grid`` with the record times and the
    classifier's settle time (``classify.SETTLE_TAU``) as grid points."""
    from .classify import SETTLE_TAU

    return make_grid(steps, first_step, growth_m, n_times, points=(SETTLE_TAU,))
