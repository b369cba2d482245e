"""Knot onset against the friction ratio gamma and against the classifier's thresholds.

    python studies/knot_onset.py [--gamma 0.25 0.5 1 2] [--runs 500] [--noise 1e-14] [--device cpu]
        [--json docs/knot_onset.json] [--png docs/knot_onset_map.png]
    (docs/knot_onset.json: the default gammas, then --gamma 0.1 and --gamma 0.15 merged in)
    python studies/knot_onset.py --from-json A.json B.json --json docs/knot_onset.json   (merge)
    python studies/knot_onset.py --from-json docs/knot_onset.json --png docs/knot_onset_map.png [--tables]
    python studies/knot_onset.py --gamma 0.5 0.25 --noise 1e-10 --json docs/knot_onset_noise.json

(a) gamma.  For every gamma = eta_par / eta_perp and every Bu of two grids, a high one for the knot
onset (8 values, log from 100 to 1e4) and a low one for the flip/loop band (14 values, log from
0.3 to 8), the engine at the Fig. 5 (left) settings (``sweeps/paper_fig6_left.toml``: N = 30, a = 0,
C = 0, bdf3, t_final = 0.9 / Bu, noise variance 1e-14, seed 0, 51 records) integrates ``--runs``
runs (run i of every point is the same standard-normal draw) and classifies them.  --noise sets
another initial noise variance (1e-10: the one that moves the flip/loop zone to the paper's).

(b) thresholds.  The same runs, re-classified (nothing integrated again) by
  * ``classify`` with u_ratio in {0 (crossing count only), 0.1, 0.5 (default), 0.9} and settle_tol
    in {1.5, 3 (default), 10, inf}: both are parameters of ``classify``;
  * the settle window: ``classify`` on two records Delta tau = 0.02 (default, the last two of
    51), 0.1, 0.2 or 0.5 apart (records -1-w and -1);
  * the paper's Fourier criterion ``fourier_class`` on the final state with the knot threshold
    knot_a1 (a_1 below it: knot) in {1e-3, 1e-2, 0.1, pi/4 (default), pi/2}.
No module constant is changed: every threshold is a keyword of the classify functions.

The JSON holds, per (gamma, Bu, classifier variant), the class counts and each class fraction's
95 % Wilson interval; docs/results.md ("Knot onset: gamma and the classifier's thresholds") reads
it.  --png draws the (Bu, gamma) class map: the classes present at each point (>= 2 % of the
settled runs), and the knot fraction against Bu per gamma with its Wilson band.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from warp_filament import Scene, run
from warp_filament.classify import CLASS_CODES, CLASS_NAMES, classify, fourier_class
from warp_filament.stats import class_frequencies

HIGH_BU = np.geomspace(100.0, 1e4, 8)
LOW_BU = np.geomspace(0.3, 8.0, 14)
WINDOWS = (1, 5, 10, 25)            # records between the two the settle test compares (51 records)
U_RATIOS = (0.0, 0.1, 0.5, 0.9)
SETTLE_TOLS = (1.5, 3.0, 10.0, np.inf)
KNOT_A1 = (1e-3, 1e-2, 0.1, np.pi / 4, np.pi / 2)


def variants(tau, q, status):
    """{variant name: class codes (runs,)} of one point's runs (module docstring, (b))."""
    out = {}
    for u in U_RATIOS:
        out[f"u_ratio={u:g}"] = classify(tau, q, status, u_ratio=u)[0]
    for s in SETTLE_TOLS:
        out[f"settle_tol={s:g}"] = classify(tau, q, status, settle_tol=s)[0]
    for w in WINDOWS:
        idx = [-1 - w, -1]
        out[f"window={tau[-1] - tau[-1 - w]:.2g}"] = classify(tau[idx], q[:, idx], status)[0]
    for k in KNOT_A1:
        c = fourier_class(q[:, -1], knot_a1=k)
        out[f"fourier knot_a1={k:.3g}"] = np.where(status != 0, CLASS_CODES["unsettled"], c)
    return out


