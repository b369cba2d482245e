"""Work-precision study: error against a tight adaptive reference vs wall time per filament.

    python benchmarks/work_precision.py [--device cpu] [--bu 0.1 10 100 1000 10000] [--clamp 0 100]
        [--batch 64] [--levels 500,16 1000,32 ...] [--refs out/wp_refs.npz] [--csv out/work_precision.csv]
        [--png out/work_precision.png] [--no-scipy]

For each scene (Bu x C, a = 0, N = 30, the paper's noise, run 0 of seed 0): the reference is scipy
LSODA at rtol 1e-10 on the independent dense assembly (cached in --refs); the engine runs a batch of
--batch copies of the scene for each scheme, resolution (steps, growth_m scaled together) and
precision (fp64 with the chain solver; fp32 with the dense LU, because the chain flags fp32
paper-noise starts as singular); scipy BDF at --rtols (default 1e-6 and 1e-8), one trajectory at
a time, are points on the same axes.
Errors: final node positions (max distance, L), f_0x over the last 90 % (max error / max |f_0x|),
and the curvature sine amplitudes b_1..b_5 at the final time (max error / max |b|).
Time: wall time of the batch / batch size (engine), of one solve (scipy), on --device.  The engine
runs with the update test, as the documented numbers.  Feeds docs/performance.md ("Work-precision").
"""
from __future__ import annotations

import argparse
import csv
import os
import time

import numpy as np
import warp as wp

from warp_filament.diagnostics import nodes
from warp_filament.engine import simulate
from warp_filament.options import RunParams
from warp_filament.reference import solve_reference
from warp_filament.scene import Scene, initial_states
from warp_filament import api, options

N_TIMES = 11
LEVELS = [(500, 16), (1000, 32), (2000, 64), (4000, 128)]


def sine(q, kmax=5):
    n = q.shape[-1] - 2
    s = np.arange(1, n) / n
    return np.stack([2.0 * q[..., 3:] @ np.sin(k * np.pi * s) for k in range(1, kmax + 1)], axis=-1)


