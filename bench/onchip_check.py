"""On-chip chain kernel against the global fused chain on one device, on a bench batch (a buckled
Bu = 10 state perturbed per run, as ``warp-filament bench``): max difference of node positions over
all records (units of L), of the recorded end forces (relative to the largest), Newton maxima,
storage and block that ran.

    python3 bench/onchip_check.py --device cuda --runs 10000 --n 30 --json out.json
"""
from __future__ import annotations

import argparse
import json

import numpy as np
import warp as wp

from warp_filament.benchmark import SOLVER_KW, SOLVERS, buckled
from warp_filament.engine import simulate


def nodes(q):
    """(runs, times, N+1, 2) node positions from records (x_1, y_1, theta_1, alpha_2..alpha_N)."""
    n = q.shape[-1] - 2
    th = np.cumsum(q[..., 2:], axis=-1)
    x = q[..., :1] + np.concatenate([np.zeros(q.shape[:-1] + (1,)), np.cumsum(np.cos(th), -1) / n], -1)
    y = q[..., 1:2] + np.concatenate([np.zeros(q.shape[:-1] + (1,)), np.cumsum(np.sin(th), -1) / n], -1)
    return np.stack([x, y], -1)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--device", default=None)
    p.add_argument("--runs", type=int, default=10000)
    p.add_argument("--n", type=int, nargs="+", default=[30])
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--precision", default="float64")
    p.add_argument("--solvers", nargs="+", default=["chain-onchip", "chain-onchip-f64", "chain-onchip-nr"])
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    dev = a.device or ("cuda" if wp.is_cuda_available() else "cpu")
    rows = []
    for n in a.n:
        th0, x10 = buckled(1, n, dev, a.precision, "chain")
        th = th0 + np.random.default_rng(1).normal(0.0, 1e-6, (a.runs, n))
        x1 = np.repeat(x10, a.runs, axis=0)
        kw = dict(steps=a.steps, growth_m=2, first_step=0.5 / a.steps, n_times=max(2, a.steps // 100 + 1), device=dev,
                  precision=a.precision)

        def run(name):
            """The batch on solver ``name`` of the bench (its simulate solver, fused and keywords)."""
            kind, fused = SOLVERS[name]
            return simulate(th, x1, 10.0, 0.0, 0.0, 0.5, 0.02, solver=kind, fused=fused, **kw, **SOLVER_KW[name])

        ref = run("chain-fused")
        pref = nodes(ref.q)
        for s in a.solvers:
            r = run(s)
            d = np.abs(nodes(r.q) - pref)
            fd = np.abs(r.forces - ref.forces) / np.nanmax(np.abs(ref.forces))
            row = dict(device=wp.get_device(dev).name, n=n, runs=a.runs, steps=a.steps, precision=a.precision,
                       solver=s, storage=r.info["storage"], block_dim=r.info["block_dim"],
                       max_node_diff=float(np.nanmax(d)), bitwise=bool(np.array_equal(r.q, ref.q)),
                       max_force_diff=float(np.nanmax(fd)),
                       newton_max=int(r.newton_max.max()), newton_max_ref=int(ref.newton_max.max()),
                       failed=int(np.count_nonzero(r.status)), failed_ref=int(np.count_nonzero(ref.status)))
            rows.append(row)
            print(json.dumps(row), flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
