"""The paper's Fig. 6 left batch (``sweeps/paper_fig6_left.toml``: 40 Bu x 500 runs, one batch) run
three ways on one device, side by side in one process: the global fused chain kernel
(storage "global"), the engine's automatic choice (on CUDA: the on-chip kernel, factors in fp32;
the first factorisation was reused until session 3, no longer) and precision "mixed" (float64 to rescaled time 0.02, float32 after).
Reports, against the global kernel, the runs whose class changed (95 % Wilson interval), class and
unsettled counts per variant, the Newton-iteration maxima (histogram), the largest final node
difference and the wall time of each (the first call of each variant includes its kernel load).

    python3 bench/onchip_fig6.py --device cuda [--sweep sweeps/paper_fig6_left.toml] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from warp_filament.api import noise_seeds
from warp_filament.benchmark import SOLVER_KW
from warp_filament.classify import CLASS_NAMES, classify
from warp_filament.diagnostics import nodes
from warp_filament.engine import simulate
from warp_filament.scene import noise
from warp_filament.stats import changed_fraction
from warp_filament.sweep import _batch_pairs, _sweep_plan, load_sweep

KW = SOLVER_KW         # the bench's simulate() keywords per solver name; "-rt": the rate test on top
VARIANTS = {"global": KW["chain-fused"], "auto": dict(storage=None), "mixed": dict(precision="mixed"),
            "onchip": KW["chain-onchip"], "onchip-nr": KW["chain-onchip-nr"], "leangt": KW["chain-onchip-leangt"],
            "s32": KW["chain-onchip-s32"], "leangt-s32": KW["chain-onchip-leangt-s32"]}
VARIANTS.update({f"{name}-rt": {**VARIANTS[name], "newton_test": "rate"} for name in ("global", "leangt-s32")})
VARIANTS["slimgt-s32-rt"] = {**KW["chain-onchip-slimgt-s32"], "newton_test": "rate"}
VARIANTS.update({f"{name}-ct": {**v, "newton_test": "carried"} for name, v in (       # "-ct": the carried test
    ("global", KW["chain-fused"]), ("slimgt-s32", KW["chain-onchip-slimgt-s32"]),
    ("midgt-s32", KW["chain-onchip-midgt-s32"]))})
# "-px": the Newton predictor through order + x history points (simulate's predictor_extra)
# (global kernels only: the on-chip one takes the scheme's predictor)
VARIANTS.update({f"{name}-p{x}": {**VARIANTS[name], "predictor_extra": x} for name in ("global", "global-ct")
                 for x in (0, 1, 2, 3)})


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--sweep", default="sweeps/paper_fig6_left.toml")
    p.add_argument("--runs", type=int, default=None, help="runs per point (default: the sweep's)")
    p.add_argument("--device", default=None)
    p.add_argument("--variants", nargs="+", default=["global", "auto", "mixed"],
                   help=f"of {list(VARIANTS)} (onchip: forced on-chip with reuse_first, as auto picked before session 3; "
                        "-nr: no reuse, as auto picks on CUDA now)")
    p.add_argument("--json", default=None)
    a = p.parse_args()
    sw = load_sweep(a.sweep)
    if a.runs:
        from dataclasses import replace
        sw = replace(sw, runs_per_point=a.runs, batch_runs=a.runs * 10**6)
    pi, ri = _batch_pairs(sw, 0)
    _, params, kwargs = _sweep_plan(sw)
    runs, inv = np.unique(ri, return_inverse=True)
    theta0 = np.cumsum(noise(sw.scene, runs), axis=1)[inv]
    seeds = noise_seeds(sw.scene, runs)[inv]
    out = {"sweep": a.sweep, "runs": int(len(pi)), "variants": {}}
    res = {}
    for name in a.variants:
        kw = {**kwargs, **VARIANTS[name]}
        t0 = time.perf_counter()
        r = simulate(theta0, np.zeros((len(pi), 2)), *params[pi].T, **kw, noise_seeds=seeds, device=a.device)
        wall = time.perf_counter() - t0
        c, feat = classify(r.t, r.q, r.status)
        res[name] = (r, c)
        nm = np.bincount(r.newton_max.astype(int), minlength=1)
        out["variants"][name] = {"wall_s": wall, "kernel_wall_s": r.wall_s, "device": r.device, "info": r.info,
                                 "classes": {n: int(np.sum(c == i)) for i, n in enumerate(CLASS_NAMES)},
                                 "status_nonzero": int(np.sum(r.status != 0)),
                                 "newton_max_hist": nm.tolist(), "newton_max_mean": float(r.newton_max.mean())}
        print(f"{name}: {wall:.1f} s (kernels {r.wall_s:.1f} s), storage {r.info['storage']}, "
              f"{out['variants'][name]['classes']}, status!=0 {out['variants'][name]['status_nonzero']}, "
              f"newton_max hist {nm.tolist()}", flush=True)
    if "global" in res:
        r0, c0 = res["global"]
        for name, (r, c) in res.items():
            if name == "global":
                continue
            ch = changed_fraction(c0, c)
            ok = (r0.status == 0) & (r.status == 0)
            d = np.abs(nodes(r.q[ok, -1]) - nodes(r0.q[ok, -1])).max(axis=(1, 2))
            out["variants"][name].update(changed=ch.changed, changed_fraction=ch.fraction,
                                         changed_ci95=[ch.low, ch.high], max_final_node_diff=float(d.max()),
                                         median_final_node_diff=float(np.median(d)),
                                         newton_max_equal=int(np.sum(r.newton_max == r0.newton_max)),
                                         changed_per_point=np.bincount(pi[c != c0], minlength=int(pi.max()) + 1).tolist(),
                                         flagged_per_point=np.bincount(pi[r.status != 0], minlength=int(pi.max()) + 1).tolist(),
                                         flagged_per_point_global=np.bincount(pi[r0.status != 0], minlength=int(pi.max()) + 1).tolist())
            print(f"{name} vs global: changed {ch.changed} = {100 * ch.fraction:.2f} % "
                  f"({100 * ch.low:.2f} - {100 * ch.high:.2f}), final node diff max {d.max():.2e} median "
                  f"{np.median(d):.2e}, newton_max equal in {out['variants'][name]['newton_max_equal']} runs", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1, default=str)


if __name__ == "__main__":
    main()
