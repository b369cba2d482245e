"""CPU scaling of one fixed sweep: the serial loop, and Dask local clusters of 1 and 2 workers, side by side.

    python benchmarks/distributed_scaling.py [SWEEP.toml] [--workers 1,2] [--repeats 2] [--json out.json]

Every configuration runs the whole sweep into a fresh folder (batches + merged store) on the CPU device;
the configurations alternate within each repeat, so a change of machine load hits them alike.  A Dask
cluster is started and warmed (each worker imports Warp and loads the kernel by running one one-run
batch) before its timed sweep; its start is timed apart.  Reported per configuration: the sweep's wall
time (submission of the batches to the merged store, which includes the assembly), the assembly alone,
runs/s; the engine's own time per batch (``simulate``'s wall_s, kept in each batch file) tells the compute
from the overheads; the merged stores are checked identical, bit for bit in every dataset, to the serial one.
The load average of the machine is printed with each measurement (other processes share the cores).
Feeds docs/performance.md ("Sweeps on Dask workers").
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from warp_filament import cluster  # noqa: E402
from warp_filament.sweep import _first_step, assemble, load_sweep, run_sweep, sweep_from_dict  # noqa: E402


from warp_filament.store import fingerprint as datasets  # noqa: E402  (every dataset, bit for bit)


def warm_definition(sweep):
    """The same scene (same kernel variant), one point, one run, one batch."""
    d = json.loads(json.dumps(sweep.definition, default=str))
    first = {k: [float(v[0])] for k, v in sweep.axes.items()}
    sw = sweep_from_dict({**d["scene"], "sweep": {"runs_per_point": 1, "batch_runs": 1, "axes": first}})
    return sw


def timed_assembly(sweep, out: Path) -> float:
    t = time.perf_counter()
    assemble(sweep, out, _first_step(sweep))
    return time.perf_counter() - t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sweep", nargs="?", default=str(Path(__file__).resolve().parent.parent / "sweeps/fig6_small.toml"))
    ap.add_argument("--workers", default="1,2", help="comma-separated worker counts (default 1,2)")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--json", default=None, help="write the measurements here")
    args = ap.parse_args(argv)
    sweep = load_sweep(args.sweep)
    ks = [int(k) for k in args.workers.split(",")]
    runs = len(sweep.points) * sweep.runs_per_point
    nb = -(-runs // sweep.batch_runs)
    root = Path(tempfile.mkdtemp(prefix="wf_scaling_"))
    quiet = open(os.devnull, "w")
    print(f"{args.sweep}: {runs} runs in {nb} batches of {sweep.batch_runs}; CPU cores of this process: "
          f"{len(os.sched_getaffinity(0))}; load average {os.getloadavg()[0]:.2f}")
    warm = warm_definition(sweep)
    run_sweep(warm, root / "warm_serial", device="cpu", stream=quiet)     # kernel compiled/loaded here
    ref = None
    rows = []
    try:
        for rep in range(args.repeats):
            order = ["serial"] + ks if rep % 2 == 0 else ks[::-1] + ["serial"]
            for cfg in order:
                out = root / f"r{rep}_{cfg}"
                load0 = os.getloadavg()[0]
                if cfg == "serial":
                    t, c = time.perf_counter(), time.process_time()
                    path = run_sweep(sweep, out, device="cpu", stream=quiet)
                    wall, start, cpu = time.perf_counter() - t, 0.0, time.process_time() - c
                else:
                    t = time.perf_counter()
                    with cluster.dask_client(cfg, device="cpu", stream=quiet) as client:
                        client.run(cluster.batch_task, warm.definition, warm.digest, 0, str(root / f"warm_{rep}_{cfg}"))
                        start = time.perf_counter() - t
                        c0 = sum(client.run(time.process_time).values()) + time.process_time()
                        t = time.perf_counter()
                        path = cluster.run_sweep_distributed(sweep, out, client, device="cpu", stream=quiet)
                        wall = time.perf_counter() - t
                        cpu = sum(client.run(time.process_time).values()) + time.process_time() - c0
                asm = timed_assembly(sweep, out)
                bw = []
                for f in sorted((out / "batches").glob("batch_*.h5")):
                    with h5py.File(f, "r") as h:
                        bw.append(float(h.attrs["wall_s"]))
                d = datasets(path)
                if ref is None:
                    ref = d
                same = sorted(d) == sorted(ref) and all(d[k] == ref[k] for k in ref)
                row = {"repeat": rep, "config": cfg, "wall_s": wall, "assembly_s": asm, "cluster_start_s": start,
                       "runs_per_s": runs / wall, "identical": same, "batch_wall_s": bw, "cpu_s": cpu,
                       "load_before": load0, "load_after": os.getloadavg()[0]}
                rows.append(row)
                print(f"  repeat {rep}  {str(cfg):>6}  sweep {wall:7.2f} s  (assembly {asm:5.2f} s, cluster start "
                      f"{start:5.2f} s, engine time per batch {np.mean(bw):5.2f} s)  CPU {cpu:6.2f} s  "
                      f"{runs / wall:7.1f} runs/s  "
                      f"identical: {same}  load {load0:.1f} -> {row['load_after']:.1f}", flush=True)
                shutil.rmtree(out)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    print(f"\n| configuration | sweep wall (s), per repeat | speed-up over {ks[0]} worker, same repeat | median "
          "| CPU s (workers + client), per repeat |")
    print("|---|---|---|---|---|")
    for c in ["serial"] + ks:
        mine = [r for r in rows if r["config"] == c]
        walls = ", ".join(f"{r['wall_s']:.2f}" for r in mine)
        base = {r["repeat"]: r["wall_s"] for r in rows if r["config"] == ks[0]}
        ratios = [base[r["repeat"]] / r["wall_s"] for r in mine]
        cpus = ", ".join(f"{r['cpu_s']:.1f}" for r in mine)
        name = "serial (no Dask)" if c == "serial" else f"{c} worker{'s' * (c != 1)}"
        print(f"| {name} | {walls} | {', '.join(f'{x:.2f}' for x in ratios)} | {np.median(ratios):.2f}x | {cpus} |")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0 if all(r["identical"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
