"""Planar final shapes lifted out of the plane: which 3D class would each 2D class be?

    PYTHONPATH=. python studies/lifted_planar_classes.py [--bu 1652] [--runs 48] [--draws 8] [--json out.json]

The planar model lets the filament pass through itself, so its crossings have no over/under.
Each run's final nodes (``api.run``, N = 30, the paper's noise, default engine settings, 51
records) get tiny random heights z_j = 1e-4 L x N(0, 1), --draws times (a random over/under at
every crossing), and are classified by ``topology.classify`` (the shape held over two records).
Counts of the 3D classes per 2D class, over runs x draws; the same for each run's most tangled
record (the most planar self-crossings; the final 2D "knots" are crossing-free S-shapes).
Feeds docs/results.md ("Classes of 3D filaments and what the planar \"knot\" is in 3D").
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from warp_filament import Scene, run, topology
from warp_filament.classify import CLASS_CODES, classify, self_crossings
from warp_filament.diagnostics import nodes


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bu", type=float, default=1652.0)
    p.add_argument("--runs", type=int, default=48)
    p.add_argument("--draws", type=int, default=8)
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", default=None)
    a = p.parse_args()
    r = run(Scene(bu=a.bu, runs=a.runs, output_times=51), device=a.device)
    cls2, f2 = classify(r.tau, r.q, r.status)
    xs = nodes(r.q)                                                   # (runs, times, N+1, 2)
    c_t = self_crossings(xs)
    peak = np.argmax(c_t, axis=1)
    names = {v: k for k, v in CLASS_CODES.items()}
    rng = np.random.default_rng(0)

    def lifted_classes(x):
        table, dets = {}, {}
        for d in range(a.draws):
            x3 = np.concatenate([x, 1e-4 * rng.normal(size=x.shape[:-1] + (1,))], axis=-1)
            cls3, feat = topology.classify(np.array([0.9, 1.0]), np.stack([x3, x3], axis=1))
            for c2, c3, det in zip(cls2, cls3, feat["knot_determinant"]):
                row = table.setdefault(names[int(c2)], {})
                row[names[int(c3)]] = row.get(names[int(c3)], 0) + 1
                dets[str(det)] = dets.get(str(det), 0) + 1
        return table, dets
    final, _ = lifted_classes(xs[:, -1])
    tangled, dets = lifted_classes(xs[np.arange(len(peak)), peak])
    out = {"bu": a.bu, "runs": a.runs, "draws": a.draws, "n_segments": 30,
           "planar_classes": {names[int(c)]: int(np.sum(cls2 == c)) for c in np.unique(cls2)},
           "planar_crossings_by_planar_class": {names[int(c)]: np.bincount(f2["crossings"][cls2 == c]).tolist()
                                                for c in np.unique(cls2)},
           "lifted_3d_classes_by_planar_class": final,
           "most_tangled_record": {"planar_crossings": np.bincount(c_t[np.arange(len(peak)), peak]).tolist(),
                                   "tau": np.round(r.tau[peak], 4).tolist(),
                                   "lifted_3d_classes_by_final_planar_class": tangled,
                                   "knot_determinants": dets}}
    print(json.dumps(out, indent=1))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
