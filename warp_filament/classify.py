"""Final-shape classification of an ensemble: flip, loop, knot (or unsettled).

A state q has shape (..., N+2) = (x_1, y_1, theta_1, alpha_2..alpha_N) (see ``diagnostics``).
Class codes: CLASS_CODES = {'flip': 0, 'loop': 1, 'knot': 2, 'unsettled': 3} for planar filaments,
and 'pseudo_knot': 4, 'true_knot': 5 of the 3D classes (``topology.classify``: flip, loop,
pseudo_knot, true_knot, unsettled), the one table of codes; CLASS_NAMES: the planar ones, by code.

Two criteria are provided so that they can be compared.

``classify`` (geometric): proper self-crossings c of the final node polyline, plus the ratio
u = |theta_N - theta_1| / sum_j |alpha_j| (net over total turning: 1 for one-signed curvature).

    unsettled  status != 0; any non-finite value in the run's records; the class by the rules
               below (or the crossing count) differs between the last two records; or the shape
               still moves faster than the drive carries it: settle_ratio > settle_tol (below);
    loop       c == 1;
    knot       c >= 2, or c == 0 with u < u_ratio: an S-shaped filament whose curvature changes
               sign, left by a multi-crossing knot that untangled (the paper's "knot ... before
               partial untangling", whose first Fourier mode a_1 = |theta_N - theta_1| nearly
               vanishes).  u_ratio = 0 switches this off: the bare crossing-count rule;
    flip       c == 0 and u >= u_ratio: the U-shape / arch left after the transient loop.

    Defaults, measured on a = 0 ensembles (N = 30, t_final = 0.9 / Bu, Bu = 0.5..1e4, 24 runs per
    Bu, 11, 101 and 1001 records): flips and loops have u = 1.00, S-shapes u <= 0.13, so
    U_RATIO = 0.5 sits far from both.

    Settling.  The ends are driven up to t_final, so nodes always move.  The imposed end motion is
    removed by working relative to the proximal end x_1 and in units of the distal end's imposed
    motion: settle_ratio = max_j |Delta (x_j - x_1)| / |Delta (x_{N+1} - x_1)| over the last two
    records (the denominator is 2 Bu Delta t, i.e. 2 Bu t_final = 1.8 L per unit rescaled time for
    the default t_final), or the smaller residual left when the best rigid rotation + translation
    of the whole shape is removed (the shape in its body frame; ``settle_ratio``): a loop that an
    asymmetric drive carries round as a whole is settled.  Shapes carried along by the drive (flips, tightening loops,
    S-shapes) end with ratios 1.0..1.8 at any of those record spacings; a loop snapping open into
    a flip moves nodes 20..110 times faster than the drive.  SETTLE_TOL = 3: a node moving more
    than three times as fast as the driven end is in a transition of its own.  The segment-angle
    rate was rejected as a measure: a tightening loop near t_final reaches 50 rad per unit tau,
    as fast as a knot untangling.  The previous-record checks depend on the record spacing: with
    11 records, S-shapes at Bu = 3e3..1e4 that untangled between tau = 0.9 and 1 are unsettled,
    with 101 records they are knots.

    The settle state.  So that a class is a property of the run and not of how often it is saved,
    the engine records, besides the user's ``[output] times``, the state at the fixed settle time
    tau_s = SETTLE_TAU = 0.98 (a grid point of every run: ``grid.make_grid``'s ``points``), returned as
    ``BatchResult.settle_q`` and stored as /settle_q; every store classifies from (settle state,
    final state) (``settle_records``), which is the previous rule "the last two records" for the
    paper's 51-record files (tau = 0.98 and 1), whatever ``output.times`` is.  ``classify`` itself
    takes the last two records of what it is given.

Contact-aware class (``classify(..., contact_range=r)``, for runs with steric contact, whose loops
cannot close by a crossing): a crossing-free, one-signed shape whose tangent has turned by at least
WRAP_TURNING = 3 pi / 2 and that touches itself (at least one steric pair, interior node against
interior segment more than one link away, closer than the contact range r: feature 'touching') is
a loop closed by contact, not a flip; the other rules are unchanged.  Run and sweep stores of
scenes with contact are classified so.

``fourier_class`` (the paper's Fourier criterion): thresholds on the final a_1 = |theta_N - theta_1|
(``fourier.dft_amplitudes(q)[..., 0]``) alone, see its docstring.
"""
from __future__ import annotations

import numpy as np

