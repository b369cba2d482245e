"""Ensemble statistics of final-shape classes: binomial proportions with Wilson score intervals.

Classes are the int codes of ``classify.CLASS_CODES`` (flip 0, loop 1, knot 2, unsettled 3).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


def wilson_interval(k, n, z: float = 1.96) -> tuple[np.ndarray, np.ndarray]:
    """Wilson score interval for a binomial proportion k / n (vectorised, broadcasting k and n).

    (p + z^2/(2n) -+ z sqrt(p (1-p) / n + z^2 / (4 n^2))) / (1 + z^2 / n), p = k / n, clipped to
    [0, 1]; z = 1.96 gives the 95 % interval.  Where n == 0 it is (0, 1) (no information).
    Returns (low, high), arrays (or numpy scalars) of the broadcast shape."""
    k = np.asarray(k, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    if np.any(k < 0) or np.any(k > n):
        raise ValueError("need 0 <= k <= n")
    z2 = float(z) ** 2
    nn = np.where(n > 0, n, 1.0)
    p = k / nn
    denom = 1.0 + z2 / nn
    centre = (p + z2 / (2.0 * nn)) / denom
    half = float(z) * np.sqrt(p * (1.0 - p) / nn + z2 / (4.0 * nn * nn)) / denom
    low = np.where(n > 0, np.clip(centre - half, 0.0, 1.0), 0.0)
    high = np.where(n > 0, np.clip(centre + half, 0.0, 1.0), 1.0)
    low = np.where(k == 0, 0.0, low)                 # exact ends (round-off would give -1e-17 / 1 - 1e-16)
    high = np.where(k == n, 1.0, high)
    return low[()], high[()]


class ClassFrequencies(NamedTuple):
    """Per-class counts (..., n_classes), the number of runs counted n (...), fractions
    counts / n, and Wilson interval bounds low, high (..., n_classes)."""
    counts: np.ndarray
    n: np.ndarray
    fractions: np.ndarray
    low: np.ndarray
    high: np.ndarray


def class_frequencies(classes, n_classes: int = 4, z: float = 1.96, *, exclude=()) -> ClassFrequencies:
    """Frequencies of each class code 0..n_classes-1 over the last axis of ``classes`` (..., runs).

    exclude: codes left out of the denominator (e.g. (3,) for fractions among settled runs); their
    counts are still reported but their fractions and intervals are NaN.  Codes outside
    0..n_classes-1 are an error."""
    c = np.asarray(classes)
    if c.ndim == 0:
        c = c[None]
    if np.any((c < 0) | (c >= n_classes)):
        raise ValueError(f"class codes must lie in 0..{n_classes - 1}")
    counts = np.sum(c[..., None] == np.arange(n_classes), axis=-2)       # (..., n_classes)
    return frequencies_from_counts(counts, z, exclude=exclude)


def frequencies_from_counts(counts, z: float = 1.96, *, exclude=()) -> ClassFrequencies:
    """``class_frequencies`` from per-class counts (..., n_classes) (e.g. a class summary JSON's)."""
    counts = np.asarray(counts)
    keep = ~np.isin(np.arange(counts.shape[-1]), np.asarray(exclude, dtype=np.int64))
    n = np.sum(counts * keep, axis=-1)
    low, high = wilson_interval(np.where(keep, counts, 0), n[..., None], z)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(n[..., None] > 0, counts / np.maximum(n[..., None], 1), np.nan)
    frac, low, high = (np.where(keep, x, np.nan) for x in (frac, np.asarray(low), np.asarray(high)))
    return ClassFrequencies(counts=counts, n=n, fractions=frac, low=low, high=high)


class ChangedFraction(NamedTuple):
    """Runs whose class differs between two classifications: changed of n compared, the
    fraction changed / n and its Wilson interval (low, high)."""
    changed: int
    n: int
    fraction: float
    low: float
    high: float


def changed_fraction(a, b, z: float = 1.96, *, ignore=()) -> ChangedFraction:
    """Fraction of runs whose class differs between ``a`` and ``b`` (runs,) (e.g. the same
    ensemble at two resolutions), with its Wilson interval.

    ignore: codes (e.g. (3,) for unsettled) such that runs having one of them in either
    classification are left out of the comparison."""
    a = np.asarray(a).ravel()
    b = np.asarray(b).ravel()
    if a.shape != b.shape:
        raise ValueError(f"a and b must have the same number of runs, got {a.size} and {b.size}")
    ign = np.asarray(ignore, dtype=np.int64)
    keep = ~(np.isin(a, ign) | np.isin(b, ign))
    n = int(keep.sum())
    k = int(np.sum(keep & (a != b)))
    low, high = wilson_interval(k, n, z)
    return ChangedFraction(changed=k, n=n, fraction=k / n if n else float("nan"), low=float(low), high=float(high))
