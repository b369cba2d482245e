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

``--dimension 2 3`` adds 3D rows (``engine3d.simulate3d``, chain or dense) from the same buckled
state, lifted to quaternions with out-of-plane noise 1e-6 per joint, on the same grid: 3D beside 2D
in one process.  ``--solve32 auto on off`` (each a row): the chain's Newton linear algebra in float32
under the float64 residual (``Kernel.solve32``; auto: the engine's choice).  ``--check-cpu K`` runs
the first K runs of each CUDA batch again on the CPU device and adds the largest difference of the
recorded states (2D: q, 3D: nodes, in L and rad) as ``max_diff_vs_cpu``; where the CPU device cannot
compile (a GPU node with Warp's CPU compiler left out), the row keeps what the check needs and
``warp-filament bench --finish-check JSON`` completes it on any CPU machine.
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


SOLVE32 = {"auto": None, "on": True, "off": False}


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


SOLVERS3 = ("chain", "dense")            # the bench names a 3D row takes (3D has one chain kernel)


def _lift(dim, start, runs):
    """The bench batch from the buckled state ``start`` (theta (1, n), x1 (1, 2)): 2D (theta0, x1)
    perturbed by 1e-6 per run, or 3D (p0, x1) with out-of-plane noise 1e-6 per joint as well."""
    th0, x10 = start
    rng = np.random.default_rng(1)
    th = th0 + rng.normal(0.0, 1e-6, (runs, th0.shape[1]))
    if dim == 2:
        return th, np.repeat(x10, runs, axis=0)
    from .engine3d import start_quaternions
    al = np.diff(th, axis=1, prepend=0.0)
    x1 = np.zeros((runs, 3))
    x1[:, :2] = x10
    return start_quaternions(al, rng.normal(0.0, 1e-6, al.shape)), x1


def _start(dim, n, runs):
    """A small straight start for the compile call."""
    th, x1 = state(runs, n)
    return _lift(dim, (th[:1], x1[:1]), runs)


def _run(dim, solver, n, x0, x1, *, steps, precision, test, pex, bd, s32, dev, warm=False):
    """One timed batch: uniform steps over 0.02 tau after the buckled state (warm: the compile call)."""
    kind, variant = SOLVERS[solver]
    tf = 0.09 if warm else 0.02
    fs = 1e-3 if warm else 0.5 / steps
    nm = Numerics(steps=steps, growth_m=2, first_step=fs, precision=precision, solver=kind,
                  newton_test=test, **({} if dim == 3 else dict(predictor_extra=pex)))
    sv = SaveAt(times=2 if warm else max(2, steps // 100 + 1))
    if dim == 3:
        from .engine3d import simulate3d
        return simulate3d(x0, x1, RunParams(10.0, t_final=tf), numerics=nm, save=sv,
                          kernel=Kernel(solve32=SOLVE32[s32], block_dim=bd or None), device=dev)
    return simulate(x0, x1, RunParams(10.0, t_final=tf), numerics=nm, save=sv,
                    kernel=Kernel(variant=variant, block_dim=bd or None, solve32=SOLVE32[s32]), device=dev)


def _row(r, dim, name, solver, runs, n, precision, s32):
    """The JSON row of one timed batch."""
    steps = r.info["steps_total"]
    row = dict(device=name, dimension=dim, solver=solver, runs=runs, n=n, precision=precision, steps=steps,
               solve32=s32, kernel_s=r.wall_s, filament_steps_per_s=runs * steps / r.wall_s,
               newton_max=int(r.newton_max.max()), failed=int(np.count_nonzero(r.status)))
    if dim == 2:
        row.update(variant=r.info["variant"], storage=r.info["storage"],
                   solve_precision=r.info.get("solve_precision_after", r.info["solve_precision"]),
                   block_dim=r.info["block_dim"], newton_test=r.info["newton_test"],
                   predictor_extra=r.info["predictor_extra"])
    else:
        row.update(variant="3d", solve32_used=r.info["solve32"], block_dim=r.info["block_dim"],
                   newton_test=r.info["newton_test"], predictor_extra=None)
    return row


def scratch_gib(runs, n, solver, precision, dim=2, steps=200):
    """Device memory (GiB) of a bench batch: 2D a bound on the scratch, 3D ``engine3d.bytes_per_run3d``
    (the records and the float32 factors included)."""
    if dim == 3:
        from .engine3d import bytes_per_run3d
        return runs * bytes_per_run3d(n, max(2, steps // 100 + 1) + 1, precision, SOLVERS[solver][0],
                                      solve32=precision == "float64") / 2**30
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
    p.add_argument("--dimension", type=int, nargs="+", default=[2], choices=[2, 3])
    p.add_argument("--solve32", nargs="+", default=["auto"], choices=list(SOLVE32),
                   help="float32 Newton linear algebra under the float64 residual, each a row (default: the engine's)")
    p.add_argument("--check-cpu", type=int, default=0, help="rerun the first K runs of a CUDA batch on the CPU")
    p.add_argument("--finish-check", default=None, metavar="JSON",
                   help="run the CPU half of a --check-cpu made where the CPU device could not compile")
    p.add_argument("--max-gib", type=float, default=24.0)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    if args.finish_check:
        return finish_check(args.finish_check)
    if args.json:                     # checked before the measurements, not after
        from .validate import output_file
        output_file(args.json, overwrite=True, what="--json")
    wp.config.quiet = True
    wp.init()
    dev = args.device or ("cuda" if wp.is_cuda_available() else "cpu")
    name = wp.get_device(dev).name
    rows = []
    for dim, solver in itertools.product(args.dimension, args.solver):
        if dim == 3 and solver not in SOLVERS3:
            continue
        for n in args.n:
            for bd, s32 in itertools.product(args.block_dim, args.solve32):     # compile / load the modules
                _run(dim, solver, n, *_start(dim, n, 8),
                     steps=20, precision=args.precision, test=None, pex=None, bd=bd, s32=s32, dev=dev, warm=True)
            start = None
            for runs, bd, test, pex, s32 in itertools.product(args.runs, args.block_dim, args.newton_test,
                                                              args.predictor_extra, args.solve32):
                if scratch_gib(runs, n, solver, args.precision, dim, args.steps) > args.max_gib:
                    print(json.dumps(dict(solver=solver, n=n, runs=runs, skipped="scratch > --max-gib")))
                    continue
                if start is None:
                    start = buckled(1, n, dev, args.precision, solver)
                x0, x1 = _lift(dim, start, runs)
                t0 = time.perf_counter()
                r = _run(dim, solver, n, x0, x1, steps=args.steps, precision=args.precision, test=test, pex=pex,
                         bd=bd, s32=s32, dev=dev)
                row = _row(r, dim, name, solver, runs, n, args.precision, s32)
                row["wall_s"] = time.perf_counter() - t0
                if args.check_cpu and wp.get_device(dev).is_cuda:
                    kk = min(args.check_cpu, runs)
                    job = dict(runs=kk, batch=runs, steps=args.steps, test=test, pex=pex, start=list(start),
                               cuda=(r.nodes if dim == 3 else r.q)[:kk])
                    if wp.is_cpu_available():
                        row.update(_cpu_check(row, job))
                    else:                     # no CPU compiler here: ``--finish-check`` on any CPU machine
                        row["check_cpu_pending"] = {**job, "start": [np.asarray(x).tolist() for x in start],
                                                    "cuda": job["cuda"].tolist()}
                rows.append(row)
                print(json.dumps(row), flush=True)
    for solver in args.solver:
        big = max(args.runs)
        pts = [(r["n"], 1.0 / r["filament_steps_per_s"]) for r in rows
               if r["solver"] == solver and r["runs"] == big and r["dimension"] == rows[0]["dimension"]
               and r["solve32"] == rows[0]["solve32"] and r["newton_test"] == rows[0]["newton_test"]
               and r["predictor_extra"] == rows[0]["predictor_extra"]]
        if len(pts) >= 2:
            slope = np.polyfit(np.log([p[0] for p in pts]), np.log([p[1] for p in pts]), 1)[0]
            print(json.dumps(dict(solver=solver, runs=big, cost_vs_n_exponent=float(slope))))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


def _cpu_check(row: dict, job: dict) -> dict:
    """The CPU half of ``--check-cpu``: the first job["runs"] runs of the row's batch (rebuilt from
    the buckled start the CUDA run used) on the CPU device, against the CUDA records job["cuda"]."""
    dim, kk = row["dimension"], job["runs"]
    x0, x1 = _lift(dim, (np.asarray(job["start"][0]), np.asarray(job["start"][1])), job["batch"])
    c = _run(dim, row["solver"], row["n"], x0[:kk], x1[:kk], steps=job["steps"], precision=row["precision"],
             test=job["test"], pex=job["pex"], bd=0, s32=row["solve32"], dev="cpu")
    b = c.nodes if dim == 3 else c.q
    return dict(check_cpu_runs=kk, max_diff_vs_cpu=float(np.nanmax(np.abs(np.asarray(job["cuda"]) - b))),
                failed_cpu=int(np.count_nonzero(c.status)))


def finish_check(path: str) -> int:
    """``--finish-check JSON``: every row of a bench JSON that holds ``check_cpu_pending`` gets its
    CPU half (``_cpu_check``) and ``max_diff_vs_cpu``; the file is rewritten."""
    wp.config.quiet = True
    with open(path) as f:
        rows = json.load(f)
    for row in rows:
        job = row.pop("check_cpu_pending", None)
        if job is not None:
            row.update(_cpu_check(row, job))
            print(json.dumps({k: row[k] for k in ("dimension", "solver", "runs", "solve32", "max_diff_vs_cpu")}))
    with open(path, "w") as f:
        json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    main()
