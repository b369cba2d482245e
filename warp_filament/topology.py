"""Topology of polygonal filaments: writhe, twist, linking, closure at infinity, knot determinant,
and the 3D final-shape classes (docs/topology.md).

Curves are node arrays x (runs, M, dim), dim 3 (dim 2 is padded with z = 0, ``as_3d``), lengths in
L.  An open curve has M - 1 links x_k -> x_{k+1}; a closed one (``closed=True``) also the link
x_{M-1} -> x_0.  Everything is numpy, vectorised over runs (in blocks of about BLOCK pair values).

Writhe and linking number use the exact Gauss integral of a pair of straight segments, the signed
solid angle of Klenin & Langowski, Biopolymers 54, 307 (2000), method 1a (``solid_angle``):
Wr = sum_{i != j} Omega_ij / 4 pi over non-adjacent links, Lk(a, b) = sum_{i in a, j in b} Omega_ij / 4 pi,
both with the sign convention (1/4 pi) int int (r_1 - r_2) . (dr_1 x dr_2) / |r_1 - r_2|^3.

The knot invariant is the determinant |Delta(-1)| (Alexander polynomial at t = -1) of a knot
diagram: a generic projection of the closed curve, its crossings with over/under from the heights,
arcs cut at the under-passes, the Fox colouring matrix (per crossing: 2 on the over-arc, -1 on each
under-arc) with one row and column deleted.  det = 1 for the unknot; 3 trefoil, 5 figure-eight and
5_1, 7 for 5_2.  det = 1 does not prove unknottedness: no knot of at most 9 crossings has det 1
(alternating ones have det >= crossing number, Bankwitz 1930; the non-alternating 8_19..9_49 have
det >= 3 in the tables), but 10_124 = T(3,5) and every torus knot T(p, q) with p, q odd do, as do
knots with Alexander polynomial 1 (the 11-crossing Kinoshita-Terasaka and Conway knots).

Closure at infinity (``close_at_infinity``): an open filament has no knot type until it is closed.
Both ends are extended along the same direction u beyond the filament (to the plane
x . u = max_j x_j . u + 1) and joined there: the closure through the point at infinity in direction u
of Millett, Dobay & Stasiak, Macromolecules 38, 601 (2005) (any arc far out in that half-space gives
the same knot type, so this closure is exact, not an approximation).  Different u can give different
knot types when an end lies inside a tangle, so ``knot_determinant_open`` takes a majority vote
over K directions spread evenly over the sphere (Fibonacci points): the filament's dominant knot
type, and the fraction of directions that agree.  The end-to-end direction was rejected: a
buckled filament's ends have crossed each other (0.8 L apart, on the x axis, at t_final), so the
rays from the ends along that line run through the tangle.

3D classes (``classify``, codes in ``classify.CLASS_CODES``; the planar classes are unchanged):
true_knot (majority determinant != 1), else by the median n_c over the K projections of the open
filament's proper self-crossings: flip (n_c = 0), loop (n_c = 1), pseudo_knot (n_c >= 2: several
crossings seen in projection but no knot on closure); unsettled when the run failed, has a non-finite
record, or its class differs between the last two records it is given -- the stores give it the
nodes at the settle time ``classify.SETTLE_TAU`` (/settle_nodes) and the final ones, so that the
class does not depend on ``output.times`` (``store.class_datasets``).
"""
from __future__ import annotations

import numpy as np

from .classify import CLASS_CODES

BLOCK = 1 << 18            # pair values per vectorised block (memory ~ BLOCK x 3 doubles per array)
N_CLOSURES = 11            # closure directions of the majority vote (odd)
SEED = 20005               # of the fixed random projection rotations (results do not depend on the batch)


def as_3d(x: np.ndarray) -> np.ndarray:
    """x (..., M, 2 or 3) as float64 (..., M, 3): planar curves get z = 0."""
    x = np.asarray(x, dtype=np.float64)
    if x.shape[-1] == 2:
        x = np.concatenate([x, np.zeros(x.shape[:-1] + (1,))], axis=-1)
    if x.shape[-1] != 3:
        raise ValueError(f"curves must have shape (..., M, 2 or 3), got {x.shape}")
    return x


