"""Final-shape classification (classify.py) and curvature Fourier diagnostics (fourier.py).

Hand-built shapes are made as q arrays from segment angles theta_i sampled at segment midpoints
s = (i - 1/2) h: q = (x_1, y_1, theta_1, diff(theta)).
"""
import numpy as np
import pytest

from classify_reference import pairwise_crossings, reference_classify
from warp_filament.classify import (CLASS_CODES, classify, features, fourier_class, self_crossings,
                                    settle_ratio)
from warp_filament.diagnostics import nodes, segment_angles
from warp_filament.fourier import dft_amplitudes, fit_peak_law, peak_times, sine_amplitudes

FLIP, LOOP, KNOT, UNSETTLED = (CLASS_CODES[k] for k in ("flip", "loop", "knot", "unsettled"))


# ---------------------------------------------------------------- hand-built shapes

def q_from_theta(theta, x1=(0.0, 0.0)):
    theta = np.asarray(theta, dtype=np.float64)
    return np.concatenate([np.asarray(x1, dtype=np.float64), theta[:1], np.diff(theta)])


def midpoints(n):
    return (np.arange(n) + 0.5) / n


def arch(n=30, phi=2.2, x1=(0.9, 0.0), up=True):
    """Circular arc of total turning phi, symmetric about the vertical, starting at x1 heading
    left: the heading stays within pi +- phi/2, so for phi < pi x decreases strictly along the
    filament and it cannot cross itself."""
    sg = 1.0 if up else -1.0
    return q_from_theta(np.pi - sg * phi / 2 + sg * phi * midpoints(n), x1)


def legs_and_loops(n, theta0, legs, turns):
    """Heading theta0, then alternately a straight leg and a circular loop of the given turning
    (the loops share the length left by the legs): theta(s) at segment midpoints."""
    s = midpoints(n)
    arc = (1.0 - sum(legs)) / len(turns)
    th = np.empty(n)
    pos, head = 0.0, theta0
    for i, leg in enumerate(legs):
        m = (s >= pos) & (s < pos + leg)
        th[m] = head
        pos += leg
        if i < len(turns):
            m = (s >= pos) & (s < pos + arc)
            th[m] = head + turns[i] * (s[m] - pos) / arc
            pos += arc
            head += turns[i]
    return th


BETA = 0.3   # the legs enter and leave each loop at +-BETA to the x axis


def single_loop(n=90):
    """Leg at angle BETA, a counter-clockwise loop of turning 2 pi - 2 BETA, leg at -BETA: the
    'l'-shape.  The two legs meet below the loop in an X, the one crossing.  Mirrored in x
    (theta -> pi - theta) and started at (0.9, 0), so that the ends are crossed as in the runs."""
    th = legs_and_loops(n, BETA, [0.3, 0.3], [2 * np.pi - 2 * BETA])
    return q_from_theta(np.pi - th, (0.9, 0.0))


def figure_eight(n=120):
    """Two 'l'-loops of opposite sense joined by a leg at -BETA: the first loop (ccw, above the
    line) crosses itself where the lead-in meets the connecting leg, the second (cw, below) where
    the connecting leg meets the lead-out; lead-in and lead-out are parallel (both at BETA) and the
    loops lie on opposite sides of the connecting leg, so there are exactly 2 crossings, and the
    net turning is 0."""
    t = 2 * np.pi - 2 * BETA
    th = legs_and_loops(n, BETA, [0.2, 0.2, 0.2], [t, -t])
    return q_from_theta(np.pi - th, (0.9, 0.0))


def prolate_cycloid_curl(n=150, b=2.0, periods=3):
    """x = u - b sin u, y = -b cos u (b = 2), u in [-pi, -pi + 2 pi periods], resampled at equal arc
    length and scaled to length 1.  Each period has one loop around u = 2 pi k, with one double
    point (at u = 2 pi k +- tau, tau = b sin tau); a loop spans only +-0.69 in x around 2 pi k, so
    neighbouring loops (2 pi apart) do not meet: 'periods' crossings, and the tangent turns by
    -2 pi per period (theta from 0 to -6 pi)."""
    u = np.linspace(-np.pi, -np.pi + 2 * np.pi * periods, 200001)
    dx, dy = 1 - b * np.cos(u), b * np.sin(u)
    sp = np.hypot(dx, dy)
    arc = np.concatenate([[0.0], np.cumsum(0.5 * (sp[1:] + sp[:-1]) * np.diff(u))])
    phi = np.unwrap(np.arctan2(dy, dx))
    return q_from_theta(np.interp(midpoints(n) * arc[-1], arc, phi))


