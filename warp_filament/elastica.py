"""Fig. 2: the static Euler elastica of the paper's clamped case, exactly, and the engine against it.

Boundary conditions (those of the engine with a strong clamp, C -> infinity, and of the paper's
Fig. 2, "a clamped extremity"): the proximal end x_0 is clamped along e_x (theta(0) = 0), the
distal end x_L is pinned (free to rotate, zero moment), both ends stay on the x axis and approach
each other by the end displacement d (chord x_L - x_0 = L - d; d runs from 0 to 1.8 L in the
paper's runs, the ends cross at d = L).  Units: L = E_b = 1, forces in E_b / L^2.

Static balance: n' = 0, m' + (t x n)_z = 0, m = theta'.  With the contact force on the distal end
f_N = -P (cos psi, sin psi) and the one on the proximal end f_0 = -f_N, the angle phi = theta - psi
obeys phi'' + P sin phi = 0 (the paper's E_b theta_ss + F sin theta = 0 in the force's frame),
phi'(L) = 0 at the pin.  With lambda = sqrt(P) and sin(phi / 2) = k sin u (k = sin(phi_max / 2),
the elliptic modulus; m = k^2 is scipy's parameter), ds = du / (lambda sqrt(1 - m sin^2 u)), and

    lambda L = F(u_L) - F(u_0),
    X = int cos phi ds = [2 E(u) - F(u)]_{u_0}^{u_L} / lambda,  Y = int sin phi ds = -2 k [cos u]_{u_0}^{u_L} / lambda,

F, E the incomplete elliptic integrals of the first and second kinds (scipy.special.ellipkinc,
ellipeinc).  The pin is at u_L = 3 pi / 2, the clamp fixes psi = -2 arcsin(k sin u_0); the chord
in the lab frame is (X cos psi - Y sin psi, X sin psi + Y cos psi), and its y component must vanish:
for each u_0 this fixes the modulus k (``modulus``).  u_0 runs from 3 pi / 2 - 4.4934 (Euler's
onset, tan(lambda L) = lambda L, P_c = 20.19) to pi (d -> 2 L, a tight loop at the clamp) along the
fundamental branch, and d grows monotonically along it, so ``solve(d)`` finds u_0 by bisection.
f_0x = P cos psi is > 0 (compressive) for d < 0.812, < 0 (the "flipping" phase) for
0.812 < d < 1.358, > 0 again after (the loop tightens).

The engine's clamp is a torsional spring, moment -C theta(0) (C = 100 in the paper's clamped runs):
``clamp=C`` solves that problem exactly as well (theta'(0) = C theta(0), so psi gains
theta(0) = 2 k lambda cos(u_0) / C; onset at cot(lambda) = lambda / C + 1 / lambda, P_c = 19.80
for C = 100).  ``clamp=None`` is the exact clamp of the paper's Fig. 2.
"""
from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np
from scipy.optimize import brentq
from scipy.special import ellipeinc, ellipj, ellipkinc

U_L = 1.5 * np.pi                       # amplitude at the pin (an inflection point, phi' = 0)
LAMBDA_C = 4.493409457909064            # first root of tan x = x: clamped-pinned Euler load lambda_c^2
P_EULER = LAMBDA_C ** 2                 # 20.19 E_b / L^2
U0_ONSET = U_L - LAMBDA_C               # u_0 at the onset (k -> 0)


class Elastica(NamedTuple):
    """One static state (L = E_b = 1): end displacement d, modulus m = k^2, amplitude u_0 at the
    clamp, load P = lambda^2 along the angle psi, contact force f_0 = P (cos psi, sin psi) on the
    clamped end (f_0x > 0 compressive; f_0y's sign is the buckling side's, here y < 0 first), and
    the clamp's spring stiffness C (None: an exact clamp, theta(0) = 0)."""
    d: float
    m: float
    u0: float
    lam: float
    psi: float
    f0x: float
    f0y: float
    clamp: float | None = None


