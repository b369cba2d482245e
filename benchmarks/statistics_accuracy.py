"""Statistics accuracy: how class frequencies move with resolution and precision.

    python benchmarks/statistics_accuracy.py [--bu 1.07 250 3000] [--runs 500] [--steps 2000 4000 8000 16000]
        [--fp32-steps 4000] [--device cpu] [--json out/statistics_accuracy.json]

For each Bu (default: inside our flip/loop zone, the loop->knot rise, and the loop/knot plateau,
located by the 40 x 500 GPU sweep of docs/results.md), the same ``--runs`` initial states (the
paper's noise, seed 0) are integrated at every step count in fp64 (chain solver) and at the
``--fp32-steps`` in fp32 (dense solver: the chain flags fp32 paper-noise starts as singular, see
docs/performance.md).  Each run is classified (flip/loop/knot/unsettled); the table gives the
class counts with 95 % Wilson intervals and the fraction of runs whose class differs from the
finest fp64 setting (unsettled runs included: a run that settles at one resolution and not at
another counts as changed).
Feeds docs/results.md ("Statistics accuracy").
"""
from __future__ import annotations

import argparse
import json
import time


from warp_filament import Scene, run
from warp_filament.classify import CLASS_NAMES, classify
from warp_filament.stats import changed_fraction, class_frequencies


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bu", type=float, nargs="+", default=[1.07, 250.0, 3000.0])
    p.add_argument("--runs", type=int, default=500)
    p.add_argument("--steps", type=int, nargs="+", default=[2000, 4000, 8000, 16000])
    p.add_argument("--fp32-steps", type=int, nargs="*", default=[4000])
    p.add_argument("--device", default=None)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    rows = []
    for bu in args.bu:
        settings = [("float64", "chain", s) for s in sorted(args.steps)]
        settings += [("float32", "dense", s) for s in args.fp32_steps]
        classes = {}
        for prec, solver, steps in settings:
            sc = Scene(bu=bu, runs=args.runs, steps=steps, output_times=51, precision=prec, solver=solver)
            t0 = time.perf_counter()
            r = run(sc, device=args.device)
            wall = time.perf_counter() - t0
            c, _ = classify(r.tau * sc.t_end, r.q, r.status)
            classes[(prec, steps)] = c
            fr = class_frequencies(c, n_classes=len(CLASS_NAMES))
            row = dict(bu=bu, precision=prec, solver=solver, steps=steps, total_steps=r.info["steps_total"],
                       runs=args.runs, wall_s=wall, device=r.device,
                       counts={n: int(k) for n, k in zip(CLASS_NAMES, fr.counts)},
                       ci95={n: [float(lo), float(hi)] for n, lo, hi in zip(CLASS_NAMES, fr.low, fr.high)})
            rows.append(row)
        ref = classes[("float64", max(args.steps))]
        for row in rows:
            if row["bu"] != bu:
                continue
            ch = changed_fraction(classes[(row["precision"], row["steps"])], ref)
            row["changed_vs_finest"] = dict(changed=ch.changed, n=ch.n, fraction=ch.fraction, ci95=[ch.low, ch.high])
            print(json.dumps(row), flush=True)
    print("\n| Bu | precision | uniform steps (total) | flip | loop | knot | unsettled | changed vs finest fp64 (95 % CI) | s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        c, ch = r["counts"], r["changed_vs_finest"]
        print(f"| {r['bu']:g} | {r['precision']} | {r['steps']} ({r['total_steps']}) | {c['flip']} | {c['loop']} | {c['knot']} | "
              f"{c['unsettled']} | {ch['changed']}/{ch['n']} ({100 * ch['ci95'][0]:.1f}-{100 * ch['ci95'][1]:.1f} %) | "
              f"{r['wall_s']:.0f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
