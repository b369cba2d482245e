"""The classifier as it was before the vectorised crossing count (commit cbd78b0), kept verbatim
(docstrings dropped) as the reference that tests/test_classify.py compares the current one with:
same classes and features, bit for bit."""
import numpy as np

from warp_filament.classify import CLASS_CODES
from warp_filament.diagnostics import nodes, segment_angles
from warp_filament.fourier import dft_amplitudes, sine_amplitudes


def pairwise_crossings(xy, tol=1e-12):
    """The previous implementation of ``self_crossings``, kept as the reference of the vectorised
    one: the four orientations of every non-adjacent segment pair gathered pair by pair."""
    def orient(a, b, c):
        return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])

    def opposite(p, q):
        return ((p > tol) & (q < -tol)) | ((p < -tol) & (q > tol))

    xy = np.asarray(xy, dtype=np.float64)
    m = xy.shape[-2]
    if m < 4:
        return np.zeros(xy.shape[:-2], dtype=np.int64)
    i, j = np.triu_indices(m - 1, k=2)
    a, b, c, d = xy[..., i, :], xy[..., i + 1, :], xy[..., j, :], xy[..., j + 1, :]
    with np.errstate(invalid="ignore"):                 # inf - inf in the test shapes: NaN, never counts
        hit = opposite(orient(a, b, c), orient(a, b, d)) & opposite(orient(c, d, a), orient(c, d, b))
    return np.sum(hit, axis=-1).astype(np.int64)


def ref_features(q: np.ndarray) -> dict:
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
        "crossings": pairwise_crossings(xy),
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


def ref_settle_ratio(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 3 or q.shape[1] < 2:
        raise ValueError(f"q must be (runs, n_times >= 2, N+2), got {q.shape}")
    x = nodes(q[:, -2:])
    rel = x - x[:, :, :1, :]
    move = np.linalg.norm(rel[:, 1] - rel[:, 0], axis=-1)          # (runs, N+1)
    top, drive = move.max(axis=-1), move[:, -1]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(top <= 1e-12, 0.0, top / drive)


def ref_shape_class(crossings: np.ndarray, ratio: np.ndarray, u_ratio: float) -> np.ndarray:
    knot, loop, flip = CLASS_CODES["knot"], CLASS_CODES["loop"], CLASS_CODES["flip"]
    return np.where(crossings >= 2, knot,
                    np.where(crossings == 1, loop, np.where(ratio >= u_ratio, flip, knot))).astype(np.int64)


def reference_classify(t: np.ndarray, q: np.ndarray, status: np.ndarray | None = None, *,
             settle_tol=3.0, u_ratio=0.5) -> tuple[np.ndarray, dict]:
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 3 or q.shape[1] < 2:
        raise ValueError(f"q must be (runs, n_times >= 2, N+2), got {q.shape}")
    runs, n_times = q.shape[:2]
    t = np.broadcast_to(np.asarray(t, dtype=np.float64), (runs, n_times))
    status = np.zeros(runs, dtype=np.int64) if status is None else np.asarray(status).reshape(runs)
    finite = np.all(np.isfinite(q), axis=(1, 2))
    qf = np.where(finite[:, None, None], q, 0.0)              # keep NaN out of the geometry
    feat = ref_features(qf[:, -1])
    prev = ref_features(qf[:, -2])
    feat["crossings_prev"] = prev["crossings"]
    ratio = ref_settle_ratio(qf)
    x = nodes(qf[:, -2:])
    rel = x - x[:, :, :1, :]
    dtau = (t[:, -1] - t[:, -2]) / t[:, -1]
    feat["settle_ratio"] = ratio
    feat["settle_speed"] = np.linalg.norm(rel[:, 1] - rel[:, 0], axis=-1).max(axis=-1) / dtau
    feat["finite"] = finite

    cls = ref_shape_class(feat["crossings"], feat["u_ratio"], u_ratio)
    cls_prev = ref_shape_class(prev["crossings"], prev["u_ratio"], u_ratio)
    unsettled = ((status != 0) | ~finite | (prev["crossings"] != feat["crossings"]) | (cls_prev != cls)
                 | ~(ratio <= settle_tol))
    cls = np.where(unsettled, CLASS_CODES["unsettled"], cls).astype(np.int64)
    for key, val in feat.items():
        if key != "finite" and val.dtype.kind == "f":
            feat[key] = np.where(finite, val, np.nan)
    feat["crossings"] = np.where(finite, feat["crossings"], -1)
    feat["crossings_prev"] = np.where(finite, feat["crossings_prev"], -1)
    return cls, feat
