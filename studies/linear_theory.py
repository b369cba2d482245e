"""Linear theory for the zone edges: mode amplitudes at onset as functions of Bu and the noise.

    python studies/linear_theory.py [--bu-range 0.2 20 60] [--variance 1e-18 1e-14 1e-10 1e-8]
        [--draws 400] [--onset 0.02] [--noise-map docs/noise_map.json] [--json docs/linear_theory.json]

Model (the paper's first open question).  About the straight state compressed by the force P(t),
small transverse deflections y = sum_k A_k sin(k pi x) of the pinned filament (C = 0; drag 1,
bending stiffness 1, unit length: model.md's units) obey

    dA_k/dt = lam_k (P - lam_k) A_k,      lam_k = (2 N sin(k pi / 2N))^2      (k = 1..N-1),

the discrete N-link spectrum (-> (k pi)^2 for k << N), and inextensibility fixes P: the stored
shortening S = sum_k lam_k A_k^2 / 4 grows at the drive's rate 2 Bu (both ends, a = 0), so

    P = (2 Bu + sum_k w_k lam_k A_k^2) / sum_k w_k A_k^2,     w_k = lam_k^2 / 2.

Integrated in log amplitudes (u_k = ln |A_k|, du_k/dt = lam_k (P - lam_k)) from the projection of
the paper's random-walk noise (variance ``v`` per angle) until the shortening reaches ``--onset``
(the end of the linear regime; S = S_0 + 2 Bu t, so the onset time is known).  Reported per
(Bu, v), averaged over ``--draws`` noise draws: the energy-weighted mode number
k_bar = sum_k k lam_k A_k^2 / sum_k lam_k A_k^2 and the energy fraction of mode 1 at onset.

Prediction for the bands: if the final class is decided by the modal content at onset, a zone
edge sits at a fixed k_bar, so the edge at variance v lies where k_bar(Bu, v) equals k_bar at the
edge measured for the reference variance.  The script prints those predicted edges for every v
(from the reference edge given or read from ``--noise-map``) and, with a noise map, the measured
edges (loop fraction crossing 50 %) beside them.
Feeds docs/results.md ("Linear theory for the zone edges").
"""
from __future__ import annotations

import argparse
import json

import numpy as np
from scipy.integrate import solve_ivp


def spectrum(n: int) -> np.ndarray:
    """lam_k (k = 1..n-1) of the N-link bending operator (pinned ends)."""
    k = np.arange(1, n)
    return (2.0 * n * np.sin(k * np.pi / (2.0 * n))) ** 2


def initial_modes(n: int, variance: float, draws: int, seed: int = 0) -> np.ndarray:
    """(draws, n-1) |A_k| of the paper's noise: theta_i a random walk of increments N(0, variance)
    (theta_1 included), minus its mean (pinned ends: no net rotation of the chord), projected on
    the tangent modes theta = sum_k A_k k_eff cos(k pi x), k_eff = sqrt(lam_k)."""
    rng = np.random.default_rng(seed)
    theta = np.cumsum(rng.normal(0.0, np.sqrt(variance), (draws, n)), axis=1)
    theta -= theta.mean(axis=1, keepdims=True)
    x = (np.arange(n) + 0.5) / n
    k = np.arange(1, n)
    b = 2.0 / n * theta @ np.cos(np.pi * np.outer(x, k))        # cosine coefficients of theta
    return np.abs(b) / np.sqrt(spectrum(n))[None, :]


def onset_modes(bu: float, a0: np.ndarray, lam: np.ndarray, onset: float) -> np.ndarray:
    """|A_k| (draws, K) at the onset shortening, the log amplitudes of all draws integrated at once
    (to t = (onset - S_0) / (2 Bu); S_0 ~ variance N / 8 is negligible against the onset)."""
    w = lam**2 / 2.0
    draws, kk = a0.shape
    t_end = max(onset - float(np.mean(np.sum(lam * a0**2, axis=1))) / 4.0, 0.0) / (2.0 * bu)

    def rhs(_t, u):
        e = 2.0 * u.reshape(draws, kk)
        m = e.max(axis=1, keepdims=True)
        z = np.exp(e - m)
        p = (2.0 * bu * np.exp(-m[:, 0]) + z @ (w * lam)) / (z @ w)
        return (lam[None, :] * (p[:, None] - lam[None, :])).ravel()
    sol = solve_ivp(rhs, (0.0, t_end), np.log(a0).ravel(), method="LSODA", rtol=1e-8, atol=1e-8)
    return np.exp(sol.y[:, -1]).reshape(draws, kk)


def metrics(a: np.ndarray, lam: np.ndarray, bu: float) -> tuple[float, float, float, float]:
    """(mean energy-weighted mode number, mean energy fraction of mode 1, mean ln(E_2 / E_1),
    mean compression P at onset) over draws, E_k = lam_k A_k^2 / 4 the shortening in mode k."""
    w = lam**2 / 2.0
    p = float(np.mean((2.0 * bu + (a**2) @ (w * lam)) / ((a**2) @ w)))
    e = lam[None, :] * a**2
    r = float(np.mean(np.log(e[:, 1] / e[:, 0])))
    e /= e.sum(axis=1, keepdims=True)
    k = np.arange(1, a.shape[1] + 1)
    return float(np.mean(e @ k)), float(np.mean(e[:, 0])), r, p