def row_of(gamma, bu, name, cls, wall=None):
    fr = class_frequencies(cls)
    row = {"gamma": gamma, "bu": float(bu), "variant": name, "runs": int(cls.size),
           "counts": {c: int(fr.counts[i]) for i, c in enumerate(CLASS_NAMES)},
           **{f"{c}_ci95": [float(fr.low[i]), float(fr.high[i])] for i, c in enumerate(CLASS_NAMES)}}
    if wall is not None:
        row["wall_s"] = wall
    return row


def compute(gammas, runs, device, noise=1e-14):
    rows = []
    for g in gammas:
        for bu in np.concatenate([LOW_BU, HIGH_BU]):
            sc = Scene(bu=float(bu), runs=runs, seed=0, noise_variance=noise, gamma=g, output_times=51)
            t0 = time.perf_counter()
            r = run(sc, device=device)
            wall = time.perf_counter() - t0
            for name, cls in variants(np.asarray(r.tau), np.asarray(r.q), np.asarray(r.status)).items():
                rows.append(row_of(g, bu, name, cls, wall if name == "u_ratio=0.5" else None))
                if noise != 1e-14:
                    rows[-1]["noise_variance"] = noise
            dflt = next(x for x in rows[::-1] if x["variant"] == "u_ratio=0.5")
            print(json.dumps({"gamma": g, "bu": float(bu), "default": dflt["counts"], "wall_s": wall}), flush=True)
    return rows


def frac(row, c):
    n = sum(row["counts"][k] for k in ("flip", "loop", "knot"))       # settled runs
    return row["counts"][c] / n if n else float("nan")


def summary(rows, variant="u_ratio=0.5", p_min=0.02, frequent=0.10):
    """Per gamma: loops appear (first Bu with loops >= p_min of settled runs), flips disappear (last
    Bu with flips >= p_min), knots appear (first Bu >= p_min), knots frequent (first Bu >= frequent)."""
    out = {}
    for g in sorted({r["gamma"] for r in rows}):
        rs = sorted((r for r in rows if r["gamma"] == g and r["variant"] == variant), key=lambda r: r["bu"])
        bu = np.array([r["bu"] for r in rs])
        fl, lo, kn = (np.array([frac(r, c) for r in rs]) for c in ("flip", "loop", "knot"))
        first = lambda m: float(bu[np.argmax(m)]) if np.any(m) else None       # noqa: E731
        out[g] = {"loops_appear": first(lo >= p_min),
                  "flips_disappear": float(bu[np.flatnonzero(fl >= p_min)[-1]]) if np.any(fl >= p_min) else None,
                  "knots_appear": first(kn >= p_min), "knots_frequent": first(kn >= frequent),
                  "knot_fraction_max": float(np.nanmax(kn))}
    return out


def _curves(ax, rs, gam, cls, dashed=None):
    """Fraction of all runs in class ``cls`` against Bu, one colour per gamma, with the Wilson band;
    the low and high Bu grids drawn apart (nothing joins 8 to 100); ``dashed``: a second class
    drawn dashed on the high grid where it reaches 2 %."""
    for i, g in enumerate(gam):
        col = f"C{i}"
        for lo_b, hi_b, lab in ((0.0, 50.0, True), (50.0, np.inf, False)):
            sel = sorted((r for r in rs if r["gamma"] == g and lo_b <= r["bu"] < hi_b), key=lambda r: r["bu"])
            b = np.array([r["bu"] for r in sel])
            k = np.array([r["counts"][cls] / r["runs"] for r in sel])
            lo, hi = np.array([r[f"{cls}_ci95"] for r in sel]).T
            ax.plot(b, k, "o-", ms=3, color=col, label=f"{cls}, $\\gamma$ = {g:g}" if lab else None)
            ax.fill_between(b, lo, hi, color=col, alpha=0.2)
            if dashed and not lab:                       # the second class on the high grid only
                d = np.array([r["counts"][dashed] / r["runs"] for r in sel])
                if np.any(d >= 0.02):
                    ax.plot(b, d, "s--", ms=2, lw=0.8, color=col, label=f"{dashed}, $\\gamma$ = {g:g}")
    ax.axvline(3e3, color="k", ls=":", lw=0.8)
    ax.text(3.1e3, 0.3, "paper: knots frequent above ~3e3", fontsize=6, rotation=90)
    ax.axvspan(1.5, 2.5, color="0.85", zorder=0)
    ax.text(1.55, 0.55, "paper's\nflip/loop", fontsize=6)
    ax.set_xscale("log")
    ax.set_xlabel("Bu")
    ax.set_ylabel(f"fraction of all runs (95 % Wilson)")