from .diagnostics import nodes, segment_angles
from .fourier import dft_amplitudes, sine_amplitudes

CLASS_CODES = {"flip": 0, "loop": 1, "knot": 2, "unsettled": 3, "pseudo_knot": 4, "true_knot": 5}
CLASS_NAMES = ("flip", "loop", "knot", "unsettled")       # planar classes, CLASS_NAMES[code]
CLASS_NAMES_3D = ("flip", "loop", "pseudo_knot", "true_knot", "unsettled")   # 3D classes (topology.classify)


def store_class_names(f) -> tuple:
    """The class names of an open run or sweep store ``f`` (h5py): the 3D ones for a 3D store (it holds
    /quaternions), else the planar ones; their codes are CLASS_CODES[name]."""
    return CLASS_NAMES_3D if "quaternions" in f else CLASS_NAMES

SETTLE_TAU = 0.98     # tau of the settle state the engine records in every run (module docstring)
SETTLE_TOL = 3.0      # node speed relative to x_1, in units of the imposed end speed (module docstring)
U_RATIO = 0.5         # |net turning| / total |turning| above which a crossing-free shape is a U (flip)
WRAP_TURNING = 1.5 * np.pi   # |theta_N - theta_1| from which a touching shape is wrapped round (contact loop)
MOVE_TOL = 1e-12      # node displacement (L) below which nothing moved (round-off of the records)
TOUCH_TOL = 1e-12     # |orientation| (length^2) at or below which a point counts as on a line


