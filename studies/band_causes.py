"""Other candidate causes of the band differences: final-time convention, N, and the classifier.

    python studies/band_causes.py [--bu 0.8 1.07 1.4 1.8 2.3 80 320 1280 5120] [--runs 100]
        [--t-final 0.5 0.7 0.9] [--n 20 30 40] [--device cpu] [--json docs/band_causes.json]

Every row integrates ``--runs`` runs (the paper's noise, variance 1e-14, seed 0; a = 0, C = 0;
bdf3 at 4000 uniform steps + the geometric start, 51 records, as the Fig. 6 sweep) at each Bu,
changing one setting from our defaults (t_final = 0.9 / Bu, N = 30):
  * ``t_final``: the run ends at t_final = T / Bu for each T (the paper's 0.9 means 1.8 L of
    cumulative end displacement; 0.5 stops where the ends meet, 0.7 in between);
  * ``n``: the number of links;
  * classifier: the N = 30, T = 0.9 runs classified by the paper's Fourier criterion
    (``fourier_class``) with its knot threshold on a_1 = |theta_N - theta_1| swept, next to our
    crossing classifier.
Prints markdown tables of class counts and writes them as JSON.
Feeds docs/results.md ("Final time, N and classifier").
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from warp_filament import Scene, run
from warp_filament.classify import CLASS_NAMES, classify, fourier_class


def counts(cls) -> dict:
    return {name: int(np.sum(np.asarray(cls) == i)) for i, name in enumerate(CLASS_NAMES)}


def fmt(c: dict) -> str:
    return " / ".join(str(c[k]) for k in CLASS_NAMES)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bu", type=float, nargs="+", default=[0.8, 1.07, 1.4, 1.8, 2.3, 80.0, 320.0, 1280.0, 5120.0])
    p.add_argument("--runs", type=int, default=100)
    p.add_argument("--t-final", type=float, nargs="+", default=[0.5, 0.7, 0.9])
    p.add_argument("--n", type=int, nargs="+", default=[20, 30, 40])
    p.add_argument("--knot-a1", type=float, nargs="+", default=[0.25 * np.pi, 0.5 * np.pi, 1.0 * np.pi])
    p.add_argument("--steps", type=int, default=4000)
    p.add_argument("--device", default=None)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    out = {"runs": args.runs, "steps": args.steps, "t_final": [], "n": [], "classifier": []}
    base = {}
    for bu in args.bu:
        for T in args.t_final:
            sc = Scene(bu=bu, t_final=T / bu, runs=args.runs, seed=0, steps=args.steps, output_times=51)
            r = run(sc, device=args.device)
            c, _ = classify(r.tau, r.q, r.status)
            out["t_final"].append({"bu": bu, "T": T, "counts": counts(c)})
            if T == 0.9:
                base[bu] = (r, c)
        for n in args.n:
            if n == 30 and bu in base:
                r, c = base[bu]
            else:
                r = run(Scene(bu=bu, n_segments=n, runs=args.runs, seed=0, steps=args.steps, output_times=51),
                        device=args.device)
                c, _ = classify(r.tau, r.q, r.status)
            out["n"].append({"bu": bu, "n": n, "counts": counts(c)})
        if bu in base:
            r, c = base[bu]
            row = {"bu": bu, "crossings": counts(c)}
            ok = r.status == 0
            for k in args.knot_a1:
                f = np.where(ok, fourier_class(np.where(ok[:, None], r.q[:, -1], 0.0), knot_a1=k), 3)
                row[f"fourier_knot_a1_{k:.3f}"] = counts(f)
            out["classifier"].append(row)
        print(f"Bu {bu:g} done", flush=True)
    print(f"\nclass counts flip / loop / knot / unsettled of {args.runs} runs\n")
    print("| Bu | " + " | ".join(f"t_final = {T:g}/Bu" for T in args.t_final) + " |")
    print("|---|" + "---|" * len(args.t_final))
    for bu in args.bu:
        cells = [fmt(r["counts"]) for r in out["t_final"] if r["bu"] == bu]
        print(f"| {bu:g} | " + " | ".join(cells) + " |")
    print("\n| Bu | " + " | ".join(f"N = {n}" for n in args.n) + " |")
    print("|---|" + "---|" * len(args.n))
    for bu in args.bu:
        cells = [fmt(r["counts"]) for r in out["n"] if r["bu"] == bu]
        print(f"| {bu:g} | " + " | ".join(cells) + " |")
    keys = [k for k in out["classifier"][0] if k != "bu"] if out["classifier"] else []
    print("\n| Bu | " + " | ".join(keys) + " |")
    print("|---|" + "---|" * len(keys))
    for row in out["classifier"]:
        print(f"| {row['bu']:g} | " + " | ".join(fmt(row[k]) for k in keys) + " |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
