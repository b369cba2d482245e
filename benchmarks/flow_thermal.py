"""Free ends, background flow and thermal noise, measured.

    python benchmarks/flow_thermal.py [--runs 512]

1. A straight rod (N = 30, 0.3 rad) in shear and in planar extension (rate 1), free ends, t = 1:
   angle error against theta' = n.G t at 200/400/800 steps (start ratio scaled with the step) and
   the observed order.
2. Free filaments with Brownian forces (kT = 1e-3, implicit Euler, from straight, t = 0.01) at
   dt = 2e-6 and 1e-6: <(c_k . alpha)^2> / (kT h) for normalised sine vectors c_k, k = 1..20
   (equipartition: 1), with the standard error sqrt(2 / runs).
No docs table: tests/test_flow_thermal.py asserts these checks (docs/scenes.md, [flow] and [thermal],
describes the effects).
"""
from __future__ import annotations

import argparse

import numpy as np

from warp_filament import Scene, run
from warp_filament import options
from warp_filament.engine import simulate
from warp_filament.options import RunParams

N, TH0 = 30, 0.3
FLOWS = {"shear": (((0.0, 1.0), (0.0, 0.0)), lambda t: np.arctan2(1.0, 1.0 / np.tan(TH0) + t)),
         "extension": (((1.0, 0.0), (0.0, -1.0)), lambda t: np.arctan(np.tan(TH0) * np.exp(-2 * t)))}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=512)
    p.add_argument("--device", default="cpu")
    args = p.parse_args()
    for name, (flow, angle) in FLOWS.items():
        errs = []
        for steps, m in ((200, 8), (400, 16), (800, 32)):
            r = simulate(np.full((1, N), TH0), np.zeros((1, 2)), RunParams(0.0, 0.0, 0.0, 0.5, 1.0),
                         **options.split(ends="free", flow=flow, steps=steps, first_step=1e-6, growth_m=m, times=11),
                         device=args.device)
            th = np.cumsum(r.q[0, :, 2:], axis=-1)
            errs.append(np.abs(th[:, 0] - angle(r.t[0])).max())
        orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
        print(f"{name}: angle errors {np.array2string(np.array(errs), precision=2)}, orders {np.round(orders, 2)}")
    kt, h = 1e-3, 1.0 / N
    s = np.arange(1, N) / N
    ks = (1, 2, 3, 5, 10, 20)
    for steps in (5000, 10000):
        r = run(Scene(bu=0.0, ends="free", t_final=0.01, kt=kt, scheme="bdf1", noise_variance=0.0, runs=args.runs,
                      steps=steps, output_times=11), device=args.device)
        al = r.q[:, -1, 3:]
        ratios = []
        for k in ks:
            c = np.sin(k * np.pi * s)
            c /= np.linalg.norm(c)
            ratios.append(np.mean((al @ c) ** 2) / (kt * h))
        print(f"thermal dt = {0.01 / steps:g}: var / (kT h) for k = {ks}: {np.round(ratios, 3)} "
              f"(se {np.sqrt(2 / args.runs):.3f}; {np.count_nonzero(r.status)} runs flagged)")


if __name__ == "__main__":
    main()
