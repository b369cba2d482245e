"""CPU and CUDA kernels on the same batch: the largest differences in node positions and contact
forces.

    python benchmarks/compare_devices.py [--runs 16]    both devices in this process (a GPU machine with
                                                        a CPU compiler)
    python benchmarks/compare_devices.py --store F.h5   a run store written on the GPU (`warp-filament
                                                        run`) against its scene run again on the CPU
                                                        device here

Node differences: max over runs, nodes and records (and at the final record); force differences:
max over runs and records of |f_cpu - f_cuda| / max |f_cpu| of each component, records after t = 0.
A check of the CUDA kernels, not a docs table (benchmarks/README.md).
"""
from __future__ import annotations

import argparse
import json

import numpy as np
import warp as wp

from warp_filament import Scene, run, store
from warp_filament.diagnostics import nodes


def differences(qc, fc, qg, fg) -> dict:
    d = np.linalg.norm(nodes(qc) - nodes(qg), axis=-1)          # (runs, records, nodes)
    scale = np.abs(fc[:, 1:]).max(axis=(0, 1))
    return dict(max_node_diff=float(d.max()), final_node_diff=float(d[:, -1].max()),
                max_rel_force_diff=float(np.max(np.abs(fc[:, 1:] - fg[:, 1:]) / scale)))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=16)
    p.add_argument("--store", default=None, help="run store written on the GPU, compared with a CPU rerun")
    args = p.parse_args()
    wp.config.quiet = True
    if args.store:
        d = store.read(args.store)
        rc = run(store.scene_of(args.store), device="cpu")
        row = dict(store=args.store, runs=len(rc.status), records=len(rc.tau),
                   **differences(rc.q, rc.forces, d["q"], d["forces"]),
                   status_cpu=int(np.count_nonzero(rc.status)), status_cuda=int(np.count_nonzero(d["status"])))
        print(json.dumps(row), flush=True)
        return
    for bu, a, c in [(10.0, 0.5, 1.0), (100.0, 0.0, None), (0.5, 0.0, 100.0)]:
        sc = Scene(bu=bu, a=a, clamp=c, runs=args.runs, output_times=11)
        rc, rg = run(sc, device="cpu"), run(sc, device="cuda")
        row = dict(bu=bu, a=a, c=c, runs=args.runs, **differences(rc.q, rc.forces, rg.q, rg.forces),
                   status_cpu=rc.status.tolist(), status_cuda=rg.status.tolist(),
                   cpu_s=rc.wall_s, cuda_s=rg.wall_s, card=wp.get_device("cuda").name)
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
