"""A small 3D Fig.-6-left-like ensemble on the CPU device: a few Bu, a dozen runs each, the paper's noise
in and out of the plane (a = 0, C = 0, N = 30, default grid), written as 3D stores through the scene /
api / store path.  What is summarised per Bu (no 3D shape classes here: those belong to topology.py):
run status, Newton maximum, wall time, the final out-of-plane extent (smallest principal extent of
the node cloud over the largest: 0 = planar), the final |f_0x|, and the mean |twist density| of the
final shape from d1 (twist computed here crudely as the angle between d1 transported by the minimal
rotation from link to link and the next link's d1, per unit length).

    python studies/fig6_3d_cpu.py --bu 1 3 10 100 --runs 12 --out-dir out/fig6_3d --json docs/fig6_3d_cpu_summary.json
Writes docs/fig6_3d_cpu_summary.json; no docs page cites it (docs/results.md, "The 3D counterpart
of Fig. 6 left", comes from studies/fig6_3d.py).
"""
import argparse
import json
import os
import time

import h5py
import numpy as np

from warp_filament.api import run_to_store
from warp_filament.scene import Scene


def planarity(x):
    """Smallest over largest principal extent (sqrt of covariance eigenvalues) of nodes x (N+1, 3)."""
    ev = np.linalg.eigvalsh(np.cov((x - x.mean(0)).T))
    ev = np.sqrt(np.clip(ev, 0, None))
    return float(ev[0] / ev[-1])


def twist_density(x, d1):
    """Mean |twist| per length of one shape: d1 parallel-transported from link i to i+1 by the minimal
    rotation taking t_i to t_{i+1}, angle to d1_{i+1} about t_{i+1}, over h."""
    t = np.diff(x, axis=0)
    n = len(t)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    out = []
    for i in range(n - 1):
        a, b = t[i], t[i + 1]
        v = np.cross(a, b)
        c = a @ b
        vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
        R = np.eye(3) + vx + vx @ vx / (1 + c)
        u = R @ d1[i]
        out.append(np.arctan2(np.cross(u, d1[i + 1]) @ b, u @ d1[i + 1]))
    return float(np.mean(np.abs(out)) * n)


def plot(bus, out_dir, png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(12, 3.6))
    for bu in bus:
        with h5py.File(os.path.join(out_dir, f"bu{bu:g}.h5"), "r") as f:
            x, d1, st = f["nodes"][:, -1], f["frames_d1"][:, -1], f["status"][()]
        ok = np.flatnonzero(st == 0)
        pl = [max(planarity(x[r]), 1e-12) for r in ok]
        tw = [max(twist_density(x[r], d1[r]), 1e-12) for r in ok]
        jit = bu * np.exp(np.random.default_rng(0).normal(0, 0.04, len(ok)))
        ax[0].scatter(jit, pl, s=8, c="k")
        ax[1].scatter(jit, tw, s=8, c="k")
        ax[2].bar(np.log10(bu), len(ok) / len(st), width=0.2, color="k")
    for a_, lab in zip(ax[:2], ["final out-of-plane extent\n(smallest / largest principal extent)",
                                "final mean |twist| per length (rad / L)"]):
        a_.set_xscale("log"); a_.set_yscale("log"); a_.set_xlabel("Bu"); a_.set_ylabel(lab)
    ax[2].set_xlabel("log10 Bu"); ax[2].set_ylabel("fraction of runs completed")
    fig.suptitle("3D filament, N = 30, a = 0, C = 0, noise variance 1e-14 in and out of plane, CPU")
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--bu", type=float, nargs="+", default=[1.0, 3.0, 10.0, 100.0])
    ap.add_argument("--runs", type=int, default=12)
    ap.add_argument("--out-dir", default="out/fig6_3d")
    ap.add_argument("--json", default=None)
    ap.add_argument("--png", default=None, help="figure: final planarity and twist density per run against Bu")
    ap.add_argument("--plot-only", action="store_true", help="draw --png from the stores already in --out-dir")
    a = ap.parse_args(argv)
    if a.plot_only:
        return plot(a.bu, a.out_dir, a.png)
    os.makedirs(a.out_dir, exist_ok=True)
    rows = []
    for bu in a.bu:
        sc = Scene(bu=bu, dimension=3, runs=a.runs, seed=0)
        t0 = time.perf_counter()
        res, path = run_to_store(sc, os.path.join(a.out_dir, f"bu{bu:g}.h5"), device="cpu", overwrite=True)
        wall = time.perf_counter() - t0
        with h5py.File(path, "r") as f:
            x, d1, st, fr = f["nodes"][:, -1], f["frames_d1"][:, -1], f["status"][()], f["forces"][:, -1]
        ok = st == 0
        pl = [planarity(x[r]) for r in np.flatnonzero(ok)]
        tw = [twist_density(x[r], d1[r]) for r in np.flatnonzero(ok)]
        rows.append(dict(bu=bu, runs=a.runs, ok=int(ok.sum()), status=st.tolist(), steps=res.info["steps_total"],
                         wall_s=wall, newton_max=int(res.newton_max.max()),
                         planarity_final=dict(median=float(np.median(pl)), min=float(np.min(pl)), max=float(np.max(pl))),
                         twist_density_final_mean=float(np.mean(tw)),
                         f0x_final_median=float(np.median(np.abs(fr[ok, 0])))))
        print(json.dumps(rows[-1]), flush=True)
    if a.png:
        plot(a.bu, a.out_dir, a.png)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(dict(note=__doc__.split("\n\n")[0], device="cpu", n_segments=30, rows=rows), f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
