"""Final-shape classification of an ensemble: flip, loop, knot (or unsettled).

A state q has shape (..., N+2) = (x_1, y_1, theta_1, alpha_2..alpha_N) (see ``diagnostics``).

Two criteria are provided so that they can be compared:

``classify`` (geometric, the default): counts the proper self-crossings of the final polyline.

    unsettled  status != 0, any non-finite value in the run's records, the crossing count differs
               between the last two records, or the shape still moves at t_final faster than
               ``settle_tol`` (see below);
    loop       exactly one self-crossing;
    knot       two or more self-crossings, or none but a curvature that changes sign so much that
               the net turning is less than ``u_ratio`` of the total absolute turning (an S-shape:
               the paper's "knot" after "partial untangling", whose first Fourier mode a_1 nearly
               vanishes; u_ratio = 0 turns this off and gives the bare crossing-count rule);
    flip       no self-crossing and a one-signed, U-shaped (arch) curvature:
               |theta_N - theta_1| >= u_ratio * sum_j |alpha_j|.

    Codes: CLASS_CODES = {'flip': 0, 'loop': 1, 'knot': 2, 'unsettled': 3}.

    Settling.  The ends are driven until t_final, so the nodes always move; the imposed end
    translation is removed by measuring the shape through its segment angles theta_i (invariant
    under translation).  The settle rate is max_i |theta_i(t_n) - theta_i(t_{n-1})| / (tau_n -
    tau_{n-1}) between the last two records, tau = t / t_final the rescaled time, in radians per
    unit rescaled time.  Default settle_tol = 20: runs that follow the drive (flips, loops and
    S-shapes of the a = 0 ensembles at Bu = 0.5..1e4, N = 30) have rates 4..13 over the last
    0.01 or 0.1 of the run, from the drive itself tightening the loop or opening the arch; a loop
    that is unwinding into a flip at t_final, or a knot still untangling, has 30 or more.

``fourier_class`` (the paper's Fourier criterion): thresholds on the final a_1 = |theta_N - theta_1|
(``fourier.dft_amplitudes(q)[..., 0]``), see its docstring.
"""
from __future__ import annotations

import numpy as np

from .diagnostics import nodes, segment_angles
from .fourier import dft_amplitudes, sine_amplitudes

CLASS_CODES = {"flip": 0, "loop": 1, "knot": 2, "unsettled": 3}
CLASS_NAMES = tuple(sorted(CLASS_CODES, key=CLASS_CODES.get))

SETTLE_TOL = 20.0     # rad per unit rescaled time (module docstring)
U_RATIO = 0.5         # |net turning| / total |turning| above which a crossing-free shape is a U (flip)
TOUCH_TOL = 1e-12     # |orientation| (length^2) at or below which a point counts as on a line


def _orient(a, b, c):
    """z of (b - a) x (c - a), broadcasting over leading axes; points have a last axis of 2."""
    return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])


def _strictly_opposite(p, q, tol):
    return ((p > tol) & (q < -tol)) | ((p < -tol) & (q > tol))


def self_crossings(xy: np.ndarray, tol: float = TOUCH_TOL) -> np.ndarray:
    """Number of proper intersections between non-adjacent segments of a polyline.

    xy: (..., M, 2) nodes of a polyline of M-1 segments; returns an int array (...).  Segments i and
    j (j >= i+2) cross properly when the endpoints of each lie strictly on opposite sides of the
    other's line: every one of the four orientations (b-a) x (c-a) is beyond ``tol`` (in length^2)
    and of opposite sign for each pair.  Touching, collinear overlap and a crossing through a node
    (an orientation within tol of 0) are never counted, the same way for every pair; adjacent
    segments (i, i+1) share a node and are never compared."""
    xy = np.asarray(xy, dtype=np.float64)
    if xy.ndim < 2 or xy.shape[-1] != 2:
        raise ValueError(f"xy must have shape (..., M, 2), got {xy.shape}")
    m = xy.shape[-2]
    if m < 4:
        return np.zeros(xy.shape[:-2], dtype=np.int64)
    i, j = np.triu_indices(m - 1, k=2)
    a, b = xy[..., i, :], xy[..., i + 1, :]
    c, d = xy[..., j, :], xy[..., j + 1, :]
    hit = (_strictly_opposite(_orient(a, b, c), _orient(a, b, d), tol)
           & _strictly_opposite(_orient(c, d, a), _orient(c, d, b), tol))
    return np.sum(hit, axis=-1).astype(np.int64)


