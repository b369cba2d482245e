"""Throughput benchmark (``warp-filament bench``): filament-steps per second on one device, full
physics (assembly + Newton solve + a record every 100 steps), over solvers, segment counts N and
batch sizes.

    warp-filament bench --device cuda --runs 100000 --steps 200 [--solver chain dense] [--n 30] \
        [--precision float64] [--json out.json]

Each batch starts from a buckled Bu = 10 state (one run integrated to t = 0.009 from the paper's
noise, then perturbed by 1e-6 per run) and takes uniform steps over the next 0.02 tau, so that every
step is a typical post-onset step; the first launch of each module (compilation) is excluded.
Prints one JSON line per (solver, N, batch): wall time, filament-steps/s from kernel time, Newton
iterations, the kernel variant that ran.  Batches whose scratch would exceed --max-gib are skipped
(the dense solver holds (N+2)^2 numbers per run).  With several N it also prints the fitted
exponent of cost per filament-step vs N.

Solver names: ``chain`` (the default: the engine's choice, ``warp_filament.variants``: on CUDA the
on-chip kernel where it wins, else the fused chain in global memory; separate passes on the CPU),
``chain-global`` (the fused chain in global memory, forced), ``chain-unfused`` (separate passes,
forced), ``dense`` (LU with partial pivoting, the reference).
"""
from __future__ import annotations

import argparse
import itertools
import json
import time

import numpy as np
import warp as wp

from .engine import simulate
from .options import Kernel, Numerics, RunParams, SaveAt
from .validate import NEWTON_TESTS

# solver name -> (Numerics.solver, Kernel.variant)
SOLVERS = {"chain": ("chain", "auto"), "chain-global": ("chain", "global"), "chain-unfused": ("chain", "unfused"),
           "dense": ("dense", "auto")}


def state(runs, n, seed=0):
    q = np.random.default_rng(seed).normal(0.0, 1e-7, (runs, n))
    return np.cumsum(q, axis=1), np.zeros((runs, 2))


def buckled(runs, n, dev, precision, solver):
    th, x1 = state(1, n)
    r = simulate(th, x1, RunParams(10.0, t_final=0.009), numerics=Numerics(steps=200, growth_m=16,
                 solver=SOLVERS[solver][0]), save=SaveAt(times=2), device=dev)
    theta = np.cumsum(r.q[0, -1, 2:])
    pert = np.random.default_rng(1).normal(0.0, 1e-6, (runs, n))
    return theta[None, :] + pert, np.repeat(r.q[0, -1, None, :2], runs, axis=0)


def scratch_gib(runs, n, solver, precision):
    per = (16 * max(n, 4) if solver != "dense" else (n + 2) ** 2) + 30 * (n + 2)
    return runs * per * (4 if precision == "float32" else 8) / 2**30


def main(argv=None):
    from .cli import _Parser          # one-line argument errors, exit 2

    p = _Parser(prog="warp-filament bench", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default=None)
    p.add_argument("--runs", type=int, nargs="+", default=[1000])
    p.add_argument("--n", type=int, nargs="+", default=[30])
    p.add_argument("--solver", nargs="+", default=["chain"], choices=list(SOLVERS))
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--precision", default="float64")
    p.add_argument("--block-dim", type=int, nargs="+", default=[0],
                   help="CUDA threads per block (0: the solver's default, 256 for global-memory kernels)")
    p.add_argument("--newton-test", nargs="+", default=[None], choices=list(NEWTON_TESTS),
                   help="Newton acceptance test(s), each a row (default: the engine's)")
    p.add_argument("--predictor-extra", type=int, nargs="+", default=[None],
                   help="Newton predictor points beyond the scheme order, each a row (simulate's predictor_extra; "
                        "default: the engine's)")
    p.add_argument("--max-gib", type=float, default=24.0)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    if args.json:                     # checked before the measurements, not after
        from .validate import output_file
        output_file(args.json, overwrite=True, what="--json")
    wp.config.quiet = True
    wp.init()
    dev = args.device or ("cuda" if wp.is_cuda_available() else "cpu")
    name = wp.get_device(dev).name
    rows = []
    for solver in args.solver:
        kind, variant = SOLVERS[solver]
        for n in args.n:
            th, x1 = state(8, n)
            for bd in args.block_dim:          # compile / load the modules
                simulate(th, x1, RunParams(10.0, t_final=0.09), numerics=Numerics(steps=20, growth_m=2, first_step=1e-3,
                         precision=args.precision, solver=kind), save=SaveAt(times=2),
                         kernel=Kernel(variant=variant, block_dim=bd or None), device=dev)
            start = None
            for runs, bd, test, pex in itertools.product(args.runs, args.block_dim, args.newton_test,
                                                         args.predictor_extra):
                if scratch_gib(runs, n, solver, args.precision) > args.max_gib:
                    print(json.dumps(dict(solver=solver, n=n, runs=runs, skipped="scratch > --max-gib")))
                    continue
                if start is None:
                    start = buckled(1, n, dev, args.precision, solver)
                th = start[0] + np.random.default_rng(1).normal(0.0, 1e-6, (runs, n))
                x1 = np.repeat(start[1], runs, axis=0)
                # first_step large: the grid is (almost) uniform, all steps post-onset
                t0 = time.perf_counter()
                r = simulate(th, x1, RunParams(10.0, t_final=0.02),
                             numerics=Numerics(steps=args.steps, growth_m=2, first_step=0.5 / args.steps,
                                               precision=args.precision, solver=kind, newton_test=test,
                                               predictor_extra=pex),
                             save=SaveAt(times=max(2, args.steps // 100 + 1)),
                             kernel=Kernel(variant=variant, block_dim=bd or None), device=dev)
                wall = time.perf_counter() - t0
                steps = r.info["steps_total"]
                row = dict(device=name, solver=solver, variant=r.info["variant"], storage=r.info["storage"],
                           solve_precision=r.info.get("solve_precision_after", r.info["solve_precision"]),
                           block_dim=r.info["block_dim"], runs=runs, n=n,
                           precision=args.precision, steps=steps, newton_test=r.info["newton_test"],
                           predictor_extra=r.info["predictor_extra"],
                           wall_s=wall, kernel_s=r.wall_s, filament_steps_per_s=runs * steps / r.wall_s,
                           newton_max=int(r.newton_max.max()), failed=int(np.count_nonzero(r.status)))
                rows.append(row)
                print(json.dumps(row), flush=True)
    for solver in args.solver:
        big = max(args.runs)
        pts = [(r["n"], 1.0 / r["filament_steps_per_s"]) for r in rows
               if r["solver"] == solver and r["runs"] == big and r["newton_test"] == rows[0]["newton_test"]
               and r["predictor_extra"] == rows[0]["predictor_extra"]]
        if len(pts) >= 2:
            slope = np.polyfit(np.log([p[0] for p in pts]), np.log([p[1] for p in pts]), 1)[0]
            print(json.dumps(dict(solver=solver, runs=big, cost_vs_n_exponent=float(slope))))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    main()