def s_shape(n=30):
    """theta = pi + 1.2 sin(2 pi s): heading within pi +- 1.2, x strictly decreasing, no crossing;
    curvature changes sign, net turning ~ 0 (the untangled 'knot' of the high-Bu runs)."""
    return q_from_theta(np.pi + 1.2 * np.sin(2 * np.pi * midpoints(n)), (0.9, 0.0))


def records(q_final, q_prev=None):
    """Two records (prev, final) of one run; default prev = final (no motion at all)."""
    q_prev = q_final if q_prev is None else q_prev
    return np.stack([q_prev, q_final])[None]


T2 = np.array([0.9, 1.0])


# ---------------------------------------------------------------- self_crossings

def brute_force_crossings(xy):
    """Independent reference: solve a + t (b - a) = c + u (d - c) for each non-adjacent pair and
    count 0 < t < 1 and 0 < u < 1 (strict; parallel pairs never count)."""
    m = len(xy)
    count = 0
    for i in range(m - 1):
        for j in range(i + 2, m - 1):
            a, b, c, d = xy[i], xy[i + 1], xy[j], xy[j + 1]
            mat = np.array([b - a, c - d]).T
            if abs(np.linalg.det(mat)) < 1e-300:
                continue
            t, u = np.linalg.solve(mat, c - a)
            count += (0 < t < 1) and (0 < u < 1)
    return count


def test_self_crossings_matches_brute_force_on_random_polylines():
    rng = np.random.default_rng(7)
    xy = np.cumsum(rng.normal(size=(300, 14, 2)), axis=1)
    got = self_crossings(xy)
    want = np.array([brute_force_crossings(p) for p in xy])
    assert want.sum() > 300                    # the sample does exercise crossings
    np.testing.assert_array_equal(got, want)
    # batch axes are kept
    np.testing.assert_array_equal(self_crossings(xy.reshape(20, 15, 14, 2)), want.reshape(20, 15))


def test_self_crossings_simple_and_degenerate_cases():
    # a bow-tie polyline: segments 0 and 2 cross once
    assert self_crossings(np.array([[0, 0], [1, 1], [1, 0], [0, 1]], float)) == 1
    # adjacent segments folding back on each other are never counted
    assert self_crossings(np.array([[0, 0], [1, 0], [0.5, 0.0], [0.5, 1]], float)) == 0
    # a node touching another segment (T-junction) is not a proper crossing
    assert self_crossings(np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 0]], float)) == 0
    # ... nor within 1e-12 of it, on either side
    for eps in (1e-14, -1e-14):
        assert self_crossings(np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, eps]], float)) == 0
    # ... but clearly through it, it is
    assert self_crossings(np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, -1e-3]], float)) == 1
    # collinear overlap of non-adjacent segments is not counted
    assert self_crossings(np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 0], [3, 0]], float)) == 0
    # too few nodes for non-adjacent segments
    assert self_crossings(np.zeros((3, 2))) == 0


def awkward_polylines(rng, count, m):
    """(count, m, 2) polylines built to sit on the edge cases: nodes on a small integer lattice
    (exactly collinear triples, nodes exactly on other segments, repeated nodes, collinear
    overlaps: orientations exactly 0), lattice nodes nudged by +-1e-12 scale offsets (orientations
    at the tolerance), curls of many turns, and NaN / inf coordinates."""
    xy = rng.integers(-2, 3, size=(count, m, 2)).astype(np.float64)
    kind = rng.integers(0, 5, count)
    nudge = rng.choice([-2e-12, -1e-12, -5e-13, 5e-13, 1e-12, 2e-12], size=(count, m, 2))
    xy[kind == 1] += nudge[kind == 1] * rng.integers(0, 2, size=(count, m, 1))[kind == 1]
    s = np.linspace(0, 1, m)[None, :]
    turns = rng.uniform(0.5, 6, (count, 1))
    curl = np.stack([s * rng.uniform(0, 2, (count, 1)) + 0.3 * np.cos(2 * np.pi * turns * s),
                     0.3 * np.sin(2 * np.pi * turns * s)], axis=-1)
    xy[kind == 2] = curl[kind == 2]
    xy[kind == 3] = np.cumsum(rng.normal(size=(count, m, 2)), axis=1)[kind == 3]
    bad = kind == 4
    xy[bad, rng.integers(0, m, bad.sum()), rng.integers(0, 2, bad.sum())] = rng.choice([np.nan, np.inf, -np.inf],
                                                                                         bad.sum())
    return xy


