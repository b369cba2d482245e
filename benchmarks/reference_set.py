"""Tight-tolerance adaptive references (scipy LSODA on the independent numpy assembly) for the
accuracy scenes: Bu in {0.1, 10, 100}, a in {0, 0.5, 1}, C in {0, 1, 100}, N = 30, paper noise.

    python benchmarks/reference_set.py --out out/references.npz [--rtol 1e-10] [--only BU,A,C ...]

Each scene's initial state is run 0 of seed 0 (what the engine draws for that scene), so the engine
can be compared run by run.  Resumable: scenes already in --out are skipped.
Feeds docs/performance.md ("Accuracy at default settings", through benchmarks/accuracy.py).
"""
from __future__ import annotations

import argparse
import itertools
import os
import time

import numpy as np

from warp_filament.reference import solve_reference
from warp_filament.scene import Scene, initial_states

BUS, AS, CS = (0.1, 10.0, 100.0), (0.0, 0.5, 1.0), (0.0, 1.0, 100.0)
N_TIMES = 41


def key(bu, a, c):
    return f"bu{bu:g}_a{a:g}_c{c:g}"


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--out", default="out/references.npz")
    p.add_argument("--rtol", type=float, default=1e-10)
    p.add_argument("--only", nargs="*", default=None, help="BU,A,C triples")
    args = p.parse_args()
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    have = dict(np.load(args.out)) if os.path.exists(args.out) else {}
    todo = list(itertools.product(BUS, AS, CS)) if args.only is None else \
        [tuple(float(x) for x in s.split(",")) for s in args.only]
    for bu, a, c in todo:
        k = key(bu, a, c)
        if k + "_q" in have:
            continue
        sc = Scene(bu=bu, a=a, clamp=c if c else None, runs=1)
        theta0, x1 = initial_states(sc)
        q0 = np.concatenate([x1[0], theta0[0, :1], np.diff(theta0[0])])
        t = np.linspace(0.0, sc.t_end, N_TIMES)
        t0 = time.perf_counter()
        q, f = solve_reference(q0, sc.n_segments, sc.gamma, bu, a, c, t, rtol=args.rtol)
        wall = time.perf_counter() - t0
        have[k + "_q"], have[k + "_f"], have[k + "_t"] = q, f, t
        have[k + "_wall"] = np.array(wall)
        np.savez(args.out + ".tmp.npz", **have)
        os.replace(args.out + ".tmp.npz", args.out)
        print(f"{k}: {wall:.1f} s", flush=True)


if __name__ == "__main__":
    main()
