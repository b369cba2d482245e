"""Filament-steps per second of the engine on one device, full physics (assembly + Newton solve +
recording), for a list of batch sizes.

    python bench/throughput.py --device cuda --runs 10000 100000 --steps 200 [--precision float64]

Each batch starts from a buckled Bu = 10 state (one run integrated to t = 0.009 from the paper's
noise, then perturbed by 1e-6 per run) and takes uniform steps over the next 0.02 tau, so that every
step is a typical post-onset step; the first launch of each module (compilation) is excluded.
Prints one line per batch size: runs, steps, wall time, filament-steps/s, Newton iterations.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np
import warp as wp

from warp_filament.engine import simulate


def state(runs, n, seed=0):
    q = np.random.default_rng(seed).normal(0.0, 1e-7, (runs, n))
    return np.cumsum(q, axis=1), np.zeros((runs, 2))


def buckled(runs, n, dev, precision):
    th, x1 = state(1, n)
    r = simulate(th, x1, 10.0, 0.0, 0.0, 0.5, 0.009, steps=200, growth_m=16, n_times=2, device=dev)
    theta = np.cumsum(r.q[0, -1, 2:])
    pert = np.random.default_rng(1).normal(0.0, 1e-6, (runs, n))
    return theta[None, :] + pert, np.repeat(r.q[0, -1, None, :2], runs, axis=0)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--device", default=None)
    p.add_argument("--runs", type=int, nargs="+", default=[1000])
    p.add_argument("--n", type=int, default=30)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--precision", default="float64")
    p.add_argument("--json", default=None)
    args = p.parse_args()
    wp.config.quiet = True
    wp.init()
    dev = args.device or ("cuda" if wp.is_cuda_available() else "cpu")
    name = wp.get_device(dev).name
    th, x1 = state(8, args.n)
    simulate(th, x1, 10.0, 0.0, 0.0, 0.5, 0.09, steps=20, growth_m=2, first_step=1e-3, n_times=2,
             device=dev, precision=args.precision)               # compile / load the module
    rows = []
    for runs in args.runs:
        th, x1 = buckled(runs, args.n, dev, args.precision)
        # first_step large: the grid is (almost) uniform, all steps post-onset
        t0 = time.perf_counter()
        r = simulate(th, x1, 10.0, 0.0, 0.0, 0.5, 0.02, steps=args.steps, growth_m=2,
                     first_step=0.5 / args.steps, n_times=11, device=dev, precision=args.precision)
        wall = time.perf_counter() - t0
        steps = r.info["steps_total"]
        row = dict(device=name, runs=runs, n=args.n, precision=args.precision, steps=steps, wall_s=wall,
                   kernel_s=r.wall_s, filament_steps_per_s=runs * steps / r.wall_s,
                   newton_max=int(r.newton_max.max()), failed=int(np.count_nonzero(r.status)))
        rows.append(row)
        print(json.dumps(row), flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