def draw(rows, png, variant="u_ratio=0.5", fourier="fourier knot_a1=0.001"):
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    from warp_filament.plots import CLASS_COLOURS, region_labels

    rs = [r for r in rows if r["variant"] == variant]
    gam = sorted({r["gamma"] for r in rs})
    bus = sorted({r["bu"] for r in rs})
    fr = np.array([[frac(r, c) for c in CLASS_NAMES[:3]] + [np.nan] for r in rs])
    unsettled = np.array([r["counts"]["unsettled"] / r["runs"] for r in rs])
    lab = region_labels(fr, CLASS_NAMES, unsettled=unsettled)
    kinds = sorted(set(lab), key=lambda s: (s.count("+"), s))
    palette = {**CLASS_COLOURS, "flip+loop": "tab:purple", "loop+knot": "tab:olive", "flip+knot": "tab:cyan",
               "flip+loop+knot": "k", "none": "0.8", "mostly unsettled": "0.5"}
    grid = np.full((len(gam), len(bus)), np.nan)
    for r, lb in zip(rs, lab):
        grid[gam.index(r["gamma"]), bus.index(r["bu"])] = kinds.index(lb)
    fig = Figure(figsize=(16, 5.4))
    ax, bx, cx = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1.3, 1, 1]})
    cols = [palette.get(k, "0.5") for k in kinds]
    ax.pcolormesh(np.arange(len(bus)), np.arange(len(gam)), grid, cmap=ListedColormap(cols),
                  vmin=-0.5, vmax=len(kinds) - 0.5, shading="nearest")
    ax.set_xticks(np.arange(len(bus)), [f"{b:.3g}" for b in bus], rotation=60, fontsize=7)
    ax.set_yticks(np.arange(len(gam)), [f"{g:g}" for g in gam])
    ax.set_xlabel("Bu (grid points, not to scale)")
    ax.set_ylabel(r"$\gamma = \eta_\parallel / \eta_\perp$")
    ax.set_title(f"classes present (>= 2 % of settled runs), {rs[0]['runs']} runs per point", fontsize=9)
    ax.legend(handles=[Patch(color=c, label=k) for k, c in zip(kinds, cols)], fontsize=7,
              loc="upper left", bbox_to_anchor=(0.0, -0.3), ncol=len(kinds))
    _curves(bx, rs, gam, "knot", dashed="unsettled")
    bx.set_title("knots, geometric classifier (default)", fontsize=9)
    bx.legend(fontsize=6, ncol=2, loc="upper left", bbox_to_anchor=(0.0, -0.16))
    fs = [r for r in rows if r["variant"] == fourier]
    if fs:
        _curves(cx, fs, gam, "knot", dashed="flip")
        cx.set_title(f"knots, Fourier criterion {fourier.split()[-1]} (S-shapes above it: 'flip')", fontsize=9)
        cx.legend(fontsize=6, ncol=2, loc="upper left", bbox_to_anchor=(0.0, -0.16))
    fig.tight_layout()
    fig.savefig(png, dpi=120)


def _pct(r, c):
    lo, hi = r[f"{c}_ci95"]
    return f"{100 * r['counts'][c] / r['runs']:.0f} [{100 * lo:.0f}-{100 * hi:.0f}]"


