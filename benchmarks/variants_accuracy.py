"""Kernel variants against the chain solver on the 27 accuracy scenes of benchmarks/accuracy.py (Bu in
{0.1, 10, 100}, a in {0, 0.5, 1}, C in {0, 1, 100}; one paper-noise run each at default settings):
the largest node-position difference over all records (units of L), Newton maxima and status.
The rule for a variant that changes iterates (the float32 solve, the Newton test): within 1e-9 L
of the chain with the update test on every accuracy scene.  Feeds docs/performance.md ("Kernel
variants", the accuracy column).

    python benchmarks/variants_accuracy.py [--device cpu] [--variants default onchip ...] [--json out.json]
    python benchmarks/variants_accuracy.py --dimension 3 [--twist-ratio 0.7] [--device cpu] [--json out.json]

With ``--dimension 3``: 24 3D scenes (Bu in {10, 100, 1000} x a in {0, 0.5} x C in {0, 1} x twist
free / held, N = 30, one run of the paper's noise in and out of the plane, the 3D scene defaults)
against the float64 chain with the update test; variants: the default (carried test), ``solve32``
(float32 elimination) with either test.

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
BUS3, AS3, CS3, TWIST3 = (10.0, 100.0, 1000.0), (0.0, 0.5), (0.0, 1.0), ("free", "held")
VARIANTS3 = {"default": dict(newton_test=None, solve32=False), "solve32": dict(newton_test=None, solve32=True),
             "solve32-update": dict(newton_test="update", solve32=True)}


def three_d(device: str, names, twist_ratio: float = 1.0) -> list:
    """The 3D rows: per scene the largest node difference over all records against the update test."""
    from warp_filament.api import _params3d
    from warp_filament.engine3d import simulate3d
    from warp_filament.scene import initial_states3d

    rows = []
    print("| Bu | a | C | twist | " + " | ".join(names) + " |")
    print("|---|---|---|---|" + "---|" * len(names))
    for bu, asym, c, tb in itertools.product(BUS3, AS3, CS3, TWIST3):
        sc = Scene(bu=bu, a=asym, clamp=c or None, runs=1, dimension=3, twist_bc=tb, twist_ratio=twist_ratio)
        p0, x1 = initial_states3d(sc)

        def go(**extra):
            return simulate3d(p0, x1, RunParams(*run_params(sc)), **options.split(**{**_params3d(sc), **extra}),
                              device=device)
        ref = go(newton_test="update", solve32=False)
        row = dict(bu=bu, a=asym, c=c, twist_bc=tb, newton_ref=int(ref.newton_max[0]), status_ref=int(ref.status[0]),
                   variants={})
        for name in names:
            r = go(**VARIANTS3[name])
            row["variants"][name] = dict(max_node_diff=float(np.abs(r.nodes[0] - ref.nodes[0]).max()),
                                         newton_max=int(r.newton_max[0]), status=int(r.status[0]),
                                         wall_s=r.wall_s, ref_wall_s=ref.wall_s)
        rows.append(row)
        print(f"| {bu:g} | {asym:g} | {c:g} | {tb} | " + " | ".join(
            f"{v['max_node_diff']:.1e} ({v['newton_max']})" for v in row["variants"].values()) + " |", flush=True)
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--device", default="cpu")
    p.add_argument("--variants", nargs="+", default=None, choices=list(VARIANTS) + list(VARIANTS3))
    p.add_argument("--dimension", type=int, default=2, choices=(2, 3))
    p.add_argument("--twist-ratio", type=float, default=1.0, help="3D: filament.twist_ratio of every scene")
    p.add_argument("--json", default=None)
    a = p.parse_args()
    wp.config.quiet = True
    if a.variants is None:
        a.variants = list(VARIANTS if a.dimension == 2 else VARIANTS3)
    if a.dimension == 3:
        return _report(a, three_d(a.device, a.variants, a.twist_ratio))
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
    return _report(a, rows)


def _report(a, rows):
    """The worst difference per variant printed, and the JSON written."""
    worst = {name: max(r["variants"][name]["max_node_diff"] for r in rows) for name in a.variants}
    print("worst:", json.dumps(worst))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(dict(device=a.device, dimension=a.dimension, twist_ratio=a.twist_ratio, note="max node difference over all records against the chain "
                           "(units of L); Newton max in brackets", rows=rows, worst=worst), f, indent=1)


if __name__ == "__main__":
    main()
