"""The engine's CPU device against scipy's BDF, one trajectory at a time, at equal final-shape error.

    python benchmarks/cpu_vs_scipy.py [--bu 10 100] [--seeds 2] [--batch 256] [--csv out/cpu_vs_scipy.csv]

For each Bu: a tight reference (LSODA, rtol 1e-10) of the first ``--seeds`` initial states; scipy
BDF (solve_ivp, the way a Python user does it today) at rtol 1e-3 .. 1e-8 (atol = 1e-9 rtol, the
angles start at 1e-7); the engine on a batch of ``--batch`` filaments at default settings on the CPU
device.  Error = max final node distance to the reference (units of L).  The speed-up is the time
of the loosest scipy tolerance that is at least as accurate as the engine, over the engine's time
per filament, both measured here in this run.
The engine runs with the update test, as the documented numbers.  Feeds docs/performance.md ("CPU
device against scipy BDF at equal final-shape error").
"""
from __future__ import annotations

import argparse
import csv
import os
import time

import numpy as np
import warp as wp

from warp_filament import Scene, run
from warp_filament.diagnostics import nodes
from warp_filament.reference import solve_reference
from warp_filament.scene import initial_states


def q0_of(theta0, x1):
    return np.concatenate([x1, theta0[:1], np.diff(theta0)])


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bu", type=float, nargs="+", default=[10.0, 100.0])
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--csv", default="out/cpu_vs_scipy.csv")
    args = p.parse_args()
    wp.config.quiet = True
    os.makedirs(os.path.dirname(args.csv) or ".", exist_ok=True)
    rows = []
    for bu in args.bu:
        sc = Scene(bu=bu, runs=args.batch, output_times=2, newton_test="update")
        theta0, x1 = initial_states(sc)
        run(Scene(bu=bu, runs=2, output_times=2, newton_test="update"), device="cpu")       # load the module
        t0 = time.perf_counter()
        r = run(sc, device="cpu")
        eng_per = (time.perf_counter() - t0) / args.batch
        refs = []
        for i in range(args.seeds):
            q, _ = solve_reference(q0_of(theta0[i], x1[i]), sc.n_segments, sc.gamma, bu, 0.0, 0.0,
                                   np.array([0.0, sc.t_end]), rtol=1e-10)
            refs.append(nodes(q[-1]))
        eng_err = max(np.abs(nodes(r.q[i, -1]) - refs[i]).max() for i in range(args.seeds))
        rows.append(dict(bu=bu, solver="engine-cpu-bdf3", rtol="", err=eng_err, s_per_filament=eng_per))
        print(rows[-1], flush=True)
        for rtol in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8):
            errs, times = [], []
            for i in range(args.seeds):
                t0 = time.perf_counter()
                try:
                    q, _ = solve_reference(q0_of(theta0[i], x1[i]), sc.n_segments, sc.gamma, bu, 0.0, 0.0,
                                           np.array([0.0, sc.t_end]), rtol=rtol, atol=1e-9 * rtol, method="BDF")
                    errs.append(np.abs(nodes(q[-1]) - refs[i]).max())
                except RuntimeError:
                    errs.append(np.inf)
                times.append(time.perf_counter() - t0)
            rows.append(dict(bu=bu, solver="scipy-BDF", rtol=rtol, err=max(errs), s_per_filament=float(np.mean(times))))
            print(rows[-1], flush=True)
    with open(args.csv, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    for bu in args.bu:
        eng = next(x for x in rows if x["bu"] == bu and x["solver"].startswith("engine"))
        ok = [x for x in rows if x["bu"] == bu and x["solver"] == "scipy-BDF" and x["err"] <= eng["err"]]
        if ok:
            best = max(ok, key=lambda x: x["rtol"])
            print(f"Bu {bu:g}: engine {eng['err']:.1e} L in {eng['s_per_filament'] * 1e3:.1f} ms/filament; "
                  f"scipy BDF rtol {best['rtol']:g} {best['err']:.1e} L in {best['s_per_filament']:.2f} s: "
                  f"speed-up {best['s_per_filament'] / eng['s_per_filament']:.0f}x")
        else:
            print(f"Bu {bu:g}: no scipy BDF tolerance tried is as accurate as the engine ({eng['err']:.1e} L)")


if __name__ == "__main__":
    main()