@pytest.mark.parametrize("m", [3, 4, 5, 8, 13, 31, 61])
def test_vectorised_self_crossings_equal_the_pairwise_reference(m):
    rng = np.random.default_rng(m)
    xy = awkward_polylines(rng, 3000, m)
    want = pairwise_crossings(xy)
    if m >= 8:
        assert np.count_nonzero(want) > 300 and want.max() >= 3     # the sample exercises crossings
    np.testing.assert_array_equal(self_crossings(xy), want)
    np.testing.assert_array_equal(self_crossings(xy, block=1), want)          # one polyline per group
    np.testing.assert_array_equal(self_crossings(xy.reshape(30, 100, m, 2)), want.reshape(30, 100))
    for tol in (0.0, 1e-3):
        np.testing.assert_array_equal(self_crossings(xy, tol=tol), pairwise_crossings(xy, tol=tol))


@pytest.mark.parametrize("times, n", [(2, 3), (4, 30), (3, 61)])
def test_classify_equals_the_previous_classifier(times, n):
    """Same classes and features, bit for bit, as the previous implementation
    (tests/classify_reference.py, the settle measure relative to x_1: ``settle_body=False``) on
    random ensembles with NaN and inf runs and failed statuses."""
    rng = np.random.default_rng(5 + n)
    runs = 3000
    s = (np.arange(1, n) / n)[None, None, :]
    scale = 10.0 ** rng.uniform(-2, 1.5, (runs, 1, 1))
    k = scale * (rng.normal(1, 1, (runs, 1, 1)) + rng.normal(0, 2, (runs, 1, 1)) * np.sin(np.pi * s)
                 + 0.3 * rng.normal(size=(runs, times, n - 1)))
    q = np.concatenate([rng.normal(size=(runs, times, 2)), rng.uniform(-3, 3, (runs, times, 1)), k / n], axis=-1)
    q[:50, -1] = q[:50, -2]                                  # no motion: settle ratio 0
    q[rng.random(runs) < 0.02, rng.integers(0, times), rng.integers(0, n + 2)] = np.nan
    q[rng.random(runs) < 0.01, 0, 2] = np.inf
    status = (rng.random(runs) < 0.02).astype(np.int32)
    t = np.linspace(0.0, 0.09, times)
    got_cls, got = classify(t, q, status, settle_body=False)
    want_cls, want = reference_classify(t, q, status)
    np.testing.assert_array_equal(got.pop("settle_ratio_x1"), want["settle_ratio"])
    if n >= 30:
        assert len(set(want_cls.tolist())) == 4              # every class occurs
    np.testing.assert_array_equal(got_cls, want_cls)
    assert got.keys() == want.keys()
    for key in want:
        assert got[key].dtype == want[key].dtype and got[key].shape == want[key].shape, key
        np.testing.assert_array_equal(got[key], want[key], err_msg=key)
    for tol in (0.5, 10.0):
        np.testing.assert_array_equal(classify(t, q, status, settle_tol=tol, u_ratio=0.0, settle_body=False)[0],
                                      reference_classify(t, q, status, settle_tol=tol, u_ratio=0.0)[0])


# ---------------------------------------------------------------- classify on hand-built shapes

@pytest.mark.parametrize("phi", [2.2, np.pi])
def test_arch_and_u_are_flips(phi):
    q = arch(phi=phi)
    f = features(q)
    assert f["crossings"] == 0
    assert f["u_ratio"] == pytest.approx(1.0)
    assert f["turning"] == pytest.approx(phi * (1 - 1 / 30))    # midpoint sampling
    assert f["end_gap"] < 0                                     # ends crossed, as in the runs
    cls, _ = classify(T2, records(q), [0])
    assert cls.tolist() == [FLIP]
    assert fourier_class(q) == FLIP


def test_single_loop_has_one_crossing_and_is_a_loop():
    q = single_loop()
    f = features(q)
    assert f["crossings"] == 1
    assert f["end_gap"] < 0
    assert abs(f["turning"]) == pytest.approx(2 * np.pi - 2 * BETA, abs=0.1)
    assert classify(T2, records(q), [0])[0].tolist() == [LOOP]
    assert fourier_class(q) == LOOP


