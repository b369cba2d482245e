"""The paper's integrator as a cause of its bands: MATLAB ode15s at its default tolerances, emulated.

    python studies/ode15s_emulation.py [--bu 1 1.5 2 2.5 3 1000 3000] [--runs 50] [--workers 2]
        [--json docs/ode15s_emulation.json]

The paper integrates with ``ode15s`` and does not change its tolerances (RelTol 1e-3, AbsTol 1e-6;
AbsTol is larger than the 1e-7 angles of the initial noise).  scipy's ``solve_ivp(method="BDF")``
is the same family (variable-order NDF/BDF with quasi-constant steps, Shampine & Reichelt's
formulas, finite-difference Jacobian); it is run here at those tolerances on the independent dense
assembly of model.md (``reference.rates``), from the same initial states (the paper's noise,
variance 1e-14, seed 0) as the engine at its defaults (bdf3, the paper-Fig. 6 grid, 51 records),
and both ensembles are classified by the same rules (``classify``; and the paper's Fourier a_1
criterion, ``fourier_class``).  Differences that remain: scipy's error norm is an RMS over
components where ode15s takes a max-type norm, and its step-size heuristics differ in detail.
Prints one row per Bu with the class counts of both and writes them as JSON.
Feeds docs/results.md ("The paper's integrator, emulated").
"""
from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")      # one thread per worker: deterministic round-off
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from warp_filament import Scene, run  # noqa: E402
from warp_filament.classify import CLASS_NAMES, classify, fourier_class  # noqa: E402
from warp_filament.scene import initial_states  # noqa: E402
from warp_filament.stats import class_frequencies  # noqa: E402

N_TIMES = 51


def _one(args):
    """scipy BDF at ode15s's default tolerances for one run: (q (N_TIMES, N+2), nfev, wall s)."""
    q0, n, gamma, bu, t_end, rtol, atol = args
    from scipy.integrate import solve_ivp

    from warp_filament.reference import rates

    t0 = time.perf_counter()
    tev = np.linspace(0.0, t_end, N_TIMES)
    sol = solve_ivp(lambda _t, y: rates(y, n, gamma, bu, 0.0, 0.0)[0], (0.0, t_end), q0, method="BDF",
                    t_eval=tev, rtol=rtol, atol=atol)
    q = sol.y.T if sol.success and sol.y.shape[1] == N_TIMES else np.full((N_TIMES, n + 2), np.nan)
    return q, sol.nfev, time.perf_counter() - t0


def wilson_loop(cls) -> list:
    """95 % Wilson interval of the loop fraction among all runs."""
    f = class_frequencies(cls)
    return [float(f.low[1]), float(f.high[1])]


def counts(cls) -> dict:
    return {name: int(np.sum(cls == i)) for i, name in enumerate(CLASS_NAMES)}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bu", type=float, nargs="+", default=[1.0, 1.5, 2.0, 2.5, 3.0, 1000.0, 3000.0])
    p.add_argument("--runs", type=int, default=50)
    p.add_argument("--rtol", type=float, default=1e-3)
    p.add_argument("--atol", type=float, default=1e-6)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", default=None)
    args = p.parse_args()
    rows = []
    pool = ProcessPoolExecutor(args.workers) if args.workers > 1 else None
    for bu in args.bu:
        sc = Scene(bu=bu, runs=args.runs, seed=0, output_times=N_TIMES)
        th, x1 = initial_states(sc)
        q0 = np.concatenate([x1, th[:, :1], np.diff(th, axis=1)], axis=1)
        jobs = [(q0[i], sc.n_segments, sc.gamma, bu, sc.t_end, args.rtol, args.atol) for i in range(args.runs)]
        t0 = time.perf_counter()
        out = list(pool.map(_one, jobs) if pool else map(_one, jobs))
        wall_ivp = time.perf_counter() - t0
        q_ivp = np.stack([o[0] for o in out])
        tau = np.linspace(0.0, 1.0, N_TIMES)
        c_ivp, _ = classify(tau, q_ivp, None)
        t0 = time.perf_counter()
        r = run(sc, device=args.device)
        wall_eng = time.perf_counter() - t0
        c_eng, _ = classify(r.tau, r.q, r.status)
        fin = np.all(np.isfinite(q_ivp[:, -1]), axis=1)
        f_ivp = np.where(fin, fourier_class(np.where(fin[:, None], q_ivp[:, -1], 0.0)), 3)
        f_eng = fourier_class(r.q[:, -1])
        row = {"bu": bu, "runs": args.runs, "ode15s_like": counts(c_ivp), "engine": counts(c_eng),
               "ode15s_like_fourier": counts(f_ivp), "engine_fourier": counts(f_eng),
               "same_class": int(np.sum(c_ivp == c_eng)),
               "ode15s_like_loop_ci": wilson_loop(c_ivp), "engine_loop_ci": wilson_loop(c_eng),
               "ivp_nfev_mean": float(np.mean([o[1] for o in out])), "ivp_wall_s": wall_ivp,
               "engine_wall_s": wall_eng, "rtol": args.rtol, "atol": args.atol}
        rows.append(row)
        print(json.dumps(row), flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