def onset_lambda(clamp: float | None = None) -> float:
    """lambda_c = sqrt(Euler load) of the clamped-pinned elastica: the first root of tan x = x for
    an exact clamp (4.4934, P_c = 20.19), of cot x = x / C + 1 / x for a spring clamp C > 0
    (C = 100: 4.4494, P_c = 19.80; C -> 0 gives pi, the pinned-pinned load)."""
    if clamp is None:
        return LAMBDA_C
    if not clamp > 0:
        raise ValueError(f"clamp C must be > 0 (or None: exact clamp), got {clamp}")
    return brentq(lambda x: 1.0 / np.tan(x) - x / clamp - 1.0 / x, np.pi + 1e-12, LAMBDA_C)


def _frame(u0: float, m: float, clamp: float | None = None):
    """(lambda, X, Y, psi) of the branch at amplitude u0 and parameter m (see module doc).  A spring
    clamp C adds theta(0) = theta'(0) / C = 2 k lambda cos(u0) / C to psi (the clamp's moment
    balance, C theta(0) = E_b theta'(0))."""
    k = np.sqrt(m)
    lam = ellipkinc(U_L, m) - ellipkinc(u0, m)
    x_f = (2 * ellipeinc(U_L, m) - ellipkinc(U_L, m) - 2 * ellipeinc(u0, m) + ellipkinc(u0, m)) / lam
    y_f = 2 * k * np.cos(u0) / lam                      # cos(U_L) = 0
    psi = -2 * np.arcsin(k * np.sin(u0))
    if clamp is not None:
        psi = psi + 2 * k * lam * np.cos(u0) / clamp
    return lam, x_f, y_f, psi


def _chord(u0: float, m: float, clamp: float | None = None):
    """Lab-frame chord (R_x, R_y) = x_L - x_0 of the state (u0, m)."""
    lam, x_f, y_f, psi = _frame(u0, m, clamp)
    return x_f * np.cos(psi) - y_f * np.sin(psi), x_f * np.sin(psi) + y_f * np.cos(psi)


def _m_of(z: float) -> float:
    """Parameter m = 1 - 10^-z: z in (0, 16) resolves both m -> 0 and m -> 1."""
    return 1.0 - 10.0 ** (-z)


def modulus(u0: float, clamp: float | None = None) -> float:
    """The parameter m = k^2 that puts the pinned end on the x axis (R_y = 0) at amplitude u0,
    onset < u0 < pi: the root of smallest m (the fundamental branch), by bisection in
    z = -log10(1 - m)."""
    lo = U_L - onset_lambda(clamp)
    if not (lo < u0 < np.pi):
        raise ValueError(f"u0 must lie in ({lo:.6f}, pi), got {u0}")
    g = lambda z: _chord(u0, _m_of(z), clamp)[1]
    zs = np.concatenate([np.logspace(-14, -1, 14), np.linspace(0.2, 15.9, 158)])
    vals = np.array([g(z) for z in zs])
    sign = np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0]
    if sign.size == 0:
        raise ValueError(f"no clamped-pinned state at u0 = {u0} (beyond float64 resolution of m near 1)")
    i = sign[0]
    return _m_of(brentq(g, zs[i], zs[i + 1], xtol=1e-15, rtol=1e-15))


def state_at_u0(u0: float, clamp: float | None = None) -> Elastica:
    """The static state at amplitude u0 (see ``modulus``)."""
    m = modulus(u0, clamp)
    lam, x_f, y_f, psi = _frame(u0, m, clamp)
    rx, _ = _chord(u0, m, clamp)
    p = lam * lam
    return Elastica(d=float(1.0 - rx), m=float(m), u0=float(u0), lam=float(lam), psi=float(psi),
                    f0x=float(p * np.cos(psi)), f0y=float(p * np.sin(psi)), clamp=clamp)


U0_MAX = 3.085          # exact clamp: d = 1.898 there; beyond, m is within ~1e-14 of 1
D_MAX = 1.8             # the largest end displacement ``solve`` takes (units of L; beyond, 1 - m < 1e-8
                        # for the exact clamp and the shape loses digits)