def measured_edges(noise_map: dict) -> dict:
    """Variance -> Bu where the loop fraction first reaches 50 % (log-interpolated), from
    studies/noise_map.py's JSON; None where it is not crossed."""
    rows = noise_map["rows"]
    out = {}
    for v in sorted({r["noise_variance"] for r in rows}):
        rs = sorted((r for r in rows if r["noise_variance"] == v), key=lambda r: r["bu"])
        frac = [r["counts"]["loop"] / max(1, r["runs"]) for r in rs]
        edge = None
        for (r0, f0), (r1, f1) in zip(zip(rs, frac), zip(rs[1:], frac[1:])):
            if f0 < 0.5 <= f1:
                s = (0.5 - f0) / (f1 - f0)
                edge = float(np.exp(np.log(r0["bu"]) + s * (np.log(r1["bu"]) - np.log(r0["bu"]))))
                break
        out[v] = edge
    return out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bu-range", type=float, nargs=3, default=[0.2, 20.0, 41])
    p.add_argument("--variance", type=float, nargs="+", default=[1e-18, 1e-14, 1e-10, 1e-8])
    p.add_argument("--n", type=int, default=30)
    p.add_argument("--draws", type=int, default=200)
    p.add_argument("--onset", type=float, default=0.02, help="shortening (L) that ends the linear regime")
    p.add_argument("--ref-variance", type=float, default=1e-14)
    p.add_argument("--ref-edge", type=float, default=None, help="measured flip->loop edge (Bu) at --ref-variance")
    p.add_argument("--noise-map", default=None, help="JSON of studies/noise_map.py (measured edges)")
    p.add_argument("--json", default=None)
    args = p.parse_args()
    lam = spectrum(args.n)
    bus = np.geomspace(args.bu_range[0], args.bu_range[1], int(args.bu_range[2]))
    table = {}
    for v in args.variance:
        a0 = initial_modes(args.n, v, args.draws)
        table[v] = [metrics(onset_modes(bu, a0, lam, args.onset), lam, bu) for bu in bus]
        print(f"variance {v:g}: k_bar " + " ".join(f"{m[0]:.2f}" for m in table[v][::5])
              + "  ln(E2/E1) " + " ".join(f"{m[2]:.1f}" for m in table[v][::5])
              + "  P " + " ".join(f"{m[3]:.1f}" for m in table[v][::5]), flush=True)
    meas = measured_edges(json.load(open(args.noise_map))) if args.noise_map else {}
    ref_edge = args.ref_edge if args.ref_edge is not None else meas.get(args.ref_variance)
    metric_names = {"k_bar": lambda m: m[0], "ln_e2_e1": lambda m: m[2], "ln_p": lambda m: np.log(m[3])}
    pred = {name: {} for name in metric_names}
    if ref_edge is not None and args.ref_variance in table:
        lb = np.log(bus)
        for name, f in metric_names.items():
            ref_val = np.interp(np.log(ref_edge), lb, [f(m) for m in table[args.ref_variance]])
            for v in args.variance:
                val = np.array([f(m) for m in table[v]]) - ref_val
                i = np.nonzero(val[:-1] * val[1:] <= 0)[0]       # first crossing of the reference value
                j = i[0] if i.size else None
                pred[name][v] = None if j is None or val[j + 1] == val[j] else float(
                    np.exp(lb[j] + (-val[j]) / (val[j + 1] - val[j]) * (lb[j + 1] - lb[j])))
        print(f"reference edge Bu = {ref_edge:.3g} at variance {args.ref_variance:g}")
        print("| noise variance | edge at fixed k_bar | at fixed ln(E2/E1) | at fixed P_onset | measured edge |")
        print("|---|---|---|---|---|")
        fmt = (lambda x: "-" if x is None else f"{x:.3g}")
        for v in args.variance:
            print(f"| {v:g} | " + " | ".join(fmt(pred[name].get(v)) for name in metric_names)
                  + f" | {fmt(meas.get(v))} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"bu": bus.tolist(), "onset": args.onset, "n": args.n, "draws": args.draws,
                       "k_bar": {str(v): [m[0] for m in table[v]] for v in table},
                       "mode1_fraction": {str(v): [m[1] for m in table[v]] for v in table},
                       "log_e2_e1": {str(v): [m[2] for m in table[v]] for v in table},
                       "p_onset": {str(v): [m[3] for m in table[v]] for v in table},
                       "reference_edge": ref_edge, "predicted_edges": {name: {str(k): x for k, x in d.items()} for name, d in pred.items()},
                       "measured_edges": {str(k): x for k, x in meas.items()}}, f, indent=1)


if __name__ == "__main__":
    main()
