"""BDF weight tables (schemes.py): the vectorised build against the step-by-step loop it
replaced, bit for bit, and the caching on the grid."""
import numpy as np
import pytest

from warp_filament import schemes
from warp_filament.grid import make_grid


def loop_lagrange_weights(nodes, x, derivative):
    """The previous scalar implementation (commit cbd78b0), verbatim."""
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


def loop_tables(name, grid):
    p = schemes.SCHEMES[name].order
    steps = len(grid) - 1
    cder = np.zeros((steps, schemes.MAX_HISTORY))
    cpred = np.zeros((steps, schemes.MAX_HISTORY))
    order = np.zeros(steps, dtype=np.int32)
    for s in range(steps):
        k = min(p, s + 1)
        nodes = grid[s + 1 - k: s + 2][::-1]
        cder[s, : k + 1] = loop_lagrange_weights(nodes, grid[s + 1], derivative=True)
        kp = min(k, s + 1)
        pn = grid[s + 1 - kp: s + 1][::-1]
        cpred[s, :kp] = loop_lagrange_weights(pn, grid[s + 1], derivative=False)
        order[s] = k
    return cder, cpred, order


@pytest.mark.parametrize("name", sorted(schemes.SCHEMES))
def test_tables_equal_the_step_by_step_build(name):
    rng = np.random.default_rng(1)
    grids = [make_grid(400, 1e-18, 64, 51), make_grid(40, 1e-3, 2, 11), make_grid(8, 0.05, 2, 2),
             np.concatenate([[0.0], np.cumsum(rng.uniform(0.1, 1.0, 60))]) / 30.0,
             np.array([0.0, 1.0]), np.array([0.0, 0.5, 1.0])]
    for grid in grids:
        got, want = schemes.tables(name, grid), loop_tables(name, grid)
        for g, w in zip(got, want):
            assert g.dtype == w.dtype and g.shape == w.shape
            np.testing.assert_array_equal(g, w)
    # a predictor reproduces a polynomial of its order, the derivative weights its derivative
    cder, cpred, order = schemes.tables(name, grids[3])
    s = len(grids[3]) - 2
    k = int(order[s])
    nodes = grids[3][s + 1 - np.arange(k + 1)]
    poly = np.polynomial.Polynomial(rng.normal(size=k + 1))
    assert cder[s, : k + 1] @ poly(nodes) == pytest.approx(poly.deriv()(nodes[0]), rel=1e-6)


def test_tables_are_cached_on_the_grid_and_read_only():
    grid = make_grid(40, 1e-3, 2, 11)
    a = schemes.tables("bdf3", grid)
    b = schemes.tables("bdf3", grid.copy())
    assert all(x is y for x, y in zip(a, b))
    assert schemes.tables("bdf2", grid)[0] is not a[0]
    other = grid.copy()
    other[3] *= 1 + 1e-15
    assert schemes.tables("bdf3", other)[0] is not a[0]
    with pytest.raises(ValueError):
        a[0][0, 0] = 1.0
    with pytest.raises(ValueError, match="unknown scheme"):
        schemes.tables("bdf9", grid)


@pytest.mark.parametrize("name", sorted(schemes.SCHEMES))
def test_predictor_extrapolates_through_order_plus_extra_points(name):
    """schemes.predictor: npred[s] = min(order[s] + extra, s + 1), and its weights extrapolate
    every polynomial of degree npred[s] - 1 exactly to tau_{s+1} on a variable grid (so one degree
    more than the scheme's own predictor per extra point); extra = 0 is the scheme's predictor."""
    rng = np.random.default_rng(2)
    grid = np.concatenate([[0.0], np.cumsum(rng.uniform(0.1, 1.0, 40))]) / 20.0
    _, cpred, order = schemes.tables(name, grid)
    c0, n0 = schemes.predictor(name, grid, 0)
    assert c0 is cpred and n0 is order
    top = schemes.MAX_HISTORY - schemes.SCHEMES[name].order
    for extra in range(1, top + 1):
        cpx, npred = schemes.predictor(name, grid, extra)
        steps = np.arange(len(grid) - 1)
        np.testing.assert_array_equal(npred, np.minimum(order + extra, steps + 1))
        for s in steps:
            k = int(npred[s])
            assert np.all(cpx[s, k:] == 0.0)
            poly = np.polynomial.Polynomial(rng.normal(size=k))           # degree k - 1
            hist = poly(grid[s - np.arange(k)])                           # theta_s, theta_{s-1}, ...
            assert cpx[s, :k] @ hist == pytest.approx(poly(grid[s + 1]), rel=1e-9, abs=1e-9)
        # and a degree-k polynomial is not (the extra point is used)
        s = len(grid) - 2
        k = int(npred[s])
        poly = np.polynomial.Polynomial(np.r_[np.zeros(k), 1.0])
        assert abs(cpx[s, :k] @ poly(grid[s - np.arange(k)]) - poly(grid[s + 1])) > 1e-9
    with pytest.raises(ValueError, match="predictor_extra"):
        schemes.predictor(name, grid, top + 1)
