"""Assembly of the merged sweep store: time and peak client memory against the number of runs.

    python benchmarks/assemble_scaling.py [--runs 10000 100000 1000000] [--batch 20000] [--n 10] [--times 3]
        [--json docs/assemble_scaling.json]

Synthetic batch files (random records with the sweep's shapes, thinned: few records and links so
that 1e6 runs fit the disk) are written for a sweep of 10 Bu points, then ``sweep.assemble`` merges
them into DIR/sweep.h5 (streamed: one batch at a time, classified per batch, chunked and
compressed datasets, checksummed block by block).  Peak memory is Python's tracemalloc peak
(numpy buffers included; HDF5's own C buffers are not) and the process's peak RSS growth.
Feeds docs/performance.md ("Host cost of a sweep").
"""
from __future__ import annotations

import argparse
import json
import resource
import shutil
import tempfile
import time
import tracemalloc
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from warp_filament.sweep import _batches, _write_batch, assemble, batch_path, sweep_from_dict


def synthetic_sweep(out: Path, runs: int, batch: int, n: int, times: int, points: int = 10):
    """A sweep of ``points`` Bu values x runs / points runs, and its batch files of random records."""
    sw = sweep_from_dict({"filament": {"n_segments": n}, "output": {"times": times},
                          "sweep": {"runs_per_point": runs // points, "batch_runs": batch,
                                    "axes": {"bu": {"log": [1.0, 100.0, points]}}}})
    rng = np.random.default_rng(0)
    for b, pi, ri in _batches(sw):
        m = len(pi)
        q = rng.normal(0.0, 0.3, (m, times, n + 2))
        r = SimpleNamespace(tau=np.linspace(0.0, 1.0, times), q=q, forces=rng.normal(size=(m, times, 4)),
                            status=np.zeros(m, dtype=np.int32), newton_max=np.full(m, 3, dtype=np.int32),
                            device="cpu", wall_s=0.0, info={"steps_total": 1})
        _write_batch(batch_path(out, b), pi, ri, r, sw.digest)
    return sw


def measure(sw, out: Path) -> dict:
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    tracemalloc.start()
    t0 = time.perf_counter()
    path = assemble(sw, out, 1e-18)
    wall = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {"wall_s": wall, "tracemalloc_peak_mb": peak / 1e6, "rss_growth_mb": (rss - rss0) / 1e3,
            "store_mb": path.stat().st_size / 1e6}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, nargs="+", default=[10000, 100000, 1000000])
    p.add_argument("--batch", type=int, default=20000)
    p.add_argument("--n", type=int, default=10)
    p.add_argument("--times", type=int, default=3)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    rows = []
    for runs in args.runs:
        out = Path(tempfile.mkdtemp(prefix="assemble_"))
        try:
            sw = synthetic_sweep(out, runs, args.batch, args.n, args.times)
            row = {"runs": runs, "batch_runs": args.batch, "n": args.n, "times": args.times, **measure(sw, out)}
        finally:
            shutil.rmtree(out, ignore_errors=True)
        rows.append(row)
        print(json.dumps(row), flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