def errors(q, f, qr, fr):
    pos = float(np.abs(nodes(q[-1]) - nodes(qr[-1])).max())
    force = float(np.abs(f[1:, 0] - fr[1:, 0]).max() / np.abs(fr[1:, 0]).max())
    b, br = sine(q[-1]), sine(qr[-1])
    modes = float(np.abs(b - br).max() / np.abs(br).max())
    return pos, force, modes


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--device", default="cpu")
    p.add_argument("--bu", type=float, nargs="+", default=[0.1, 10.0, 100.0, 1000.0, 10000.0])
    p.add_argument("--clamp", type=float, nargs="+", default=[0.0, 100.0])
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--refs", default="out/wp_refs.npz")
    p.add_argument("--csv", default="out/work_precision.csv")
    p.add_argument("--png", default="out/work_precision.png")
    p.add_argument("--no-scipy", action="store_true")
    p.add_argument("--rtols", type=float, nargs="+", default=[1e-6, 1e-8])
    p.add_argument("--levels", nargs="+", default=[f"{s},{m}" for s, m in LEVELS],
                   help="resolutions STEPS,GROWTH_M (default: %(default)s)")
    args = p.parse_args()
    levels = [tuple(int(v) for v in lv.split(",")) for lv in args.levels]
    wp.config.quiet = True
    os.makedirs(os.path.dirname(args.csv) or ".", exist_ok=True)
    refs = dict(np.load(args.refs)) if os.path.exists(args.refs) else {}
    rows = []
    for bu in args.bu:
        for c in args.clamp:
            sc = Scene(bu=bu, clamp=c or None, runs=1, output_times=N_TIMES)
            th, x1 = initial_states(sc)
            q0 = np.concatenate([x1[0], th[0, :1], np.diff(th[0])])
            tt = np.linspace(0.0, sc.t_end, N_TIMES)
            key = f"bu{bu:g}_c{c:g}"
            if key + "_q" not in refs:
                t0 = time.perf_counter()
                refs[key + "_q"], refs[key + "_f"] = solve_reference(q0, 30, sc.gamma, bu, 0.0, c, tt, rtol=1e-10)
                refs[key + "_wall"] = np.array(time.perf_counter() - t0)
                np.savez(args.refs, **refs)
            qr, fr = refs[key + "_q"], refs[key + "_f"]
            thb = np.repeat(th, args.batch, axis=0)
            x1b = np.repeat(x1, args.batch, axis=0)
            for scheme in ("bdf2", "bdf3"):
                for prec in ("float64", "float32"):
                    for steps, m in levels:
                        solver = "chain" if prec == "float64" else "dense"
                        kw = dict(scheme=scheme, steps=steps, growth_m=m, times=N_TIMES, precision=prec,
                                  first_step=api.first_step(sc), clamp_on=c > 0, solver=solver,
                                  newton_test="update")
                        prm = RunParams(bu, 0.0, c, sc.gamma, sc.t_end)
                        simulate(th, x1, prm, **options.split(**{**kw, "steps": 20, "growth_m": 2}),
                                 device=args.device)
                        t0 = time.perf_counter()
                        r = simulate(thb, x1b, prm, **options.split(**kw), device=args.device)
                        wall = (time.perf_counter() - t0) / args.batch
                        ok = r.status[0] == 0
                        e = errors(r.q[0], r.forces[0], qr, fr) if ok else (np.inf,) * 3
                        rows.append(dict(bu=bu, c=c, solver=f"{scheme}-{prec}-{solver}", steps=steps, growth_m=m,
                                         steps_total=r.info["steps_total"], s_per_filament=wall,
                                         err_pos=e[0], err_f0x=e[1], err_modes=e[2], status=int(r.status[0])))
                        print(rows[-1], flush=True)
            if not args.no_scipy:
                for rtol in args.rtols:
                    t0 = time.perf_counter()
                    try:
                        q, f = solve_reference(q0, 30, sc.gamma, bu, 0.0, c, tt, rtol=rtol, atol=1e-9 * rtol,
                                               method="BDF")
                        e = errors(q, f, qr, fr)
                    except RuntimeError:
                        e = (np.inf,) * 3
                    rows.append(dict(bu=bu, c=c, solver=f"scipy-BDF-{rtol:g}", steps="", growth_m="", steps_total="",
                                     s_per_filament=time.perf_counter() - t0, err_pos=e[0], err_f0x=e[1],
                                     err_modes=e[2], status=0))
                    print(rows[-1], flush=True)
            with open(args.csv, "w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=list(rows[0]))
                w.writeheader()
                w.writerows(rows)
    plot(rows, args.png, wp.get_device(args.device).name)


def plot(rows, png, device_name):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenes = sorted({(r["bu"], r["c"]) for r in rows})
    cols = 2
    nrow = (len(scenes) + cols - 1) // cols
    fig, axs = plt.subplots(nrow, cols, figsize=(10, 3.2 * nrow), squeeze=False)
    for ax, (bu, c) in zip(axs.flat, scenes):
        sub = [r for r in rows if r["bu"] == bu and r["c"] == c]
        for solver in sorted({r["solver"] for r in sub}):
            pts = [(r["s_per_filament"], max(r["err_pos"], 1e-12)) for r in sub if r["solver"] == solver
                   and np.isfinite(r["err_pos"])]
            if pts:
                x, y = zip(*pts)
                ax.loglog(x, y, "o-" if not solver.startswith("scipy") else "s", label=solver, ms=4)
        ax.axhline(1e-3, color="0.6", lw=0.8, ls="--")
        ax.set_title(f"Bu = {bu:g}, C = {c:g}", fontsize=9)
        ax.set_xlabel(f"s per filament ({device_name})", fontsize=8)
        ax.set_ylabel("final node error / L", fontsize=8)
    axs.flat[0].legend(fontsize=6)
    for ax in list(axs.flat)[len(scenes):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(png, dpi=120)


if __name__ == "__main__":
    main()
