"""Curvature Fourier diagnostics of recorded states (numpy only).

A state q has shape (..., N+2) in the order (x_1, y_1, theta_1, alpha_2..alpha_N); alpha_j is the
joint angle between segments j-1 and j, located at the node x_j, at arc length s_j = (j-1) h,
h = 1/N.  alpha_j / h approximates the curvature kappa(s_j).

Two mode decompositions are kept, because the paper uses both and its indices are loose:

* ``curvature_amplitudes`` (k = 1..kmax; ``curvature_coefficients`` the complex A_k) and
  ``dft_amplitudes`` (all N-1): the paper's ``a_k = |A_k|``, the modulus of the discrete Fourier transform
  of the joint angles (alpha_2..alpha_N).  Index convention (numpy 0-based array, MATLAB/paper
  1-based names): ``returned[..., k-1]`` is the paper's ``a_k``, so ``returned[..., 0]`` is the
  zero-frequency term, MATLAB's ``A_1`` = the sum of the joint angles = the total turning
  theta_N - theta_1.
* ``sine_amplitudes``: the signed sine-series coefficients of the linear analysis,
  kappa(s) = sum_k b_k sin(k pi s); ``returned[..., k-1]`` is ``b_k``, k = 1..kmax.

Peak times of the early transient are fitted by ``fit_peak_law`` as T_k = T0 exp(-beta k^(1/4)).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


def _alphas(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1] < 5:
        raise ValueError(f"q must have shape (..., N+2) with N >= 3, got {q.shape}")
    return q[..., 3:]


def dft_amplitudes(q: np.ndarray) -> np.ndarray:
    """Paper's curvature Fourier amplitudes a_k = |A_k|, shape (..., N-1).

    A = numpy.fft.fft(alpha_2..alpha_N) along the last axis (length N-1, unnormalised, as MATLAB's
    ``fft``).  ``returned[..., k-1]`` is the paper's a_k (MATLAB's |A_k|):
    ``returned[..., 0]`` = a_1 = |sum_j alpha_j| = |theta_N - theta_1| (zero frequency, the total
    turning), ``returned[..., 1]`` = a_2 (one period over the filament), and so on.  Amplitudes
    k-1 and N-1-(k-1) are equal (real input)."""
    return np.abs(np.fft.fft(_alphas(q), axis=-1))


def curvature_coefficients(q: np.ndarray) -> np.ndarray:
    """The paper's complex discrete Fourier coefficients (A_1, ..., A_{N-1}) of the curvature vector
    (alpha_2, ..., alpha_N) (Sec. 3.2: "the spatial discrete Fourier transform (A_1, ..., A_{N-1})
    of the filament curvature vector, described by the angles (alpha_2, ..., alpha_N)"), shape
    (..., N-1), dimensionless (radians): A_k = sum_{j=2..N} alpha_j exp(-2 pi i (k-1)(j-2) / (N-1)),
    MATLAB's unnormalised ``fft`` with its 1-based index, so ``returned[..., k-1]`` is A_k and A_1 is
    the zero-frequency term, the total turning theta_N - theta_1."""
    return np.fft.fft(_alphas(q), axis=-1)


def curvature_amplitudes(q: np.ndarray, kmax: int | None = 20) -> np.ndarray:
    """The paper's curvature Fourier amplitudes a_k = |A_k|, k = 1..kmax (Figs. 4, 6, 7 plot these),
    shape (..., kmax): ``returned[..., k-1]`` is a_k (``curvature_coefficients``).  kmax None or
    larger than N-1 gives all N-1 amplitudes; a_k and a_{N+1-k} are equal for k >= 2 (real input),
    so the paper's k = 1..20 at N = 30 shows frequencies 0..14 and their mirrors 15..19."""
    a = np.abs(curvature_coefficients(q))
    return a if kmax is None else a[..., : int(kmax)]


def sine_amplitudes(q: np.ndarray, kmax: int = 20) -> np.ndarray:
    """Signed sine-mode coefficients b_k of kappa(s) = sum_k b_k sin(k pi s), shape (..., kmax).

    b_k = 2 sum_{j=2..N} alpha_j sin(k pi s_j), s_j = (j-1) h: the projection
    2 int_0^1 kappa(s) sin(k pi s) ds with kappa(s_j) ~ alpha_j / h and quadrature weight h.
    ``returned[..., k-1]`` is b_k, k = 1..kmax.  For k < N the discrete sines are orthogonal on the
    joints, so a state with alpha_j = h b sin(m pi s_j) gives b_m = b and b_k = 0 (k != m) exactly."""
    al = _alphas(q)
    n = al.shape[-1] + 1
    s = np.arange(1, n) / n                                   # s_j = (j-1) h, j = 2..N
    k = np.arange(1, int(kmax) + 1)
    basis = np.sin(np.pi * k[:, None] * s[None, :])           # (kmax, N-1)
    # einsum's own loops, not BLAS: each row's sums do not depend on how many rows are passed, so a
    # run's features are the same whichever batch it is classified in
    return 2.0 * np.einsum("...j,kj->...k", al, basis)


def peak_times(t: np.ndarray, amp: np.ndarray, t_max: float | None = None) -> np.ndarray:
    """Time of the maximum of each mode.

    t: (n_times,); amp: (..., n_times, K) amplitudes (time on the second-to-last axis, e.g. the
    output of ``dft_amplitudes`` on a (n_times, N+2) trajectory).  Only times t <= t_max are
    considered if t_max is given.  Returns (..., K) times (the first maximum on ties)."""
    t = np.asarray(t, dtype=np.float64)
    amp = np.asarray(amp, dtype=np.float64)
    if t.ndim != 1 or amp.ndim < 2 or amp.shape[-2] != t.shape[0]:
        raise ValueError(f"t must be (n_times,) and amp (..., n_times, K); got {t.shape}, {amp.shape}")
    keep = np.ones(t.shape, dtype=bool) if t_max is None else (t <= t_max)
    if not np.any(keep):
        raise ValueError(f"no record time <= t_max = {t_max}")
    tk, ak = t[keep], amp[..., keep, :]
    return tk[np.argmax(ak, axis=-2)]


class PeakLawFit(NamedTuple):
    """Fit of T_k = T0 exp(-beta k^(1/4)); *_err are standard errors (T0_err by the delta method,
    T0 * se(ln T0)); resid_std is the residual standard deviation of ln T_k; n the number of modes."""
    beta: float
    beta_err: float
    T0: float
    T0_err: float
    resid_std: float
    n: int


def fit_peak_law(k, T_k) -> PeakLawFit:
    """Least-squares fit of ln T_k = ln T0 - beta k^(1/4) over the given modes.

    k: (n,) mode numbers (the caller selects them, the paper uses k = 4..12); T_k: (n,) peak times,
    > 0.  Standard errors come from the regression covariance s^2 (X^T X)^-1 with
    s^2 = RSS / (n - 2); with n = 2 (an exact fit) they are NaN."""
    k = np.asarray(k, dtype=np.float64).ravel()
    y = np.asarray(T_k, dtype=np.float64).ravel()
    if k.shape != y.shape or k.size < 2:
        raise ValueError(f"k and T_k need the same length >= 2, got {k.shape}, {y.shape}")
    if np.any(~np.isfinite(y)) or np.any(y <= 0):
        raise ValueError("T_k must be finite and > 0")
    X = np.stack([np.ones_like(k), -k ** 0.25], axis=1)      # columns: ln T0, beta
    coef, *_ = np.linalg.lstsq(X, np.log(y), rcond=None)
    resid = np.log(y) - X @ coef
    dof = k.size - 2
    s2 = float(resid @ resid) / dof if dof > 0 else np.nan
    cov = s2 * np.linalg.inv(X.T @ X)
    ln_t0, beta = coef
    ln_t0_err, beta_err = np.sqrt(np.diag(cov))
    t0 = float(np.exp(ln_t0))
    return PeakLawFit(beta=float(beta), beta_err=float(beta_err), T0=t0, T0_err=t0 * float(ln_t0_err),
                      resid_std=float(np.sqrt(s2)), n=int(k.size))


def mean_peak_times(t: np.ndarray, q: np.ndarray, kmax: int = 20, *, mode: str = "dft",
                    t_max: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(k, T_k): modes k = 1..kmax and the time of the maximum of each mode during t <= t_max,
    averaged over the finite runs of q (runs, n_times, N+2) recorded at t (n_times,).

    mode "dft": the paper's a_k = |A_k| (``curvature_amplitudes``); "sine": |b_k| of the sine series
    (``sine_amplitudes``).  kmax is cut to N - 1 (the number of DFT amplitudes).  Runs with a
    non-finite record are left out; none finite is a ValueError."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 3:
        raise ValueError(f"q must be (runs, n_times, N+2), got {q.shape}")
    ok = np.all(np.isfinite(q), axis=(1, 2))
    if not np.any(ok):
        raise ValueError("no finite run to take peak times from")
    kmax = min(int(kmax), q.shape[-1] - 3)
    if mode == "dft":
        amp = curvature_amplitudes(q[ok], kmax)
    elif mode == "sine":
        amp = np.abs(sine_amplitudes(q[ok], kmax))
    else:
        raise ValueError(f"mode must be 'dft' or 'sine', got {mode!r}")
    return np.arange(1, kmax + 1), np.mean(peak_times(t, amp, t_max=t_max), axis=0)


def collapse_ordinate(T_k) -> np.ndarray:
    """The paper's Fig. 6 (right) ordinate [ln(1/T_k)]^4: for T_k = T0 exp(-beta k^(1/4)) it is
    (beta k^(1/4) - ln T0)^4, beta^4 k when T0 = 1 (T_k in the unit of t)."""
    return np.log(1.0 / np.asarray(T_k, dtype=np.float64)) ** 4
