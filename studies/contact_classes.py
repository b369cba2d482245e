"""Steric contact vs none: final-shape class frequencies along Bu.

    python studies/contact_classes.py [--bu 0.5 1 1.5 2 3 10 30 100 300 1000 3000 10000] [--runs 24]
        [--steps 8000] [--device cpu] [--json out/contact_classes.json] [--png out/contact_classes.png]

The same initial states (the paper's noise, seed 0, a = 0, C = 0, N = 30, t_final = 0.9 / Bu) are run
twice with the dense solver, without and with ``[contact]`` at its defaults (range h / 2, strength 1),
all Bu in one batch.  Each run is classified by ``classify`` (flip / loop / knot / unsettled; a run
flagged by the engine is unsettled; with contact, the contact-aware class: a crossing-free shape
wrapped round by 3 pi / 2 that touches itself is a loop, and 'crossings_only' gives the plain classes); the table gives counts with 95 % Wilson intervals, the runs
flagged per status code, and the mean number of crossings among interior segments at the end
(zero whenever contact is on and the run finished: the end links ride on the drive guides and may
cross, which is how the ends pass each other).
Feeds docs/results.md ("Steric self-contact suppresses the loop").
"""
from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from warp_filament.classify import CLASS_NAMES, classify, self_crossings
from warp_filament.diagnostics import nodes
from warp_filament import options
from warp_filament.engine import simulate
from warp_filament.options import RunParams
from warp_filament.scene import Scene, noise
from warp_filament.stats import class_frequencies


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bu", type=float, nargs="+", default=[0.5, 1, 1.5, 2, 3, 10, 30, 100, 300, 1000, 3000, 10000])
    p.add_argument("--runs", type=int, default=24)
    p.add_argument("--steps", type=int, default=8000)
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", default="out/contact_classes.json")
    p.add_argument("--png", default="out/contact_classes.png")
    args = p.parse_args()
    base = Scene(bu=1.0, solver="dense")
    n = base.n_segments
    contact = Scene(bu=1.0, solver="dense", contact_strength=1.0).contact
    th = np.cumsum(noise(base, np.arange(args.runs)), axis=1)
    bu = np.repeat(args.bu, args.runs)
    thb = np.tile(th, (len(args.bu), 1))
    rows = []
    for label, ct in (("no contact", None), ("contact", contact)):
        t0 = time.perf_counter()
        r = simulate(thb, np.zeros((len(bu), 2)), RunParams(bu, 0.0, 0.0, 0.5, 0.9 / bu),
                     **options.split(steps=args.steps, times=51, solver="dense", contact=ct), device=args.device)
        wall = time.perf_counter() - t0
        cls, feat = classify(r.t, r.q, r.status, contact_range=None if ct is None else ct[0])
        inner = self_crossings(nodes(np.nan_to_num(r.q[:, -1]))[:, 1:n, :])
        for j, b in enumerate(args.bu):
            sl = slice(j * args.runs, (j + 1) * args.runs)
            freq = class_frequencies(cls[sl])
            row = {"contact": label, "bu": b, "runs": args.runs, "steps": args.steps,
                   "flagged": {str(c): int(np.sum(r.status[sl] == c)) for c in np.unique(r.status[sl]) if c != 0},
                   "interior_crossings_mean": float(np.mean(inner[sl][r.status[sl] == 0])) if np.any(r.status[sl] == 0)
                   else None,
                   "batch_wall_s": wall}
            if ct is not None:                   # crossings-only classes of the same runs, for comparison
                plain = class_frequencies(classify(r.t, r.q, r.status)[0][sl])
                row["crossings_only"] = {name: int(plain.counts[code]) for code, name in enumerate(CLASS_NAMES)}
            for code, name in enumerate(CLASS_NAMES):
                row[name] = {"count": int(freq.counts[code]), "fraction": float(freq.fractions[code]),
                             "low": float(freq.low[code]), "high": float(freq.high[code])}
            rows.append(row)
            print(label, f"Bu {b:g}:", {k: row[k]["count"] for k in CLASS_NAMES}, "flagged", row["flagged"],
                  "interior crossings", row["interior_crossings_mean"], flush=True)
        print(f"{label}: {len(bu)} runs x {r.info['steps_total']} steps in {wall:.1f} s", flush=True)
    os.makedirs(os.path.dirname(args.json) or ".", exist_ok=True)
    with open(args.json, "w") as fh:
        json.dump(rows, fh, indent=1, default=float)
    plot(rows, args.png)


def plot(rows, png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for ax, label in zip(axs, ("no contact", "contact")):
        sub = [r for r in rows if r["contact"] == label]
        b = np.array([r["bu"] for r in sub])
        for name, color in zip(CLASS_NAMES, ("tab:blue", "tab:orange", "tab:green", "0.6")):
            f = np.array([r[name]["fraction"] for r in sub])
            lo = np.array([r[name]["low"] for r in sub])
            hi = np.array([r[name]["high"] for r in sub])
            ax.errorbar(b, f, yerr=[f - lo, hi - f], marker="o", ms=3, capsize=2, label=name, color=color)
        ax.set_xscale("log")
        ax.set_xlabel("Bu")
        ax.set_title(f"{label} ({sub[0]['runs']} runs per Bu, {sub[0]['steps']} steps)", fontsize=9)
    axs[0].set_ylabel("fraction (95 % Wilson)")
    axs[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=120)


if __name__ == "__main__":
    main()
