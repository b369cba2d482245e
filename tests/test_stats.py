"""Ensemble statistics (stats.py): Wilson intervals, class frequencies, changed fractions."""
from math import comb

import numpy as np
import pytest

from warp_filament.stats import changed_fraction, class_frequencies, wilson_interval


def test_wilson_known_values():
    lo, hi = wilson_interval(5, 10)
    assert (lo, hi) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(1.96 ** 2 / (10 + 1.96 ** 2), rel=1e-12)   # 0.2775
    lo, hi = wilson_interval(10, 10)
    assert hi == 1.0 and lo == pytest.approx(10 / (10 + 1.96 ** 2), rel=1e-12)
    # symmetric in k <-> n - k, wider for larger z, and (0, 1) with no data
    lo2, hi2 = wilson_interval(7, 23)
    lo3, hi3 = wilson_interval(16, 23)
    assert (lo2, hi2) == pytest.approx((1 - hi3, 1 - lo3), abs=1e-15)
    assert wilson_interval(7, 23, z=2.576)[0] < lo2
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        wilson_interval(11, 10)


def test_wilson_vectorised():
    k = np.array([[0, 3, 10], [1, 2, 5]])
    n = np.array([10, 10, 10])
    lo, hi = wilson_interval(k, n)
    assert lo.shape == hi.shape == (2, 3)
    for idx in np.ndindex(k.shape):
        a, b = wilson_interval(int(k[idx]), int(n[idx[1]]))
        assert (lo[idx], hi[idx]) == (a, b)
    assert np.all((lo <= k / n) & (k / n <= hi))


@pytest.mark.parametrize("p, n", [(0.5, 20), (0.3, 50), (0.1, 100), (0.02, 500)])
def test_wilson_coverage_is_near_nominal(p, n):
    """Exact coverage sum_k P(k) [p in interval(k, n)] of the 95 % interval."""
    k = np.arange(n + 1)
    lo, hi = wilson_interval(k, n)
    pmf = np.array([comb(n, int(i)) * p ** i * (1 - p) ** (n - i) for i in k])
    cover = float(np.sum(pmf * ((lo <= p) & (p <= hi))))
    assert 0.925 < cover < 0.98, cover


def test_class_frequencies():
    classes = np.array([0] * 6 + [1] * 3 + [3])
    fr = class_frequencies(classes)
    assert fr.counts.tolist() == [6, 3, 0, 1] and fr.n == 10
    np.testing.assert_allclose(fr.fractions, [0.6, 0.3, 0.0, 0.1])
    lo, hi = wilson_interval([6, 3, 0, 1], 10)
    np.testing.assert_array_equal(fr.low, lo)
    np.testing.assert_array_equal(fr.high, hi)
    # among settled runs only
    fs = class_frequencies(classes, exclude=(3,))
    assert fs.n == 9 and fs.counts[3] == 1 and np.isnan(fs.fractions[3])
    np.testing.assert_allclose(fs.fractions[:3], [6 / 9, 3 / 9, 0.0])
    # several ensembles at once along leading axes
    fb = class_frequencies(np.stack([classes, np.zeros(10, int)]))
    assert fb.counts.tolist() == [[6, 3, 0, 1], [10, 0, 0, 0]]
    with pytest.raises(ValueError):
        class_frequencies([0, 4])


def test_changed_fraction():
    a = np.array([0, 0, 1, 1, 2, 3, 1, 1, 0, 0])
    b = np.array([0, 1, 1, 1, 2, 1, 1, 2, 0, 0])
    c = changed_fraction(a, b)
    assert (c.changed, c.n) == (3, 10) and c.fraction == pytest.approx(0.3)
    assert (c.low, c.high) == pytest.approx(wilson_interval(3, 10))
    ci = changed_fraction(a, b, ignore=(3,))
    assert (ci.changed, ci.n) == (2, 9)
    same = changed_fraction(a, a)
    assert same.changed == 0 and same.low == 0.0 and 0 < same.high < 0.31
    with pytest.raises(ValueError):
        changed_fraction(a, b[:-1])
