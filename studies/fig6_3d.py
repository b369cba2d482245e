"""The 3D counterpart of the paper's Fig. 6 left: class frequencies against Bu for a 3D filament
whose out-of-plane noise equals the in-plane noise, beside the planar engine on the same in-plane
noise (a = 0, C = 0, N = 30, the paper's grid), so that one sees which planar classes change in 3D.

    python studies/fig6_3d.py [--sweep sweeps/paper_fig6_left_3d.toml] [--bu 0.5 1 2 5 10 100 1000]
        [--runs 20] [--steps S] [--device cpu] [--json docs/fig6_3d.json] [--png docs/fig6_3d.png]

The sweep file's scene, grid and records (``sweep.compute_batch``: exactly what `warp-filament sweep`
computes) with its Bu axis replaced by --bu and --runs runs per point, all in one batch, and the
same sweep without ``dimension = 3`` on the planar engine; run j of every point starts from the
scene's noise of run j.  3D classes (``topology.classify``):
flip / loop / pseudo_knot (>= 2 projected crossings, knot determinant 1) / true_knot (determinant
!= 1) / unsettled; planar classes (``classify.classify``): flip / loop / knot / unsettled.  Each
count comes with its 95 % Wilson interval (``stats.wilson_interval``).  The first call of each engine
includes its kernel compile.
Feeds docs/results.md ("The 3D counterpart of Fig. 6 left").
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from warp_filament import validate
from warp_filament.classify import CLASS_CODES as CODES_2D
from warp_filament.classify import CLASS_NAMES as NAMES_2D
from warp_filament.classify import CLASS_NAMES_3D as NAMES_3D
from warp_filament.classify import classify as classify_2d
from warp_filament.stats import wilson_interval
from warp_filament.sweep import _batch_pairs, compute_batch, sweep_from_dict
from warp_filament.topology import classify as classify_3d


def counts(cls, pi, npts, codes, names):
    """{name: [[count, low, high] per point]} of classes cls (runs,) at point indices pi (runs,)."""
    out = {}
    for name in names:
        row = []
        for j in range(npts):
            c = cls[pi == j]
            k = int(np.sum(c == codes[name]))
            lo, hi = wilson_interval(k, len(c))
            row.append([k, float(lo), float(hi)])
        out[name] = row
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sweep", default="sweeps/paper_fig6_left_3d.toml",
                   help="3D sweep file whose scene, grid and records are used (its axes replaced by --bu)")
    p.add_argument("--bu", type=float, nargs="+", default=[0.5, 1.0, 2.0, 5.0, 10.0, 100.0, 1000.0])
    p.add_argument("--runs", type=int, default=20)
    p.add_argument("--steps", type=int, default=None, help="integrator.steps (default: the sweep's rule, "
                   "the largest default of its points: 4000 when a Bu < 2 is in the list, else 2000)")
    p.add_argument("--device", default=None)
    p.add_argument("--json", default=None)
    p.add_argument("--png", default=None)
    a = p.parse_args()
    bus = np.asarray(a.bu, dtype=np.float64)
    R, P = a.runs, len(bus)
    d = validate.read_toml(a.sweep, "sweep")
    d["sweep"] = {**d["sweep"], "runs_per_point": R, "batch_runs": P * R, "axes": {"bu": bus.tolist()}}
    if a.steps:
        d["integrator"] = {**d.get("integrator", {}), "steps": a.steps}
    sw3 = sweep_from_dict(d)
    d2 = json.loads(json.dumps(d))
    d2["filament"].pop("dimension")
    sw2 = sweep_from_dict(d2)                    # the planar sweep of the same scene, grid and records
    pi, ri = _batch_pairs(sw3, 0)
    out = {"sweep": a.sweep, "bu": bus.tolist(), "runs_per_point": R, "scene": sw3.scene.to_dict()}

    t0 = time.perf_counter()
    _, _, r2 = compute_batch(sw2, 0, device=a.device)
    w2 = time.perf_counter() - t0
    c2 = classify_2d(r2.t, r2.q, r2.status)[0]
    t0 = time.perf_counter()
    _, _, r3 = compute_batch(sw3, 0, device=a.device)
    w3 = time.perf_counter() - t0
    c3, f3 = classify_3d(r3.tau, r3.nodes, r3.status)

    codes3 = {n: CODES_2D[n] for n in NAMES_3D}                        # one table of codes
    out.update(wall_2d_s=w2, wall_3d_s=w3, device=r3.device, steps_total=r3.info.get("steps_total"),
               classes_2d=counts(c2, pi, P, CODES_2D, NAMES_2D), classes_3d=counts(c3, pi, P, codes3, NAMES_3D),
               flagged_2d=np.bincount(pi[r2.status != 0], minlength=P).tolist(),
               flagged_3d=np.bincount(pi[r3.status != 0], minlength=P).tolist())
    # transitions: planar class of run j at point p -> its 3D class
    trans = {}
    for j in range(P):
        m = pi == j
        t = {}
        for n2 in NAMES_2D:
            for n3 in NAMES_3D:
                k = int(np.sum((c2[m] == CODES_2D[n2]) & (c3[m] == codes3[n3])))
                if k:
                    t[f"{n2}->{n3}"] = k
        trans[f"{bus[j]:g}"] = t
    out["planar_to_3d"] = trans
    out["writhe_final_median"] = [float(np.nanmedian(np.abs(f3["writhe"][pi == j]))) for j in range(P)]
    print(f"2D {w2:.1f} s, 3D {w3:.1f} s ({r3.device})")
    print("| Bu | 2D flip/loop/knot/unsettled | 3D flip/loop/pseudo/true knot/unsettled | planar -> 3D |")
    print("|---|---|---|---|")
    for j in range(P):
        s2 = " / ".join(str(out["classes_2d"][n][j][0]) for n in NAMES_2D)
        s3 = " / ".join(str(out["classes_3d"][n][j][0]) for n in NAMES_3D)
        print(f"| {bus[j]:g} | {s2} | {s3} | {trans[f'{bus[j]:g}']} |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1, default=float)
    if a.png:
        from matplotlib.figure import Figure
        fig = Figure(figsize=(9, 3.6))
        for k, (key, names) in enumerate((("classes_2d", NAMES_2D), ("classes_3d", NAMES_3D))):
            ax = fig.add_subplot(1, 2, k + 1)
            for n in names:
                v = np.array(out[key][n], dtype=float)
                ax.errorbar(bus, v[:, 0] / R, yerr=[v[:, 0] / R - v[:, 1], v[:, 2] - v[:, 0] / R], label=n,
                            marker="o", ms=3, capsize=2)
            ax.set_xscale("log")
            ax.set_xlabel("Bu")
            ax.set_ylabel("fraction of runs")
            ax.set_title(("planar" if k == 0 else "3D, out-of-plane noise = in-plane") + f", {R} runs per Bu")
            ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(a.png, dpi=120)


if __name__ == "__main__":
    main()
