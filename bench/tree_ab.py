"""Throughput of two source trees side by side (``warp-filament bench`` in each, interleaved A B A B ...),
best of --reps per tree: a before/after check of a kernel change on one machine.

    git archive <old commit> | tar -x -C /tmp/old
    python bench/tree_ab.py /tmp/old . --device cpu --n 30 --runs 512 --steps 200 --reps 3

Each run is a fresh process importing warp_filament from its tree (one kernel cache for both: module
names differ by content).  Prints one line per (solver, precision): filament-steps/s of A and B and
B / A; --json writes them.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

CODE = """
import sys, json
sys.path.insert(0, {tree!r})
import warp as wp
wp.config.quiet = True
from warp_filament.benchmark import main
main({argv!r})
"""


def run_tree(tree, argv):
    out = subprocess.run([sys.executable, "-c", CODE.format(tree=os.path.abspath(tree), argv=argv)],
                         capture_output=True, text=True, cwd="/tmp", check=True).stdout
    return [json.loads(line) for line in out.splitlines() if line.startswith("{")]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("a")
    p.add_argument("b")
    p.add_argument("--device", default="cpu")
    p.add_argument("--solver", nargs="+", default=["chain", "chain-fused", "dense"])
    p.add_argument("--precision", nargs="+", default=["float64", "float32"])
    p.add_argument("--n", default="30")
    p.add_argument("--runs", default="512")
    p.add_argument("--steps", default="200")
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--newton-test", nargs="+", default=["update"])
    p.add_argument("--predictor-extra", nargs="+", default=None,
                   help="passed to both benches (trees from 2026-12-21 on), a row per value")
    p.add_argument("--json")
    args = p.parse_args(argv)
    pex = [None] if args.predictor_extra is None else [int(v) for v in args.predictor_extra]
    more = [] if args.predictor_extra is None else ["--predictor-extra", *args.predictor_extra]
    best = {}
    for rep in range(args.reps):
        for tree in (args.a, args.b):
            for prec in args.precision:
                for row in run_tree(tree, ["--device", args.device, "--solver", *args.solver, "--n", args.n,
                                           "--runs", args.runs, "--steps", args.steps, "--precision", prec,
                                           "--newton-test", *args.newton_test, *more]):
                    key = (tree, row["solver"], prec, row.get("newton_test", "update"),
                           None if args.predictor_extra is None else row.get("predictor_extra"))
                    best[key] = max(best.get(key, 0.0), row["filament_steps_per_s"])
        print(f"rep {rep + 1}/{args.reps} done", file=sys.stderr, flush=True)
    rows = []
    print(f"{'solver':24s} {'precision':9s} {'test':8s} {'pex':>3s} {'A steps/s':>12s} {'B steps/s':>12s} {'B/A':>6s}")
    for solver in args.solver:
        for prec in args.precision:
            for test in args.newton_test:
                for x in pex:
                    a, b = best[(args.a, solver, prec, test, x)], best[(args.b, solver, prec, test, x)]
                    rows.append(dict(solver=solver, precision=prec, newton_test=test, predictor_extra=x, a=a, b=b,
                                     ratio=b / a))
                    print(f"{solver:24s} {prec:9s} {test:8s} {str(x):>3s} {a:12.0f} {b:12.0f} {b / a:6.3f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(a=args.a, b=args.b, device=args.device, n=args.n, runs=args.runs, steps=args.steps,
                           reps=args.reps, rows=rows), f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