def test_figure_eight_has_two_crossings_and_is_a_knot():
    q = figure_eight()
    f = features(q)
    assert f["crossings"] == 2
    assert abs(f["turning"]) < 1e-9 and f["dft_a1"] < 1e-9      # first Fourier mode vanishes
    assert classify(T2, records(q), [0])[0].tolist() == [KNOT]
    assert fourier_class(q) == KNOT


def test_multi_turn_curl_is_a_knot():
    q = prolate_cycloid_curl()
    f = features(q)
    assert f["crossings"] == 3
    assert abs(f["turning"]) > 5.5 * np.pi
    assert classify(T2, records(q), [0])[0].tolist() == [KNOT]
    assert fourier_class(q) == KNOT


def test_uncrossed_s_shape_is_a_knot_unless_u_ratio_is_off():
    q = s_shape()
    f = features(q)
    assert f["crossings"] == 0
    assert f["u_ratio"] < 0.1
    assert classify(T2, records(q), [0])[0].tolist() == [KNOT]
    assert classify(T2, records(q), [0], u_ratio=0.0)[0].tolist() == [FLIP]   # bare crossing count
    assert fourier_class(q) == KNOT


def test_failed_or_nan_runs_are_unsettled():
    good = records(arch())
    q = np.concatenate([good, good, good])
    q[2, 0, 5] = np.nan                        # a NaN in an earlier record is enough
    cls, f = classify(T2, q, [0, 1, 0])
    assert cls.tolist() == [FLIP, UNSETTLED, UNSETTLED]
    assert f["finite"].tolist() == [True, True, False]
    assert np.isnan(f["turning"][2]) and f["crossings"][2] == -1


def test_shape_still_moving_or_changing_topology_is_unsettled():
    """Between the last two records: (0) an arch compressed by the drive (settled), (1) the same
    ends but the arch snapped from above to below the line (moving), (2) a loop that became an
    arch (crossing count changed)."""
    q = np.stack([np.stack([arch(phi=2.2), arch(phi=2.3)]),
                  np.stack([arch(phi=2.2), arch(phi=2.3, up=False)]),
                  np.stack([single_loop(30), arch(phi=2.3)])])
    ratio = settle_ratio(q)
    assert ratio[0] < 3.0 < ratio[1]
    cls, f = classify(np.array([0.0, 0.5, 0.9, 1.0]), np.concatenate([q, q], axis=1), np.zeros(3, int))
    assert cls.tolist() == [FLIP, UNSETTLED, UNSETTLED]
    assert f["crossings"].tolist() == [0, 0, 0] and f["crossings_prev"].tolist() == [0, 0, 1]
    # the rule follows settle_tol
    assert classify(T2, q[1:2], [0], settle_tol=np.inf)[0].tolist() == [FLIP]


def test_settle_ratio_ignores_translation_and_the_drive():
    """Translating the whole shape does not move it; a shape carried rigidly while the far end
    moves is measured relative to x_1 in units of the far end's motion."""
    q0 = arch()
    q1 = q0.copy()
    q1[:2] += [0.3, 0.0]
    assert settle_ratio(records(q1, q0)).tolist() == [0.0]
    # ends approaching: shorter chord, same circular-arc family
    rec = records(arch(phi=2.25, x1=(0.95, 0.0)), arch(phi=2.2))
    assert 1.0 <= settle_ratio(rec, body=False) < 3.0          # relative to x_1: node N+1 counts
    assert 0.0 < settle_ratio(rec) <= settle_ratio(rec, body=False)   # body frame: never more


# ---------------------------------------------------------------- Fourier diagnostics

def random_q(rng, shape, n):
    q = np.zeros(shape + (n + 2,))
    q[..., :2] = rng.normal(size=shape + (2,))
    q[..., 2:] = rng.normal(scale=0.4, size=shape + (n,))
    return q


def test_dft_index_convention():
    rng = np.random.default_rng(3)
    n = 30
    q = random_q(rng, (5, 4), n)
    a = dft_amplitudes(q)
    th = segment_angles(q)
    assert a.shape == (5, 4, n - 1)
    np.testing.assert_allclose(a[..., 0], np.abs(th[..., -1] - th[..., 0]), rtol=1e-12)
    # one period of a cosine over the joints alpha_2..alpha_N is the paper's a_2 (index 1)
    j = np.arange(n - 1)
    q1 = np.zeros(n + 2)
    q1[3:] = 0.1 * np.cos(2 * np.pi * j / (n - 1))
    a1 = dft_amplitudes(q1)
    assert a1[1] == pytest.approx(0.1 * (n - 1) / 2) and a1[-1] == pytest.approx(a1[1])
    assert a1[0] < 1e-12 and np.max(a1[2:-1]) < 1e-12


