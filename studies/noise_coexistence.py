"""Thermal noise and the flip/loop coexistence zone.

    python studies/noise_coexistence.py [--bu 0.9 1.07 1.25] [--kt 0 1e-8 1e-6 1e-4] [--runs 200]
        [--steps 16000] [--json out/noise_coexistence.json]

Driven ends, a = 0, C = 0, the paper's initial noise (seed 0), implicit Euler (the thermal
scheme) for every kT including kT = 0, so that the comparison isolates the Brownian forces.
Prints class counts with 95 % Wilson intervals of the flip fraction among settled runs.
Feeds docs/results.md ("Thermal noise moves the flip/loop zone").
"""
from __future__ import annotations

import argparse
import json

from warp_filament import Scene, run
from warp_filament.classify import CLASS_CODES, CLASS_NAMES, classify
from warp_filament.stats import class_frequencies


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bu", type=float, nargs="+", default=[0.9, 1.07, 1.25])
    p.add_argument("--kt", type=float, nargs="+", default=[0.0, 1e-8, 1e-6, 1e-4])
    p.add_argument("--runs", type=int, default=200)
    p.add_argument("--steps", type=int, default=16000)
    p.add_argument("--device", default=None)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    rows = []
    print("| Bu | kT | flip | loop | knot | unsettled | flip fraction of settled (95 % CI) |")
    print("|---|---|---|---|---|---|---|")
    for bu in args.bu:
        for kt in args.kt:
            sc = Scene(bu=bu, runs=args.runs, steps=args.steps, output_times=51, scheme="bdf1",
                       kt=kt if kt > 0 else None)
            r = run(sc, device=args.device)
            c, _ = classify(r.tau * sc.t_end, r.q, r.status)
            fr = class_frequencies(c, n_classes=len(CLASS_NAMES), exclude=(CLASS_CODES["unsettled"],))
            n = dict(zip(CLASS_NAMES, (int(k) for k in fr.counts)))
            f, lo, hi = fr.fractions[0], fr.low[0], fr.high[0]
            rows.append(dict(bu=bu, kt=kt, counts=n, flip_fraction=float(f), ci95=[float(lo), float(hi)]))
            print(f"| {bu:g} | {kt:g} | {n['flip']} | {n['loop']} | {n['knot']} | {n['unsettled']} | "
                  f"{100 * f:.1f} % ({100 * lo:.1f} - {100 * hi:.1f}) |", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