def solve(d: float, clamp: float | None = None) -> Elastica:
    """The static state with end displacement d (units of L), 0 < d <= D_MAX = 1.8: bisection on
    u0 along the fundamental branch (d grows with u0).  clamp: None (exact clamp) or a spring
    stiffness C > 0 (units E_b / L, the engine's C)."""
    if not (0.0 < d <= D_MAX):
        raise ValueError(f"end displacement d must lie in (0, {D_MAX}] (units of L), got {d}")
    lo = U_L - onset_lambda(clamp) + 1e-9
    hi = _u0_hi(clamp)
    return state_at_u0(brentq(lambda u: state_at_u0(u, clamp).d - d, lo, hi, xtol=1e-13), clamp)


@lru_cache(maxsize=32)
def _u0_hi(clamp: float | None) -> float:
    """Upper end of the bisection in u0: the first of pi - 1e-9, 3.12, 3.1, U0_MAX where the state
    exists in float64 and reaches d >= D_MAX (a stiff spring clamp behaves as the exact one, whose
    modulus reaches 1 before u0 = pi)."""
    for u in (np.pi - 1e-9, 3.12, 3.1, U0_MAX):
        try:
            if state_at_u0(u, clamp).d >= D_MAX:
                return u
        except ValueError:
            continue
    raise ValueError(f"clamp C = {clamp}: the static branch does not reach d = {D_MAX} L")


def force_displacement(d, clamp: float | None = None) -> np.ndarray:
    """f_0x (units E_b / L^2) of the static clamped-pinned elastica at end displacements d (array,
    units of L, each in (0, D_MAX = 1.8]); returns an array of d's shape."""
    d = np.asarray(d, dtype=np.float64)
    return np.vectorize(lambda x: solve(float(x), clamp).f0x)(d)


def shape(st: Elastica, n: int = 201) -> np.ndarray:
    """Centreline (n, 2) of a static state, from the clamp (0, 0) at s = 0 to the pin at s = L = 1.

    u(s) = am(F(u_0) + lambda s | m) (Jacobi amplitude), then X, Y in the force's frame as in the
    module doc with u_L -> u(s), rotated by psi into the lab frame."""
    s = np.linspace(0.0, 1.0, n)
    m, lam, u0, psi = st.m, st.lam, st.u0, st.psi
    u = ellipj(ellipkinc(u0, m) + lam * s, m)[3]
    x_f = (2 * ellipeinc(u, m) - ellipkinc(u, m) - 2 * ellipeinc(u0, m) + ellipkinc(u0, m)) / lam
    y_f = -2 * np.sqrt(m) * (np.cos(u) - np.cos(u0)) / lam
    c, sn = np.cos(psi), np.sin(psi)
    return np.stack([x_f * c - y_f * sn, x_f * sn + y_f * c], axis=1)


# --- the engine against the static curve -------------------------------------------------------

WINDOWS = ((0.05, 1.0), (1.0, 1.5), (1.5, 1.8))      # end-displacement windows of the error table


def engine_curve(bu: float, n: int, clamp: float = 1e4, *, gamma: float = 0.5, n_times: int = 180,
                 steps: int = 3580, seed: int = 1, device: str = "cpu"):
    """One engine run of the paper's set-up (a = 0, noise variance 1e-14, t_final = 0.9 / Bu) with
    clamp C on the proximal end.  Returns (d, f0x, f0y), each (n_times,): the end displacement
    d = 2 Bu t (units of L) and the proximal contact force (units of E_b / L^2).
    The one call of ``engine.simulate`` in this module."""
    from .engine import simulate
    from .options import Numerics, Physics, RunParams, SaveAt

    theta0 = np.cumsum(np.random.default_rng(seed).normal(0.0, 1e-7, n))[None, :]
    r = simulate(theta0, np.zeros((1, 2)), RunParams(bu, 0.0, clamp, gamma, 0.9 / bu), numerics=Numerics(steps=steps),
                 physics=Physics(clamp_on=True), save=SaveAt(times=n_times), device=device)
    if r.status[0] != 0:
        raise RuntimeError(f"engine run Bu = {bu}, N = {n}, C = {clamp} flagged: status {r.status[0]}")
    return 2.0 * bu * r.t[0], r.forces[0, :, 0], r.forces[0, :, 1]


