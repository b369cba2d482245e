"""The size of the perturbation that seeds buckling as a cause of the bands: a (Bu, noise) map.

    python studies/noise_map.py [--bu 0.6 0.8 1.07 1.4 1.8 2.3 3] [--variance 1e-18 1e-14 1e-10 1e-8]
        [--runs 40] [--steps 4000] [--device cpu] [--json docs/noise_map.json]
    warp-filament plot noisemap docs/noise_map.json --out docs/noise_map.png

For every (Bu, initial noise variance) the engine at its defaults (bdf3, chain solver, N = 30,
a = 0, C = 0, t_final = 0.9 / Bu, ``--steps`` uniform steps as in the Fig. 6 sweep, 51 records)
integrates ``--runs`` runs from the same standard-normal draws (seed 0: run i of every variance is
the same draw scaled by sqrt(variance)), classifies them and records the class counts with 95 %
Wilson intervals of the loop fraction.  ``linear_theory.py`` predicts how the zone edges move with
the variance; docs/results.md compares the two ("The (Bu, noise) map").
"""
from __future__ import annotations

import argparse
import json
import time


from warp_filament import Scene, run
from warp_filament.classify import CLASS_NAMES, classify
from warp_filament.stats import class_frequencies


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bu", type=float, nargs="+", default=[0.6, 0.8, 1.07, 1.4, 1.8, 2.3, 3.0])
    p.add_argument("--variance", type=float, nargs="+", default=[1e-18, 1e-14, 1e-10, 1e-8])
    p.add_argument("--runs", type=int, default=40)
    p.add_argument("--steps", type=int, default=4000)
    p.add_argument("--times", type=int, default=51)
    p.add_argument("--device", default=None)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    rows = []
    for var in args.variance:
        for bu in args.bu:
            sc = Scene(bu=bu, runs=args.runs, seed=0, noise_variance=var, steps=args.steps,
                       output_times=args.times)
            t0 = time.perf_counter()
            r = run(sc, device=args.device)
            c, _ = classify(r.tau, r.q, r.status)
            fr = class_frequencies(c)
            row = {"bu": bu, "noise_variance": var, "runs": args.runs,
                   "counts": {name: int(fr.counts[i]) for i, name in enumerate(CLASS_NAMES)},
                   "loop_ci95": [float(fr.low[1]), float(fr.high[1])],
                   "flip_ci95": [float(fr.low[0]), float(fr.high[0])],
                   "knot_ci95": [float(fr.low[2]), float(fr.high[2])],
                   "wall_s": time.perf_counter() - t0, "device": r.device}
            rows.append(row)
            print(json.dumps(row), flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"steps": args.steps, "times": args.times, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
