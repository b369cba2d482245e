"""Cost of the 3D shape analysis (warp_filament/topology.py) per 1000 shapes at N = 30, host only
(numpy), against the planar classifier on the same number of runs.

    python benchmarks/topology_cost.py [--runs 1000] [--n 30] [--repeat 3] [--json docs/topology_cost.json]

Shapes: open filaments of N links of length 1/N whose tangent angles (polar, azimuth) are random
smooth functions (3 sine modes each) of amplitude A = 2, 5, 10 rad (from nearly straight to a tangle
of tens of projected crossings), a third of the runs each; held over two records (the classes
compare the last two).  Rows: ``topology.classify`` (two records, the default 11 closures), its
parts on one record (``knot_determinant_open`` with k = 1, 5, 11, 21 closures, open-chain
``writhe``), and ``classify.classify`` on planar records of the same N (2D classes, for scale).
Best of --repeat, seconds per 1000 shapes.
Feeds docs/topology.md ("Cost") and docs/results.md ("Classes of 3D filaments ...").
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from warp_filament import classify, topology
from warp_filament.diagnostics import chain_nodes


def shapes(runs: int, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(amplitude (runs,), nodes (runs, N+1, 3)) of random smooth open filaments (module docstring)."""
    rng = np.random.default_rng(seed)
    amp = np.array([2.0, 5.0, 10.0])[np.arange(runs) % 3]
    s = (np.arange(n) + 0.5) / n
    modes = np.sin(np.pi * np.arange(1, 4)[:, None] * s)                       # (3, N)
    pol = np.pi / 2 + amp[:, None] * (rng.normal(size=(runs, 3)) / 3) @ modes
    azi = amp[:, None] * (rng.normal(size=(runs, 3)) / 3) @ modes
    t = np.stack([np.sin(pol) * np.cos(azi), np.sin(pol) * np.sin(azi), np.cos(pol)], axis=-1)
    return amp, chain_nodes(np.zeros((runs, 3)), t)


def best(f, repeat):
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return min(out)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=1000)
    p.add_argument("--n", type=int, default=30)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--json", default=None)
    a = p.parse_args()
    amp, x = shapes(a.runs, a.n)
    rec = np.stack([x, x], axis=1)
    tau = np.array([0.9, 1.0])
    per = 1000.0 / a.runs
    cls, feat = topology.classify(tau, rec)
    q2 = np.concatenate([np.zeros((a.runs, 2)), np.random.default_rng(1).normal(0, 0.3, (a.runs, a.n))], axis=1)
    rows = {"topology.classify (2 records, 11 closures)": best(lambda: topology.classify(tau, rec), a.repeat)}
    for k in (1, 5, 11, 21):
        rows[f"knot_determinant_open, 1 record, k = {k}"] = best(lambda: topology.knot_determinant_open(x, k), a.repeat)
    rows["writhe (open chain), 1 record"] = best(lambda: topology.writhe(x, closed=False), a.repeat)
    rows["classify.classify, planar, 2 records"] = best(lambda: classify.classify(tau, np.stack([q2, q2], 1)),
                                                          a.repeat)
    names = {v: k for k, v in classify.CLASS_CODES.items()}
    summary = {
        "runs": a.runs, "n_segments": a.n, "repeat": a.repeat,
        "seconds_per_1000_shapes": {k: round(v * per, 4) for k, v in rows.items()},
        "classes": {names[c]: int(np.sum(cls == c)) for c in np.unique(cls)},
        "projected_crossings_median_by_amplitude": {f"{A:g}": float(np.median(feat["n_crossings_projected"][amp == A]))
                                                   for A in np.unique(amp)},
        "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                    "load_average_1min": os.getloadavg()[0]},
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }
    print(json.dumps(summary, indent=1))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(summary, f, indent=1)


if __name__ == "__main__":
    main()