def features(q: np.ndarray) -> dict:
    """Per-state shape features of q (..., N+2) (final states (runs, N+2) for an ensemble).

    Each value has shape (...):
      crossings   proper self-crossings of the node polyline (``self_crossings``)
      turning     theta_N - theta_1 = sum alpha_j (rad, signed)
      abs_turning sum |alpha_j| (rad)
      u_ratio     |turning| / abs_turning in [0, 1]: 1 for one-signed curvature (arch, loop)
      dft_a1      paper's a_1 = |A_1| (zero frequency, = |turning|), dft_a2 = a_2
      sine_b1..3  signed sine coefficients b_1, b_2, b_3 (``fourier.sine_amplitudes``)
      end_gap     x_{N+1} - x_1 (L)"""
    q = np.asarray(q, dtype=np.float64)
    th = segment_angles(q)
    xy = nodes(q)
    dft = dft_amplitudes(q)
    b = sine_amplitudes(q, kmax=3)
    turning = th[..., -1] - th[..., 0]
    abs_turning = np.sum(np.abs(q[..., 3:]), axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(abs_turning > 0, np.abs(turning) / abs_turning, 1.0)
    return {
        "crossings": self_crossings(xy),
        "turning": turning,
        "abs_turning": abs_turning,
        "u_ratio": ratio,
        "dft_a1": dft[..., 0],
        "dft_a2": dft[..., 1],
        "sine_b1": b[..., 0],
        "sine_b2": b[..., 1],
        "sine_b3": b[..., 2],
        "end_gap": xy[..., -1, 0] - xy[..., 0, 0],
    }


def settle_rate(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Shape change rate at the end of each run: max_i |Delta theta_i| / Delta tau between the last
    two records, tau = t / t_final (rad per unit rescaled time).  t: (n_times,) or (runs, n_times);
    q: (runs, n_times, N+2).  Returns (runs,)."""
    t = np.asarray(t, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 3 or q.shape[1] < 2:
        raise ValueError(f"q must be (runs, n_times >= 2, N+2), got {q.shape}")
    t = np.broadcast_to(t, q.shape[:2])
    dtau = (t[:, -1] - t[:, -2]) / t[:, -1]
    th = segment_angles(q[:, -2:])
    return np.max(np.abs(th[:, 1] - th[:, 0]), axis=-1) / dtau


def classify(t: np.ndarray, q: np.ndarray, status: np.ndarray | None = None, *,
             settle_tol: float = SETTLE_TOL, u_ratio: float = U_RATIO) -> tuple[np.ndarray, dict]:
    """Classify the final shape of each run of an ensemble (rule and codes: module docstring).

    t: (n_times,) or (runs, n_times) record times (t[..., -1] = t_final > 0); q: (runs, n_times,
    N+2) records, n_times >= 2; status: (runs,) engine codes (0 = ok) or None.
    Returns (classes (runs,) int codes of CLASS_CODES, features dict): ``features`` of the final
    states plus 'crossings_prev' (crossings at the previous record), 'settle_rate' (rad per unit
    rescaled time) and 'finite' (bool)."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 3 or q.shape[1] < 2:
        raise ValueError(f"q must be (runs, n_times >= 2, N+2), got {q.shape}")
    runs = q.shape[0]
    status = np.zeros(runs, dtype=np.int64) if status is None else np.asarray(status).reshape(runs)
    finite = np.all(np.isfinite(q), axis=(1, 2))
    qf = np.where(finite[:, None, None], q, 0.0)              # keep NaN out of the features
    feat = features(qf[:, -1])
    feat["crossings_prev"] = self_crossings(nodes(qf[:, -2]))
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = settle_rate(t, qf)
    feat["settle_rate"] = np.where(finite, rate, np.nan)
    feat["finite"] = finite
    for key in feat:
        if key not in ("crossings", "crossings_prev", "finite"):
            feat[key] = np.where(finite, feat[key], np.nan)

    c = feat["crossings"]
    u_shape = feat["u_ratio"] >= u_ratio
    cls = np.where(c >= 2, CLASS_CODES["knot"],
                   np.where(c == 1, CLASS_CODES["loop"],
                            np.where(u_shape, CLASS_CODES["flip"], CLASS_CODES["knot"])))
    unsettled = ((status != 0) | ~finite | (feat["crossings_prev"] != c)
                 | ~(np.nan_to_num(rate, nan=np.inf) <= settle_tol))
    cls = np.where(unsettled, CLASS_CODES["unsettled"], cls).astype(np.int64)
    return cls, feat


FOURIER_KNOT_A1 = np.pi / 4   # a_1 below this: first mode "nearly vanishing" (knot)
FOURIER_LOOP_A1 = np.pi       # a_1 from here (one full turn of the tangent, ~2 pi): loop
FOURIER_MULTI_A1 = 3 * np.pi  # a_1 from here (two or more turns, ~4 pi): knot


def fourier_class(q: np.ndarray, *, knot_a1: float = FOURIER_KNOT_A1, loop_a1: float = FOURIER_LOOP_A1,
                  multi_a1: float = FOURIER_MULTI_A1) -> np.ndarray:
    """The paper's Fourier criterion on final states q (..., N+2): thresholds on
    a_1 = |A_1| = |theta_N - theta_1| (``dft_amplitudes(q)[..., 0]``), returning CLASS_CODES (...):

        a_1 <  knot_a1 (pi/4)          knot   (first mode nearly vanishes: a multi-crossing or
                                               untangled S-shape with net turning ~ 0)
        knot_a1 <= a_1 < loop_a1 (pi)  flip   (U / arch: the tangent turns by less than a half turn;
                                               ~1.82 rad when the ends have crossed by 0.8 L)
        loop_a1 <= a_1 < multi_a1 (3pi) loop  (one full turn, ~2 pi)
        a_1 >= multi_a1                knot   (a curl of two or more turns)
        non-finite                     unsettled

    It uses no crossing count, so it can be compared with ``classify``."""
    a1 = dft_amplitudes(np.asarray(q, dtype=np.float64))[..., 0]
    cls = np.full(a1.shape, CLASS_CODES["unsettled"], dtype=np.int64)
    fin = np.isfinite(a1)
    cls[fin & (a1 < knot_a1)] = CLASS_CODES["knot"]
    cls[fin & (a1 >= knot_a1) & (a1 < loop_a1)] = CLASS_CODES["flip"]
    cls[fin & (a1 >= loop_a1) & (a1 < multi_a1)] = CLASS_CODES["loop"]
    cls[fin & (a1 >= multi_a1)] = CLASS_CODES["knot"]
    return cls
