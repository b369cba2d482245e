"""Mixed precision for statistics: float64 through the singular start, float32 after (issue #12).

    python bench/mixed_precision.py [--bu 1.07 250 3000] [--runs 500] [--steps 4000] [--switch 0.02]
        [--device cpu] [--json docs/mixed_precision.json]

For each Bu the same ``--runs`` initial states (the paper's noise, seed 0, a = 0, C = 0, N = 30, bdf3,
``--steps`` uniform steps + the geometric start, 51 records) are integrated in float64 and with
``precision = "mixed"`` (float64 up to rescaled time ``--switch``, then the state converted and the
run continued in float32: plain float32 flags paper-noise starts as singular).  Each run is
classified; the table gives the class counts, the runs whose class differs from float64 with the
95 % Wilson interval of that fraction, the largest final node difference, and the wall time of each.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from warp_filament import Scene, run
from warp_filament.classify import CLASS_NAMES, classify
from warp_filament.diagnostics import nodes
from warp_filament.stats import changed_fraction


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bu", type=float, nargs="+", default=[1.07, 250.0, 3000.0])
    p.add_argument("--runs", type=int, default=500)
    p.add_argument("--steps", type=int, default=4000)
    p.add_argument("--switch", type=float, default=0.02)
    p.add_argument("--rtol32", type=float, default=None, help="Newton tolerance after the switch (default 1e-5)")
    p.add_argument("--device", default=None)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    rows = []
    print("| Bu | float64 (flip/loop/knot/unsettled) | mixed | changed (95 % CI) | max final node diff (L) | wall float64 / mixed (s) |")
    print("|---|---|---|---|---|---|")
    for bu in args.bu:
        sc = Scene(bu=bu, runs=args.runs, seed=0, steps=args.steps, output_times=51)
        out = {}
        for prec in ("float64", "mixed"):
            t0 = time.perf_counter()
            r = run(Scene(**{**sc.to_dict(), "precision": prec}), device=args.device) if prec == "float64" else \
                _mixed(sc, args.switch, args.device, args.rtol32)
            wall = time.perf_counter() - t0
            out[prec] = (r, classify(r.tau, r.q, r.status)[0], wall)
        (r64, c64, w64), (rm, cm, wm) = out["float64"], out["mixed"]
        ch = changed_fraction(c64, cm)
        ok = (r64.status == 0) & (rm.status == 0)
        dmax = float(np.abs(nodes(rm.q[ok, -1]) - nodes(r64.q[ok, -1])).max()) if ok.any() else float("nan")
        row = {"bu": bu, "runs": args.runs, "switch_tau": rm.info["mixed_switch_tau"], "device": r64.device,
               "float64": {n: int(np.sum(c64 == i)) for i, n in enumerate(CLASS_NAMES)},
               "mixed": {n: int(np.sum(cm == i)) for i, n in enumerate(CLASS_NAMES)},
               "changed": ch.changed, "changed_fraction": ch.fraction, "changed_ci95": [ch.low, ch.high],
               "max_final_node_diff": dmax, "wall_float64_s": w64, "wall_mixed_s": wm}
        rows.append(row)
        fmt = lambda c: " / ".join(str(c[n]) for n in CLASS_NAMES)  # noqa: E731
        print(f"| {bu:g} | {fmt(row['float64'])} | {fmt(row['mixed'])} | {ch.changed} = {100 * ch.fraction:.1f} % "
              f"({100 * ch.low:.1f} - {100 * ch.high:.1f}) | {dmax:.1e} | {w64:.1f} / {wm:.1f} |", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


def _mixed(sc, switch, device, rtol32=None):
    from warp_filament.api import first_step, noise_seeds, run_params, simulate_kwargs
    from warp_filament.engine import simulate
    from warp_filament.scene import initial_states

    th, x1 = initial_states(sc)
    kw = simulate_kwargs(Scene(**{**sc.to_dict(), "precision": "mixed"}), first_step=first_step(sc), steps=sc.n_steps)
    return simulate(th, x1, *run_params(sc), **kw, noise_seeds=noise_seeds(sc, np.arange(sc.runs)),
                    device=device, mixed_switch=switch, mixed_newton_rtol=rtol32)


if __name__ == "__main__":
    main()