def static_curve(n_points: int = 176, lo: float = 0.05, hi: float = D_MAX, clamp: float | None = None):
    """(d, f0x) of the exact static curve on n_points displacements from lo to hi (units of L)."""
    d = np.linspace(lo, hi, n_points)
    return d, force_displacement(d, clamp)


def curve_error(d, f0x, static=None, window=(0.05, 1.8)) -> float:
    """Largest |f0x - f0x_static| / max(P_c, |f0x_static|) over the static curve's displacements in
    ``window`` (P_c = 20.19: absolute error in units of the Euler load where the force is small,
    relative error where it is larger); the engine's curve (d, f0x) is interpolated linearly."""
    ds, fs = static_curve() if static is None else static
    keep = (ds >= window[0] - 1e-12) & (ds <= window[1] + 1e-12)
    fi = np.interp(ds[keep], d, f0x)
    return float(np.max(np.abs(fi - fs[keep]) / np.maximum(P_EULER, np.abs(fs[keep]))))


def zero_crossings(d, f0x) -> list[float]:
    """End displacements where f0x changes sign (linear interpolation between samples) for
    d > 0.02 L (the singular start is skipped)."""
    d, f = np.asarray(d), np.asarray(f0x)
    out = []
    for i in range(1, len(d) - 1):
        if f[i] != 0.0 and np.sign(f[i]) != np.sign(f[i + 1]) and d[i] > 0.02:
            out.append(float(d[i] - f[i] * (d[i + 1] - d[i]) / (f[i + 1] - f[i])))
    return out


def static_landmarks(clamp: float | None = None) -> dict:
    """The exact curve's landmarks: its zero crossings d1, d2 (units of L) and its largest
    compressive force f_max (units of E_b / L^2) before d1, with the displacement d_at_max."""
    from scipy.optimize import minimize_scalar

    d1 = brentq(lambda x: solve(x, clamp).f0x, 0.7, 0.9, xtol=1e-12)
    d2 = brentq(lambda x: solve(x, clamp).f0x, 1.2, 1.5, xtol=1e-12)
    r = minimize_scalar(lambda x: -solve(x, clamp).f0x, bounds=(0.2, 0.7), method="bounded",
                        options=dict(xatol=1e-9))
    return dict(d1=float(d1), d2=float(d2), f_max=float(-r.fun), d_at_max=float(r.x))


def engine_landmarks(d, f0x) -> dict:
    """The landmarks of ``static_landmarks`` on an engine curve (the first two zero crossings,
    NaN if absent; the largest f0x for 0.1 <= d <= d1)."""
    z = zero_crossings(d, f0x) + [np.nan, np.nan]
    d, f = np.asarray(d), np.asarray(f0x)
    keep = (d >= 0.1) & (d <= (z[0] if np.isfinite(z[0]) else 0.8))
    return dict(d1=z[0], d2=z[1], f_max=float(f[keep].max()) if keep.any() else np.nan)


def error_table(bus=(0.01, 0.1, 1.0, 10.0), ns=(30, 60, 120), clamps=(100.0, 1e4), windows=WINDOWS,
                device: str = "cpu") -> list[dict]:
    """Rows (Bu, N, C, landmarks, ``curve_error`` per window) for every combination: ``errors``
    against the exact elastica with the same spring clamp C, ``errors_clamped`` against the exact
    clamp (the paper's Fig. 2)."""
    clamped = static_curve()
    rows = []
    for c in clamps:
        spring = static_curve(clamp=c)
        for n in ns:
            for bu in bus:
                d, f, _ = engine_curve(bu, n, c, device=device)
                rows.append(dict(bu=bu, n=n, clamp=c, windows=[list(w) for w in windows],
                                 errors=[curve_error(d, f, spring, w) for w in windows],
                                 errors_clamped=[curve_error(d, f, clamped, w) for w in windows],
                                 **engine_landmarks(d, f)))
    return rows