def _links(m: int, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """(start, end) node indices of the links of a curve of m nodes."""
    i = np.arange(m if closed else m - 1)
    return i, (i + 1) % m


def _pairs(n_links: int, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """Non-adjacent link pairs (i, j), i < j (closed: links 0 and n-1 are adjacent too)."""
    i, j = np.triu_indices(n_links, 2)
    keep = ~(closed & (i == 0) & (j == n_links - 1))
    return i[keep], j[keep]


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _triangle(a, b, c):
    """Signed solid angle (...) of the spherical triangle of unit vectors a, b, c (..., 3)
    (van Oosterom & Strackee 1983: atan2 form, accurate also for nearly flat triangles)."""
    return 2.0 * np.arctan2(np.sum(a * np.cross(b, c), axis=-1),
                            1.0 + np.sum(a * b, axis=-1) + np.sum(b * c, axis=-1) + np.sum(c * a, axis=-1))


def solid_angle(p1, p2, p3, p4) -> np.ndarray:
    """Signed solid angle Omega (...) of the segment pair p1 -> p2, p3 -> p4 (each (..., 3)): the
    exact Gauss integral of the pair times 4 pi, the area of the spherical quadrilateral of the
    directions p3 - p1, p4 - p1, p4 - p2, p3 - p2 (Klenin & Langowski 2000, method 1a, whose arcsin
    form loses sqrt(eps) near coplanar pairs; here as two atan2 triangles, the same values to 1e-11)."""
    a, b, c, d = _unit(p3 - p1), _unit(p4 - p1), _unit(p4 - p2), _unit(p3 - p2)
    return -(_triangle(a, b, c) + _triangle(a, c, d))


def _pair_sum(a, ia, ja, b, ib, jb, pi, pj) -> np.ndarray:
    """sum over pairs (pi[k], pj[k]) of Omega(link pi of a, link pj of b), (runs,), in run blocks."""
    out = np.empty(a.shape[0])
    step = max(1, BLOCK // max(1, len(pi)))
    for lo in range(0, a.shape[0], step):
        x, y = a[lo:lo + step], b[lo:lo + step]
        out[lo:lo + step] = solid_angle(x[:, ia[pi]], x[:, ja[pi]], y[:, ib[pj]], y[:, jb[pj]]).sum(axis=-1)
    return out


def writhe(x: np.ndarray, *, closed: bool = True) -> np.ndarray:
    """Writhe Wr (runs,) of polygons x (runs, M, dim): the exact Gauss double integral over the links,
    sum_{i != j} Omega_ij / 4 pi (adjacent links contribute nothing).  Open curves (closed=False):
    the same sum over the M - 1 links, the closure-independent writhe of the open chain."""
    x = as_3d(x)
    i, j = _links(x.shape[-2], closed)
    pi, pj = _pairs(len(i), closed)
    return _pair_sum(x, i, j, x, i, j, pi, pj) / (2.0 * np.pi)


def linking_number(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Gauss linking number Lk (runs,) of closed polygons a (runs, Ma, dim) and b (runs, Mb, dim),
    sum_{i in a, j in b} Omega_ij / 4 pi (an integer up to round-off when they do not intersect)."""
    a, b = as_3d(a), as_3d(b)
    ia, ja = _links(a.shape[-2], True)
    ib, jb = _links(b.shape[-2], True)
    pi, pj = (g.ravel() for g in np.meshgrid(np.arange(len(ia)), np.arange(len(ib)), indexing="ij"))
    return _pair_sum(a, ia, ja, b, ib, jb, pi, pj) / (4.0 * np.pi)


def _tangents(x, closed):
    i, j = _links(x.shape[-2], closed)
    return _unit(x[..., j, :] - x[..., i, :])


def twist(x: np.ndarray, d1: np.ndarray, *, closed: bool = True) -> np.ndarray:
    """Twist Tw (runs,) of the ribbon (x, d1): nodes x (runs, M, 3), material vector d1 (runs, L, 3)
    per link (L = M closed, M - 1 open; its component along the link is removed).  At each node
    between links k and k+1, d1_k is parallel-transported onto t_{k+1} (rotation about
    t_k x t_{k+1}) and the signed angle to d1_{k+1} about t_{k+1} is taken; Tw = sum / 2 pi
    (closed: every node, the Calugareanu-White twist with Lk = Tw + Wr; open: interior nodes)."""
    x = as_3d(x)
    t = _tangents(x, closed)
    d = np.asarray(d1, dtype=np.float64)
    d = _unit(d - np.sum(d * t, axis=-1, keepdims=True) * t)
    k = np.arange(t.shape[-2] if closed else t.shape[-2] - 1)
    t1, w = t[..., (k + 1) % t.shape[-2], :], d[..., (k + 1) % t.shape[-2], :]
    pv = _transport(d[..., k, :], t[..., k, :], t1)
    ang = np.arctan2(np.sum(np.cross(pv, w) * t1, axis=-1), np.sum(pv * w, axis=-1))
    return ang.sum(axis=-1) / (2.0 * np.pi)


def _transport(v, t0, t1):
    """Parallel transport of v (..., 3) from unit tangent t0 to t1: the rotation about t0 x t1 that
    takes t0 to t1 (Rodrigues, with b = t0 x t1 unnormalised)."""
    b, c = np.cross(t0, t1), np.sum(t0 * t1, axis=-1, keepdims=True)
    return v * c + np.cross(b, v) + b * np.sum(b * v, axis=-1, keepdims=True) / (1.0 + c)


def close_ribbon(x: np.ndarray, d1: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """An open ribbon (nodes x (runs, M, dim), d1 (runs, M-1, 3) per link) closed at infinity along u
    (``close_at_infinity``): (nodes (runs, M+2, 3), d1 (runs, M+2, 3) per link of the closed curve),
    d1 carried along the three closure links by parallel transport (no twist there), so that
    twist(closed) = the open ribbon's twist + the frame's mismatch where the closure meets x_1."""
    c = close_at_infinity(x, u)
    t = _tangents(c, True)
    d = [np.asarray(d1, dtype=np.float64)[..., k, :] for k in range(x.shape[-2] - 1)]
    for k in range(x.shape[-2] - 1, c.shape[-2]):
        d.append(_transport(d[-1], t[..., k - 1, :], t[..., k, :]))
    return c, np.stack(d, axis=-2)


def close_at_infinity(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Closed polygons (runs, M + 2, 3) of open filaments x (runs, M, dim): both ends extended along the
    unit direction u ((3,) or (runs, 3)) to the plane x . u = max_j x_j . u + 1 (L), joined there
    (the closure through the point at infinity in direction u; module docstring)."""
    x = as_3d(x)
    u = np.broadcast_to(np.asarray(u, dtype=np.float64), x.shape[:-2] + (3,))
    top = np.max(x @ u[..., None], axis=(-2, -1)) + 1.0                       # (runs,)
    ends = x[..., [-1, 0], :]
    lift = ends + (top[..., None] - np.sum(ends * u[..., None, :], axis=-1))[..., None] * u[..., None, :]
    return np.concatenate([x, lift], axis=-2)


def sphere_directions(k: int = N_CLOSURES) -> np.ndarray:
    """k unit vectors (k, 3) spread evenly over the sphere (Fibonacci points)."""
    i = np.arange(k) + 0.5
    z = 1.0 - 2.0 * i / k
    phi = np.pi * (1.0 + 5 ** 0.5) * i
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


def random_rotations(k: int, seed: int = SEED) -> np.ndarray:
    """k random rotation matrices (k, 3, 3) (uniform, QR of Gaussian matrices, fixed seed)."""
    qm, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(k, 3, 3)))
    qm = qm * np.sign(np.diagonal(r, axis1=-2, axis2=-1))[..., None, :]
    return qm * np.sign(np.linalg.det(qm))[..., None, None]


def projected_crossings(x: np.ndarray, rot: np.ndarray, *, closed: bool = True):
    """Proper crossings of the projections of polygons x (B, M, dim) along the third axis of the
    rotations rot ((3, 3) or (B, 3, 3)); x is rotated, then seen from +z.  Returns (hit (B, P) bool,
    pos_i, pos_j (B, P) curve parameters of the two passages (link index + fraction), over_i (B, P)
    True when link i passes above, i, j (P,) the non-adjacent link pairs)."""
    x = as_3d(x) @ np.swapaxes(np.asarray(rot, dtype=np.float64), -1, -2)
    a, b = _links(x.shape[-2], closed)
    i, j = _pairs(len(a), closed)
    start, step = x[:, a], x[:, b] - x[:, a]                                 # (B, L, 3) per link
    (px, py), (dx, dy) = (start[..., k] for k in (0, 1)), (step[..., k] for k in (0, 1))
    wx, wy = px[:, j] - px[:, i], py[:, j] - py[:, i]                        # (B, P)
    dxi, dyi, dxj, dyj = dx[:, i], dy[:, i], dx[:, j], dy[:, j]
    den = dxi * dyj - dyi * dxj
    with np.errstate(invalid="ignore", divide="ignore"):
        si, sj = (wx * dyj - wy * dxj) / den, (wx * dyi - wy * dxi) / den
    hit = (si > 0) & (si < 1) & (sj > 0) & (sj < 1)
    over = np.zeros(hit.shape, dtype=bool)
    r, c = np.nonzero(hit)                                                   # heights at the crossings only
    over[r, c] = (start[r, i[c], 2] + si[r, c] * step[r, i[c], 2]) > (start[r, j[c], 2] + sj[r, c] * step[r, j[c], 2])
    return hit, i + si, j + sj, over, i, j


def _determinants(pos_i, pos_j, over_i) -> np.ndarray:
    """|det| (G,) of the colouring matrices of G diagrams of n crossings each, (G, n) arrays:
    under-passes cut the curve into n arcs (arc k from the k-th to the (k+1)-th under-pass along the
    curve); crossing c gives row c: +2 on its over-arc, -1 on the arcs before and after its
    under-pass; the determinant of the matrix less its first row and column."""
    g, n = pos_i.shape
    if n < 3:                                   # a diagram of at most 2 crossings is an unknot
        return np.ones(g, dtype=np.int64)
    under = np.where(over_i, pos_j, pos_i)
    over = np.where(over_i, pos_i, pos_j)
    cuts = np.sort(under, axis=-1)
    out_arc = np.sum(cuts[:, None, :] < under[:, :, None], axis=-1)           # arc starting at the under-pass
    over_arc = (np.sum(cuts[:, None, :] < over[:, :, None], axis=-1) - 1) % n
    m = np.zeros((g, n, n))
    rows, c = np.arange(g)[:, None], np.arange(n)[None, :]
    np.add.at(m, (rows, c, over_arc), 2.0)
    np.add.at(m, (rows, c, out_arc), -1.0)
    np.add.at(m, (rows, c, (out_arc - 1) % n), -1.0)
    return np.rint(np.abs(np.linalg.det(m[:, 1:, 1:]))).astype(np.int64)


def _diagram_invariants(x, rot, links=None):
    """(determinant (B,), crossings (B,)) of closed polygons x (B, M, 3) projected by rot (B, 3, 3), in blocks;
    crossings: among the first ``links`` links if given (the determinant always uses all)."""
    b = x.shape[0]
    det, cross = np.ones(b, dtype=np.int64), np.zeros(b, dtype=np.int64)
    m = x.shape[-2]
    step = max(1, BLOCK // max(1, m * m // 2))
    for lo in range(0, b, step):
        hit, pi, pj, oi, i, j = projected_crossings(x[lo:lo + step], rot[lo:lo + step])
        cross[lo:lo + step] = np.count_nonzero(hit if links is None else hit & (j < links), axis=-1)
        n = np.count_nonzero(hit, axis=-1)
        for k in np.unique(n[n >= 3]):
            rows = np.nonzero(n == k)[0]
            sel = hit[rows]
            take = (lambda a: a[rows][sel].reshape(len(rows), k))
            det[lo + rows] = _determinants(take(pi), take(pj), take(oi))
    return det, cross


def knot_determinant(x: np.ndarray, rot: np.ndarray | None = None) -> np.ndarray:
    """Knot determinant |Delta(-1)| (runs,) of closed polygons x (runs, M, dim), from their diagram in
    the projection rot ((3, 3) or (runs, 3, 3); default one fixed random rotation).  Invariant:
    the same for every generic projection (a projection through a node has probability 0)."""
    x = as_3d(x)
    rot = random_rotations(1)[0] if rot is None else np.asarray(rot, dtype=np.float64)
    return _diagram_invariants(x, np.broadcast_to(rot, (x.shape[0], 3, 3)))[0]


def knot_determinant_open(x: np.ndarray, k: int = N_CLOSURES) -> dict:
    """Dominant knot type of open filaments x (runs, M, dim) closed at infinity along k directions
    (``sphere_directions``; each diagram projected by its own fixed random rotation).  Returns
    'knot_determinant' (runs,) the most frequent determinant (ties: the smaller), 'knot_agreement'
    (runs,) the fraction of closures that give it, and 'n_crossings_projected' (runs,) the median
    over the k projections of the open filament's proper self-crossings."""
    x = as_3d(x)
    runs, m = x.shape[0], x.shape[-2]
    u, rot = sphere_directions(k), random_rotations(k)
    closed = close_at_infinity(np.repeat(x, k, axis=0), np.tile(u, (runs, 1)))
    det, cross = _diagram_invariants(closed, np.tile(rot, (runs, 1, 1)), links=m - 1)
    det, cross = det.reshape(runs, k), cross.reshape(runs, k)
    ds = np.sort(det, axis=1)
    counts = np.sum(ds[:, :, None] == ds[:, None, :], axis=1)                 # (runs, k)
    best = np.argmax(counts, axis=1)                                          # first of the most frequent
    return {"knot_determinant": ds[np.arange(runs), best],
            "knot_agreement": counts[np.arange(runs), best] / k,
            "n_crossings_projected": np.median(cross, axis=1).astype(np.int64)}


def shape_class(det: np.ndarray, crossings: np.ndarray) -> np.ndarray:
    """3D class codes from the majority determinant and the median projected crossings (module docstring)."""
    c = CLASS_CODES
    return np.where(det != 1, c["true_knot"],
                    np.where(crossings >= 2, c["pseudo_knot"], np.where(crossings == 1, c["loop"], c["flip"])))


def classify(t: np.ndarray, x: np.ndarray, status: np.ndarray | None = None, *, k: int = N_CLOSURES):
    """3D final-shape classes of an ensemble: t (n_times,) record times (unused but for the form of
    ``classify.classify``), x (runs, n_times >= 2, N+1, 3) node records, status (runs,) engine codes.
    Returns (classes (runs,), features): 'knot_determinant', 'knot_agreement',
    'n_crossings_projected' (``knot_determinant_open``) and 'writhe' (open chain) of the final
    record, 'crossings_prev' and 'knot_determinant_prev' of the previous one, 'finite'."""
    x = as_3d(x)
    if x.ndim != 4 or x.shape[1] < 2:
        raise ValueError(f"x must be (runs, n_times >= 2, N+1, 3), got {x.shape}")
    runs = x.shape[0]
    status = np.zeros(runs, dtype=np.int64) if status is None else np.asarray(status).reshape(runs)
    finite = np.all(np.isfinite(x), axis=(1, 2, 3))
    straight = np.zeros(x.shape[2:])
    straight[:, 0] = np.arange(x.shape[2])                                   # stands in for non-finite runs
    xf = np.where(finite[:, None, None, None], x[:, -2:], straight)
    last, prev = knot_determinant_open(xf[:, 1], k), knot_determinant_open(xf[:, 0], k)
    feat = dict(last, writhe=writhe(xf[:, 1], closed=False), crossings_prev=prev["n_crossings_projected"],
                knot_determinant_prev=prev["knot_determinant"], finite=finite)
    cls = shape_class(last["knot_determinant"], last["n_crossings_projected"])
    cls_prev = shape_class(prev["knot_determinant"], prev["n_crossings_projected"])
    unsettled = (status != 0) | ~finite | (cls != cls_prev)
    cls = np.where(unsettled, CLASS_CODES["unsettled"], cls).astype(np.int64)
    for key, v in feat.items():
        if key != "finite":
            feat[key] = np.where(finite, v, np.nan if v.dtype.kind == "f" else -1)
    return cls, feat
