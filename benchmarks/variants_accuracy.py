"""Kernel variants against the chain solver on the 27 accuracy scenes of benchmarks/accuracy.py (Bu in
{0.1, 10, 100}, a in {0, 0.5, 1}, C in {0, 1, 100}; one paper-noise run each at default settings):
the largest node-position difference over all records (units of L), Newton maxima and status.
The rule for a variant that changes iterates (the float32 solve, the Newton test): within 1e-9 L
of the chain with the update test on every accuracy scene.  Feeds docs/performance.md ("Kernel
variants", the accuracy column).

    python benchmarks/variants_accuracy.py [--device cpu] [--variants default onchip ...] [--json out.json]

On the CPU device the on-chip kernel runs with its static buffer, one run at a time.  The
reference is the unfused chain with the update test and the Newton predictor through order points
(predictor_extra = 0); every variant takes predictor_extra = 0 too, so that a row shows one change.
"""
from __future__ import annotations

import argparse
import itertools
import json

import numpy as np
import warp as wp

from warp_filament import Scene, options
from warp_filament.api import first_step, noise_seeds, run_params, simulate_kwargs
from warp_filament.diagnostics import nodes
from warp_filament.engine import simulate
from warp_filament.options import RunParams
from warp_filament.scene import initial_states

BUS, AS, CS = (0.1, 10.0, 100.0), (0.0, 0.5, 1.0), (0.0, 1.0, 100.0)
# option keywords per variant; "default" is what a CUDA device runs by default at N = 30
VARIANTS = {"default": dict(variant="onchip", newton_test=None),
            "onchip-f64-solve": dict(variant="onchip", solve32=False, newton_test=None),
            "onchip-update": dict(variant="onchip", newton_test="update"),
            "global": dict(variant="global", newton_test=None),
            "carried": dict(newton_test="carried")}


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--device", default="cpu")
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--json", default=None)
    a = p.parse_args()
    wp.config.quiet = True
    rows = []
    print("| Bu | a | C | " + " | ".join(a.variants) + " |")
    print("|---|---|---|" + "---|" * len(a.variants))
    for bu, asym, c in itertools.product(BUS, AS, CS):
        sc = Scene(bu=bu, a=asym, clamp=c or None, runs=1)
        th, x1 = initial_states(sc)
        kw = simulate_kwargs(sc, first_step=first_step(sc))

        def go(**extra):
            return simulate(th, x1, RunParams(*run_params(sc), seeds=noise_seeds(sc, np.arange(1))),
                            **options.split(**{**kw, **extra}), device=a.device)
        ref = go(predictor_extra=0, newton_test="update", variant="unfused")
        row = dict(bu=bu, a=asym, c=c, newton_ref=int(ref.newton_max[0]), status_ref=int(ref.status[0]), variants={})
        for name in a.variants:
            r = go(**{"predictor_extra": 0, **VARIANTS[name]})
            d = float(np.abs(nodes(r.q[0]) - nodes(ref.q[0])).max())
            row["variants"][name] = dict(max_node_diff=d, newton_max=int(r.newton_max[0]), status=int(r.status[0]),
                                         variant=r.info["variant"])
        rows.append(row)
        print(f"| {bu:g} | {asym:g} | {c:g} | " + " | ".join(
            f"{v['max_node_diff']:.1e} ({v['newton_max']})" for v in row["variants"].values()) + " |", flush=True)
    worst = {name: max(r["variants"][name]["max_node_diff"] for r in rows) for name in a.variants}
    print("worst:", json.dumps(worst))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(dict(device=a.device, note="max node difference over all records against the chain "
                           "(units of L); Newton max in brackets", rows=rows, worst=worst), f, indent=1)


if __name__ == "__main__":
    main()