@pytest.mark.parametrize("m", [1, 2, 5, 13])
def test_sine_projection_recovers_a_pure_mode(m):
    n = 30
    h = 1.0 / n
    s = np.arange(1, n) * h                           # joint arc lengths s_j = (j-1) h
    q = np.zeros(n + 2)
    q[3:] = h * 0.7 * np.sin(m * np.pi * s)           # kappa(s) = 0.7 sin(m pi s)
    b = sine_amplitudes(q, kmax=20)
    assert b.shape == (20,)
    assert b[m - 1] == pytest.approx(0.7, abs=1e-3)
    assert np.max(np.abs(np.delete(b, m - 1))) < 1e-3
    # signed, linear, batched
    np.testing.assert_allclose(sine_amplitudes(np.stack([q, -2 * q]), kmax=20), np.stack([b, -2 * b]),
                               atol=1e-14)


def test_peak_times():
    t = np.linspace(0.0, 1.0, 101)
    centres = np.array([0.2, 0.5, 0.9])
    amp = np.exp(-((t[:, None] - centres[None, :]) / 0.05) ** 2)
    np.testing.assert_allclose(peak_times(t, amp), centres, atol=1e-12)
    np.testing.assert_allclose(peak_times(t, amp, t_max=0.6), [0.2, 0.5, 0.6], atol=1e-12)
    with pytest.raises(ValueError):
        peak_times(t, amp[:-1])


def test_fit_peak_law_recovers_beta_and_its_standard_error():
    k = np.arange(4, 13)
    beta, t0 = 10.0, 300.0
    exact = t0 * np.exp(-beta * k ** 0.25)
    fit = fit_peak_law(k, exact)
    assert fit.beta == pytest.approx(beta, rel=1e-10) and fit.T0 == pytest.approx(t0, rel=1e-9)
    assert fit.beta_err < 1e-8 and fit.n == 9
    # multiplicative log-normal noise: estimates scatter as the reported standard errors say
    rng = np.random.default_rng(11)
    sigma = 0.05
    fits = [fit_peak_law(k, exact * np.exp(rng.normal(0, sigma, k.size))) for _ in range(2000)]
    betas = np.array([f.beta for f in fits])
    errs = np.array([f.beta_err for f in fits])
    lnt0 = np.log([f.T0 for f in fits])
    assert abs(betas.mean() - beta) < 4 * betas.std() / np.sqrt(len(fits))
    assert np.std(betas) == pytest.approx(np.sqrt(np.mean(errs ** 2)), rel=0.1)
    assert np.std(lnt0) == pytest.approx(np.sqrt(np.mean((np.array([f.T0_err / f.T0 for f in fits])) ** 2)),
                                         rel=0.1)
    cover = np.mean(np.abs(betas - beta) < 2.365 * errs)      # t(0.975, 7 dof)
    assert 0.93 < cover < 0.97
    with pytest.raises(ValueError):
        fit_peak_law(k, -exact)


# ---------------------------------------------------------------- the engine's runs (CPU)

@pytest.mark.parametrize("bu, expected", [(0.5, FLIP), (1.0, FLIP), (10.0, LOOP)])
def test_engine_runs_flip_at_low_bu_and_loop_at_bu_10(bu, expected):
    """Paper: Bu < 1.5 always flips, 2.5 < Bu < 3e3 always loops.  Measured (seed 0, runs 0-3,
    steps 2000): all four runs flip at Bu = 0.5 and 1 (|turning| 1.82 rad, 0 crossings) and loop at
    Bu = 10 (|turning| 6.28, 1 crossing), with settle ratios 1.00."""
    from warp_filament import Scene, run
    r = run(Scene(bu=bu, runs=4, steps=2000, output_times=11, seed=0), device="cpu")
    cls, f = classify(r.t, r.q, r.status)
    assert r.status.tolist() == [0, 0, 0, 0]
    assert cls.tolist() == [expected] * 4, (cls, f)
    np.testing.assert_array_equal(fourier_class(r.q[:, -1]), cls)
    assert np.all(f["settle_ratio"] < 1.5)
    assert np.all(f["end_gap"] == pytest.approx(-0.8, abs=1e-9))
    want_turning = 1.82 if expected == FLIP else 6.28
    np.testing.assert_allclose(np.abs(f["turning"]), want_turning, atol=0.02)
    assert nodes(r.q).shape == (4, 11, 31, 2)
