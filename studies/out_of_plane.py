"""Is the planar loop stable in 3D?  A 3D filament starts from the 2D scene's in-plane noise plus
out-of-plane noise of variance ``--vz`` (0: the planar start, which reproduces the 2D engine), at
one Bu; reported per variance: the 3D classes (``topology.classify``), the self-crossings of the
final shape in its own best-fit plane (``classify.self_crossings``), its planarity (smallest over
largest principal extent of the nodes), the largest |z| of any node over the records (how far the
out-of-plane perturbation grew), and the same at twice the steps (is it the time step?).

    python studies/out_of_plane.py [--bu 10] [--runs 4] [--vz 0 1e-30 1e-22 1e-18 1e-14] [--json F]
Feeds docs/results.md ("The 3D counterpart of Fig. 6 left", why the planar loop is not stable).
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from warp_filament import Scene
from warp_filament.api3d import run3d
from warp_filament.classify import self_crossings
from warp_filament.topology import classify


def shape_facts(nodes):
    """(best-plane crossings (runs,), planarity (runs,)) of final nodes (runs, N+1, 3)."""
    cr, pl = [], []
    for xi in nodes:
        xi = xi - xi.mean(0)
        _, s, vt = np.linalg.svd(xi)
        cr.append(int(self_crossings((xi @ vt[:2].T)[None])[0]))
        pl.append(float(s[2] / s[0]))
    return cr, pl


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bu", type=float, default=10.0)
    p.add_argument("--runs", type=int, default=4)
    p.add_argument("--vz", type=float, nargs="+", default=[0.0, 1e-30, 1e-22, 1e-18, 1e-14])
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", default=None)
    a = p.parse_args()
    rows = []
    for vz in a.vz:
        for mult in (1, 2):
            sc = Scene(bu=a.bu, runs=a.runs, seed=0, dimension=3, noise_variance_z=vz)
            sc = Scene(**{**sc.to_dict(), "steps": sc.n_steps * mult})
            r = run3d(sc, device=a.device)
            cls = classify(r.tau, r.nodes, r.status)[0]
            cr, pl = shape_facts(r.nodes[:, -1])
            zmax = float(np.abs(r.nodes[..., 2]).max())
            row = dict(bu=a.bu, vz=vz, steps=int(sc.n_steps), classes=cls.tolist(), best_plane_crossings=cr,
                       planarity=pl, max_abs_z=zmax, status=r.status.tolist())
            rows.append(row)
            print(f"vz {vz:g}, steps {sc.n_steps}: classes {cls.tolist()}, best-plane crossings {cr}, "
                  f"planarity max {max(pl):.1e}, max |z| over the records {zmax:.1e}", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