def tables(rows, variant="u_ratio=0.5"):
    """Markdown tables of docs/results.md: knot % [95 % Wilson] per (Bu, gamma) on the high grid, the
    flip/loop band per gamma, and per classifier variant the onset summary (all gammas)."""
    out = []
    gam = sorted({r["gamma"] for r in rows})
    rs = [r for r in rows if r["variant"] == variant]
    high = sorted({r["bu"] for r in rs if r["bu"] >= 50})
    out.append("| Bu | " + " | ".join(f"gamma = {g:g}" for g in gam) + " |")
    out.append("|---" * (len(gam) + 1) + "|")
    for b in high:
        cells = []
        for g in gam:
            r = next(x for x in rs if x["gamma"] == g and x["bu"] == b)
            u = r["counts"]["unsettled"]
            cells.append(_pct(r, "knot") + (f" ({u} unsettled)" if u else ""))
        out.append(f"| {b:.4g} | " + " | ".join(cells) + " |")
    out.append("")
    out.append("| gamma | " + " | ".join(f"Bu = {b:.3g}" for b in sorted({r['bu'] for r in rs if r['bu'] < 50})) + " |")
    out.append("|---" * (1 + len({r['bu'] for r in rs if r['bu'] < 50})) + "|")
    for g in gam:
        sel = sorted((x for x in rs if x["gamma"] == g and x["bu"] < 50), key=lambda x: x["bu"])
        out.append(f"| {g:g} | " + " | ".join(f"{x['counts']['flip']}/{x['counts']['loop']}" for x in sel) + " |")
    out.append("")
    out.append("| classifier | gamma | loops appear | flips gone | knots >= 2 % | knots >= 10 % | knot % at Bu = 1389 / 2683 / 1e4 | largest flip % at Bu >= 100 | largest unsettled % |")
    out.append("|---|---|---|---|---|---|---|---|---|")
    variants_ = sorted({r["variant"] for r in rows}, key=lambda v: (not v.startswith("u_ratio=0.5"), v))
    for v in variants_:
        sm = summary(rows, v)
        for g in gam:
            sel = sorted((x for x in rows if x["gamma"] == g and x["variant"] == v), key=lambda x: x["bu"])
            at = {round(x["bu"]): x for x in sel}
            f = lambda y: "-" if y is None else f"{y:.3g}"          # noqa: E731
            kn = " / ".join(_pct(at[b], "knot") for b in (1389, 2683, 10000) if b in at)
            flips = max((100 * x["counts"]["flip"] / x["runs"] for x in sel if x["bu"] >= 50), default=0)
            uns = max(100 * x["counts"]["unsettled"] / x["runs"] for x in sel)
            s_ = sm[g]
            out.append(f"| {v} | {g:g} | {f(s_['loops_appear'])} | {f(s_['flips_disappear'])} | {f(s_['knots_appear'])} "
                       f"| {f(s_['knots_frequent'])} | {kn} | {flips:.0f} | {uns:.0f} |")
    return "\n".join(out)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--gamma", type=float, nargs="+", default=[0.25, 0.5, 1.0, 2.0])
    p.add_argument("--runs", type=int, default=500)
    p.add_argument("--noise", type=float, default=1e-14, help="initial noise variance (rows say it when not 1e-14)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", default=None)
    p.add_argument("--png", default=None)
    p.add_argument("--from-json", default=None, nargs="+", help="JSON files of earlier runs (rows merged)")
    p.add_argument("--tables", action="store_true", help="print the markdown tables of docs/results.md")
    args = p.parse_args()
    if args.from_json:
        data = {"rows": []}
        for path in args.from_json:
            with open(path) as f:
                d = json.load(f)
            data = ({**d, "rows": data["rows"] + d["rows"], "wall_s": data.get("wall_s", 0) + d.get("wall_s", 0),
                     "gammas_added": data.get("gammas_added", []) + [sorted({r["gamma"] for r in d["rows"]})]}
                    if data["rows"] else d)
        rows = data["rows"]
    else:
        t0 = time.perf_counter()
        rows = compute(args.gamma, args.runs, args.device, args.noise)
        data = {"runs": args.runs, "settings": "sweeps/paper_fig6_left.toml (N = 30, a = 0, C = 0, bdf3, "
                f"t_final = 0.9 / Bu, noise variance {args.noise:g}, seed 0, 51 records)", "wall_s": time.perf_counter() - t0,
                "rows": rows}
    data["summary"] = {v: {str(g): s for g, s in summary(rows, v).items()}
                       for v in sorted({r["variant"] for r in rows})}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(data, f, indent=1)
    if args.png:
        draw(rows, args.png)
    print(tables(rows) if args.tables else json.dumps(data["summary"]["u_ratio=0.5"], indent=1))


if __name__ == "__main__":
    main()