def self_crossings(xy: np.ndarray, tol: float = TOUCH_TOL, block: int = 1 << 16) -> np.ndarray:
    """Number of proper intersections between non-adjacent segments of a polyline.

    xy: (..., M, 2) nodes of a polyline of M-1 segments; returns an int array (...).  Segments i and
    j (j >= i+2) cross properly when the endpoints of each lie strictly on opposite sides of the
    other's line: every one of the four orientations (b-a) x (c-a) is beyond ``tol`` (in length^2)
    and of opposite sign for each pair.  Touching, collinear overlap and a crossing through a node
    (an orientation within tol of 0) are never counted, the same way for every pair; adjacent
    segments (i, i+1) share a node and are never compared; a NaN orientation never counts.

    Vectorised over the leading axes: the orientation of every node k relative to every segment i,
    o[i, k] = (x_{i+1} - x_i) x (x_k - x_i) ((M-1) M values per polyline, the same arithmetic as a
    pairwise test, so the same bits), gives its sign s[i, k] in {-1, 0, 1}; segment j straddles the
    line of segment i when s[i, j] s[i, j+1] = -1, and the pair crosses when each straddles the
    other's line.  Polylines are processed in groups of about ``block`` / M^2 so that the
    temporaries stay near ``block`` elements."""
    xy = np.asarray(xy, dtype=np.float64)
    if xy.ndim < 2 or xy.shape[-1] != 2:
        raise ValueError(f"xy must have shape (..., M, 2), got {xy.shape}")
    m = xy.shape[-2]
    lead = xy.shape[:-2]
    if m < 4:
        return np.zeros(lead, dtype=np.int64)
    flat = xy.reshape(-1, m, 2)
    out = np.empty(flat.shape[0], dtype=np.int64)
    pairs = np.triu(np.ones((m - 1, m - 1), dtype=bool), k=2)          # (i, j), j >= i + 2
    step = max(1, block // (m * m))
    for lo in range(0, flat.shape[0], step):
        x, y = flat[lo:lo + step, :, 0], flat[lo:lo + step, :, 1]       # (g, M)
        ax, ay = x[:, :-1, None], y[:, :-1, None]                       # segment starts (g, M-1, 1)
        dx, dy = x[:, 1:, None] - ax, y[:, 1:, None] - ay               # b - a
        with np.errstate(invalid="ignore"):                             # inf - inf: NaN, never counts
            o = dx * (y[:, None, :] - ay) - dy * (x[:, None, :] - ax)   # (g, M-1, M)
        sign = (o > tol).astype(np.int8) - (o < -tol).astype(np.int8)
        straddle = (sign[:, :, :-1] * sign[:, :, 1:]) < 0               # (g, seg i, seg j)
        hit = straddle & straddle.transpose(0, 2, 1) & pairs
        out[lo:lo + step] = np.count_nonzero(hit.reshape(hit.shape[0], -1), axis=1)
    return out.reshape(lead)


def _turning(q: np.ndarray):
    """(turning, abs_turning, u_ratio) of states q (..., N+2), each (...): see ``features``."""
    th = segment_angles(q)
    turning = th[..., -1] - th[..., 0]
    abs_turning = np.sum(np.abs(q[..., 3:]), axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(abs_turning > 0, np.abs(turning) / abs_turning, 1.0)
    return turning, abs_turning, ratio


def touching_pairs(xy: np.ndarray, reach: float) -> np.ndarray:
    """Number of steric pairs closer than ``reach`` (L) in each polyline xy (..., N+1, 2): interior
    node p and interior segment i more than one link away, the pairs the contact effect acts on
    (``reference.contact_pairs``), with the node-to-segment distance."""
    from .reference import contact_pairs

    xy = np.asarray(xy, dtype=np.float64)
    p, i = contact_pairs(xy.shape[-2] - 1)
    a, b, x = xy[..., i, :], xy[..., i + 1, :], xy[..., p, :]
    seg, w = b - a, x - a
    s = np.clip(np.sum(w * seg, axis=-1) / np.maximum(np.sum(seg * seg, axis=-1), 1e-300), 0.0, 1.0)
    d = np.linalg.norm(w - s[..., None] * seg, axis=-1)
    return np.sum(d < reach, axis=-1)


def features(q: np.ndarray, xy: np.ndarray | None = None) -> dict:
    """Per-state shape features of q (..., N+2) (final states (runs, N+2) for an ensemble);
    xy: its nodes (..., N+1, 2) if already computed (``diagnostics.nodes(q)``).

    Each value has shape (...):
      crossings   proper self-crossings of the node polyline (``self_crossings``)
      turning     theta_N - theta_1 = sum alpha_j (rad, signed)
      abs_turning sum |alpha_j| (rad)
      u_ratio     |turning| / abs_turning in [0, 1]: 1 for one-signed curvature (arch, loop)
      dft_a1      paper's a_1 = |A_1| (zero frequency, = |turning|), dft_a2 = a_2
      sine_b1..3  signed sine coefficients b_1, b_2, b_3 (``fourier.sine_amplitudes``)
      end_gap     x_{N+1} - x_1 (L)"""
    q = np.asarray(q, dtype=np.float64)
    xy = nodes(q) if xy is None else xy
    dft = dft_amplitudes(q)
    b = sine_amplitudes(q, kmax=3)
    turning, abs_turning, ratio = _turning(q)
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


def settle_records(tau, q, settle_q, settle_tau: float = SETTLE_TAU):
    """(t, q2) to give ``classify``: the settle state and the final state as two records.

    tau: (n_times,) record times (tau units; tau[-1] = 1, the final state q[:, -1]); q (runs,
    n_times, N+2) the records (at least the final one); settle_q (runs, N+2) the state at
    ``settle_tau`` (``BatchResult.settle_q``, a store's /settle_q).  Returns t = (settle_tau,
    tau[-1]) (2,) and q2 (runs, 2, N+2)."""
    q = np.asarray(q, dtype=np.float64)
    settle_q = np.asarray(settle_q, dtype=np.float64)
    if settle_q.shape != (q.shape[0], q.shape[-1]):
        raise ValueError(f"settle_q must be (runs, N+2) = {(q.shape[0], q.shape[-1])}, got {settle_q.shape}")
    t = np.array([float(settle_tau), float(np.asarray(tau).reshape(-1)[-1])])
    return t, np.stack([settle_q, q[:, -1]], axis=1)


def _node_moves(x: np.ndarray) -> np.ndarray:
    """|Delta (x_j - x_1)| (runs, N+1) between the two records of nodes x (runs, 2, N+1, 2) (L)."""
    rel = x - x[:, :, :1, :]
    return np.linalg.norm(rel[:, 1] - rel[:, 0], axis=-1)


def settle_ratio(q: np.ndarray, *, body: bool = True) -> np.ndarray:
    """Shape motion between the last two records, in units of the imposed end motion.

    q: (runs, n_times >= 2, N+2).  Returns (runs,) max_j |Delta x_j| / |Delta (x_{N+1} - x_1)|
    after removing a rigid motion: the largest node displacement, divided by the displacement of
    the distal end relative to the proximal end, which the drive imposes (2 Bu Delta t; per unit
    rescaled time tau = t / t_final that is 2 Bu t_final L, 1.8 L for the default t_final = 0.9 / Bu).
    The rigid motion removed is the translation that keeps x_1 fixed (``body=False``: the measure of
    docs/results.md before the body frame), or with ``body=True`` (default) the smaller of that and
    the best-fitting rotation + translation of the previous nodes onto the last (Kabsch, least
    squares), so that a shape that only turns or slides as a whole (a loop carried round by an
    asymmetric drive) counts as settled: the shape in its body frame.  It does not depend on Bu,
    t_final or the record spacing for a shape carried along by the drive.  0 when no node moved by
    more than ``MOVE_TOL`` (1e-12 L, round-off of the records); inf if nodes moved but the ends did not."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 3 or q.shape[1] < 2:
        raise ValueError(f"q must be (runs, n_times >= 2, N+2), got {q.shape}")
    x = nodes(q[:, -2:])
    return _moves_ratio(_node_moves(x), _rigid_residual(x[:, 0], x[:, 1]) if body else None)


def _moves_ratio(move: np.ndarray, rigid: np.ndarray | None = None) -> np.ndarray:
    """``settle_ratio`` (runs,) from the node moves (runs, N+1) of ``_node_moves`` and, for the
    body frame, the residual (runs,) of ``_rigid_residual``."""
    top, drive = move.max(axis=-1), move[:, -1]
    if rigid is not None:
        top = np.minimum(top, rigid)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(top <= MOVE_TOL, 0.0, top / drive)


def _rigid_residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """max_j |R a_j + c - b_j| (runs,) for the rotation R and translation c that best map the
    polyline a (runs, K, 2) onto b in least squares (the 2-D Kabsch solution)."""
    ca, cb = a.mean(axis=1, keepdims=True), b.mean(axis=1, keepdims=True)
    u, v = a - ca, b - cb
    sin = np.sum(u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0], axis=1)
    cos = np.sum(u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1], axis=1)
    phi = np.arctan2(sin, cos)[:, None]
    rx = np.cos(phi) * u[..., 0] - np.sin(phi) * u[..., 1]
    ry = np.sin(phi) * u[..., 0] + np.cos(phi) * u[..., 1]
    return np.hypot(rx - v[..., 0], ry - v[..., 1]).max(axis=1)


def _shape_class(crossings: np.ndarray, ratio: np.ndarray, u_ratio: float) -> np.ndarray:
    """flip / loop / knot codes from crossing counts and net/total turning ratios (same shapes)."""
    knot, loop, flip = CLASS_CODES["knot"], CLASS_CODES["loop"], CLASS_CODES["flip"]
    return np.where(crossings >= 2, knot,
                    np.where(crossings == 1, loop, np.where(ratio >= u_ratio, flip, knot))).astype(np.int64)


def classify(t: np.ndarray, q: np.ndarray, status: np.ndarray | None = None, *,
             settle_tol: float = SETTLE_TOL, u_ratio: float = U_RATIO, settle_body: bool = True,
             contact_range: float | None = None) -> tuple[np.ndarray, dict]:
    """Classify the final shape of each run of an ensemble (rule, thresholds and codes: module
    docstring).

    t: (n_times,) or (runs, n_times) record times, t[..., -1] = t_final; q: (runs, n_times, N+2)
    records, n_times >= 2; status: (runs,) engine codes (0 = ok) or None (all ok).
    Returns (classes, features): classes (runs,) int codes of CLASS_CODES; features: ``features``
    of the final states (NaN for non-finite runs) plus 'crossings_prev' (crossings at the previous
    record), 'settle_ratio' (dimensionless, see ``settle_ratio``; ``settle_body=False``: without the
    rigid rotation removed), 'settle_ratio_x1' (the measure relative to x_1 alone), 'settle_speed' (the largest node
    speed relative to x_1, L per unit rescaled time, for information) and 'finite' (bool)."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 3 or q.shape[1] < 2:
        raise ValueError(f"q must be (runs, n_times >= 2, N+2), got {q.shape}")
    runs, n_times = q.shape[:2]
    t = np.broadcast_to(np.asarray(t, dtype=np.float64), (runs, n_times))
    status = np.zeros(runs, dtype=np.int64) if status is None else np.asarray(status).reshape(runs)
    finite = np.all(np.isfinite(q), axis=(1, 2))
    qf = np.where(finite[:, None, None], q[:, -2:], 0.0)      # last two records, NaN kept out
    x = nodes(qf)                                             # (runs, 2, N+1, 2)
    feat = features(qf[:, -1], x[:, 1])
    prev = {"crossings": self_crossings(x[:, 0]), "u_ratio": _turning(qf[:, -2])[2]}
    feat["crossings_prev"] = prev["crossings"]
    move = _node_moves(x)
    ratio_x1 = _moves_ratio(move)
    ratio = _moves_ratio(move, _rigid_residual(x[:, 0], x[:, 1])) if settle_body else ratio_x1
    dtau = (t[:, -1] - t[:, -2]) / t[:, -1]
    feat["settle_ratio"] = ratio
    feat["settle_ratio_x1"] = ratio_x1
    feat["settle_speed"] = move.max(axis=-1) / dtau
    feat["finite"] = finite

    cls = _shape_class(feat["crossings"], feat["u_ratio"], u_ratio)
    cls_prev = _shape_class(prev["crossings"], prev["u_ratio"], u_ratio)
    if contact_range is not None:              # contact-aware: a loop closed by contact, not a crossing
        feat["touching"] = touching_pairs(x[:, 1], contact_range)
        wrapped = (feat["touching"] > 0) & (np.abs(feat["turning"]) >= WRAP_TURNING)
        prev_wrapped = (touching_pairs(x[:, 0], contact_range) > 0) & (np.abs(_turning(qf[:, -2])[0]) >= WRAP_TURNING)
        cls = np.where((cls == CLASS_CODES["flip"]) & wrapped, CLASS_CODES["loop"], cls)
        cls_prev = np.where((cls_prev == CLASS_CODES["flip"]) & prev_wrapped, CLASS_CODES["loop"], cls_prev)
    unsettled = ((status != 0) | ~finite | (prev["crossings"] != feat["crossings"]) | (cls_prev != cls)
                 | ~(ratio <= settle_tol))
    cls = np.where(unsettled, CLASS_CODES["unsettled"], cls).astype(np.int64)
    for key, val in feat.items():
        if key != "finite" and val.dtype.kind == "f":
            feat[key] = np.where(finite, val, np.nan)
    feat["crossings"] = np.where(finite, feat["crossings"], -1)
    feat["crossings_prev"] = np.where(finite, feat["crossings_prev"], -1)
    if "touching" in feat:
        feat["touching"] = np.where(finite, feat["touching"], -1)
    return cls, feat


FOURIER_KNOT_A1 = np.pi / 4       # a_1 below: the first mode "nearly vanishes" (knot)
FOURIER_LOOP_A1 = 1.5 * np.pi     # a_1 from here: a full turn of the tangent (loop, ~2 pi)
FOURIER_MULTI_A1 = 3.0 * np.pi    # a_1 from here: two or more turns (a multi-loop curl, ~4 pi: knot)


def fourier_class(q: np.ndarray, *, knot_a1: float = FOURIER_KNOT_A1, loop_a1: float = FOURIER_LOOP_A1,
                  multi_a1: float = FOURIER_MULTI_A1) -> np.ndarray:
    """The paper's Fourier criterion: CLASS_CODES (...) from the final states q (..., N+2), by
    thresholds on a_1 = |A_1| = |theta_N - theta_1| (``dft_amplitudes(q)[..., 0]``) alone:

        a_1 < knot_a1 = pi/4              knot       first mode nearly vanishing (S-shape or
                                                     figure-eight: net turning ~ 0)
        knot_a1 <= a_1 < loop_a1 = 3pi/2  flip       U / arch: at most about a half turn
                                                     (1.82 rad when the ends have crossed by 0.8 L)
        loop_a1 <= a_1 < multi_a1 = 3pi   loop       one full turn (6.0..6.4 rad measured)
        a_1 >= multi_a1                   knot       a curl of two or more turns
        non-finite                        unsettled

    The boundaries sit halfway (in turns) between the reference values 0, pi/2..pi, 2 pi, 4 pi.
    Measured on a = 0 ensembles at t_final = 0.9 / Bu: flips 1.82, loops 6.0..6.4, S-shapes
    <= 0.48.  No crossing count is used, so it can be compared with ``classify``."""
    a1 = dft_amplitudes(np.asarray(q, dtype=np.float64))[..., 0]
    cls = np.full(a1.shape, CLASS_CODES["unsettled"], dtype=np.int64)
    fin = np.isfinite(a1)
    cls[fin & (a1 < knot_a1)] = CLASS_CODES["knot"]
    cls[fin & (a1 >= knot_a1) & (a1 < loop_a1)] = CLASS_CODES["flip"]
    cls[fin & (a1 >= loop_a1) & (a1 < multi_a1)] = CLASS_CODES["loop"]
    cls[fin & (a1 >= multi_a1)] = CLASS_CODES["knot"]
    return cls
