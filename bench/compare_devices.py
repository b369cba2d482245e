"""CPU and CUDA kernels on the same batch: the largest differences in final node positions and
contact forces.  python bench/compare_devices.py [--runs 32]"""
from __future__ import annotations

import argparse
import json

import numpy as np
import warp as wp

from warp_filament import Scene, run
from warp_filament.diagnostics import nodes


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=16)
    args = p.parse_args()
    wp.config.quiet = True
    out = []
    for bu, a, c in [(10.0, 0.5, 1.0), (100.0, 0.0, None), (0.5, 0.0, 100.0)]:
        sc = Scene(bu=bu, a=a, clamp=c, runs=args.runs, output_times=11)
        rc, rg = run(sc, device="cpu"), run(sc, device="cuda")
        dx = np.abs(nodes(rc.q[:, -1]) - nodes(rg.q[:, -1])).max()
        df = (np.abs(rc.forces[:, 1:] - rg.forces[:, 1:]).max(axis=(1, 2))
              / np.abs(rc.forces[:, 1:]).max(axis=(1, 2))).max()
        row = dict(bu=bu, a=a, c=c, runs=args.runs, max_node_diff=float(dx), max_rel_force_diff=float(df),
                   status_cpu=rc.status.tolist(), status_cuda=rg.status.tolist(),
                   cpu_s=rc.wall_s, cuda_s=rg.wall_s, card=wp.get_device("cuda").name)
        out.append(row)
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
