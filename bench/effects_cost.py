"""Cost of compiled-in effects: time per filament-step with an effect compiled out, compiled in
but inactive, and active, side by side in one run.

    python bench/effects_cost.py [--device cpu] [--runs 64] [--steps 200]

Effects measured: the clamp torque (compiled in only when a scene has a [clamp] table).
"""
from __future__ import annotations

import argparse
import json

import numpy as np
import warp as wp

from warp_filament.engine import simulate


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--device", default="cpu")
    p.add_argument("--runs", type=int, default=64)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeat", type=int, default=3)
    a = p.parse_args()
    wp.config.quiet = True
    q = np.random.default_rng(0).normal(0.0, 1e-7, (a.runs, 30))
    th, x1 = np.cumsum(q, axis=1), np.zeros((a.runs, 2))
    configs = {"clamp compiled out": (0.0, False), "clamp compiled in, C = 0": (0.0, True),
               "clamp C = 1": (1.0, True)}
    for c, on in configs.values():                               # compile first
        simulate(th[:2], x1[:2], 10.0, 0.0, c, 0.5, 0.09, steps=20, growth_m=2, n_times=2, device=a.device,
                 clamp_on=on)
    best = {k: np.inf for k in configs}
    for _ in range(a.repeat):                                    # interleaved, best of repeats
        for name, (c, on) in configs.items():
            r = simulate(th, x1, 10.0, 0.0, c, 0.5, 0.09, steps=a.steps, growth_m=16, n_times=2,
                         device=a.device, clamp_on=on)
            best[name] = min(best[name], r.wall_s / (a.runs * r.info["steps_total"]))
    base = best["clamp compiled out"]
    for name, t in best.items():
        print(json.dumps({"config": name, "us_per_filament_step": t * 1e6, "ratio": t / base,
                          "device": wp.get_device(a.device).name}))


if __name__ == "__main__":
    main()