def _fig2_shapes(left, shapes_at) -> None:
    """Fig. 2 left: a 3 x 3 grid of exact static shapes at the end displacements ``shapes_at``,
    blue while f_0x > 0 (compression), red while f_0x < 0, as the paper draws them."""
    axs = left.subplots(3, 3, sharex=True, sharey=True)
    for ax, dd in zip(axs.ravel(), shapes_at):
        st = solve(dd)
        xy = shape(st)
        ax.plot(xy[:, 0], xy[:, 1], color="tab:blue" if st.f0x > 0 else "tab:red", lw=1.5)
        ax.plot([xy[0, 0], xy[-1, 0]], [0, 0], "k.", ms=5)
        ax.axhline(0, color="0.7", lw=0.6)
        ax.set_aspect("equal")
        ax.set_title(f"d = {dd:g} L, f_0x = {st.f0x:.1f}", fontsize=8)
    for ax in axs[-1]:
        ax.set_xlabel("x / L")
    for ax in axs[:, 0]:
        ax.set_ylabel("y / L")
    left.suptitle("exact static elastica, clamped at x = 0 (left dot), pinned end on the axis;\n"
                  "blue: f_0x > 0 (compression), red: f_0x < 0 (the flipping phase)", fontsize=9)


def _fig2_curves(ax, curves, device) -> None:
    """Fig. 2 right: f_0x against d, the exact clamp (blue/red by sign), the exact spring clamp
    C = 100 (grey dashes) and the engine runs (Bu, N, C) of ``curves``."""
    ds, fs = static_curve(400, 0.01, D_MAX)
    ax.plot(ds, np.where(fs > 0, fs, np.nan), color="tab:blue", lw=2.5, label="exact static elastica (f_0x > 0)")
    ax.plot(ds, np.where(fs <= 0, fs, np.nan), color="tab:red", lw=2.5, label="exact static elastica (f_0x < 0)")
    ds, fs = static_curve(200, 0.01, D_MAX, clamp=100.0)
    ax.plot(ds, fs, color="0.45", ls=(0, (4, 3)), lw=1.2, label="exact, spring clamp C = 100")
    for (bu, n, c), st in zip(curves, ["k-", "g-", "m-", "k--"]):
        d, f, _ = engine_curve(bu, n, c, device=device)
        keep = d >= 0.02
        ax.plot(d[keep], f[keep], st, lw=1.1, label=f"engine Bu = {bu:g}, N = {n}, C = {c:g}")
    ax.axhline(0, color="0.6", lw=0.6)
    ax.set_ylim(-40, 120)
    ax.set_xlim(0, 1.8)
    ax.set_xlabel("end displacement d / L  (= 2 Bu t for a = 0)")
    ax.set_ylabel("horizontal contact force f_0x  (E_b / L^2)")
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title("f_0x against end displacement: static elastica vs dynamic runs", fontsize=9)


def fig2(png, shapes_at=(0.1, 0.3, 0.5, 0.7, 0.9, 1.1, 1.3, 1.5, 1.7),
         curves=((0.1, 30, 100.0), (1.0, 30, 100.0), (10.0, 30, 100.0), (0.1, 120, 1e4)),
         device: str = "cpu") -> None:
    """Fig. 2 as the paper draws it, saved to ``png``: left, exact clamped-pinned shapes at the end
    displacements ``shapes_at`` (units of L); right, f_0x against d, exact and engine runs
    (Bu, N, C) of ``curves``."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 5.2))
    left, right = fig.subfigures(1, 2, width_ratios=[1, 1.2])
    _fig2_shapes(left, shapes_at)
    _fig2_curves(right.subplots(), curves, device)
    fig.savefig(png, dpi=120)
