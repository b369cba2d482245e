"""Maintainer script: every recorded array of a fixed set of small CPU batches, to show that a change
to the engine or the kernels changes no recorded trajectory (run it before and after the change).

    python tools/trajectory_fingerprint.py --out before.npz
    python tools/trajectory_fingerprint.py --out after.npz --compare before.npz [--only NAME ...]

The scenes cover every kernel variant (the unfused chain, the fused chain in global memory, the
on-chip kernel with the float64 and the float32 solve, odd N, dense LU with the closed and the
column-wise drag Jacobian), the precisions (float64, float32, mixed), the schemes (bdf1..bdf4), the
Newton tests, simplified and full Newton, every effect (clamp, drive protocols, contact forces on and
off, free ends, background flow, thermal noise, steric contact, body force) and the 3D engine (chain
and dense, free and held twist, planar and 3D starts).  Saved per scene: q (2D) or p (3D) records,
forces, status, newton_max, tau, grid, the settle state.  --compare prints, per scene and array,
"bitwise" or the largest difference; exit status 1 when any array differs.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))     # this checkout's warp_filament


def _noise(n, runs, seed=1, var=1e-14):
    """(theta0 (runs, n), x1 (runs, 2)): the paper's noise, one stream per run."""
    th = np.stack([np.cumsum(np.random.default_rng([seed, i]).normal(0.0, np.sqrt(var), n)) for i in range(runs)])
    return th, np.zeros((runs, 2))


def _shape(n, runs, amp=0.05):
    """A bent start that float32 can resolve: theta = amp (sin pi s + per-run offset), (runs, n)."""
    s = (np.arange(n) + 0.5) / n
    th = np.stack([amp * (1.0 + 0.3 * i) * np.sin(np.pi * s) + 0.01 * i for i in range(runs)])
    return th, np.zeros((runs, 2))


N = 10                       # h = 1/N inexact in binary, so that a reordered product shows
BU, A, C = np.array([10.0, 30.0, 3.0]), np.array([0.3, 0.0, 1.0]), np.array([1.0, 100.0, 0.0])
BASE = dict(steps=200, growth_m=16, times=5, log_times=3)


def scenes():
    """name -> (state function, RunParams arguments (bu, a, C, gamma, t_final), option keywords)."""
    drv = (BU, A, C, 0.5, 0.9 / BU)
    noc = (BU, A, 0.0, 0.5, 0.9 / BU)
    out = {}

    def add(name, args=drv, state=lambda: _noise(N, 3), **kw):
        out[name] = (state, args, {**BASE, **kw})

    add("chain_bdf3", clamp_on=True)
    add("chain_noclamp", args=noc, clamp_on=False)
    add("chain_fullnewton", reuse_jacobian=False)
    for test in ("update", "rate", "carried"):
        add(f"chain_{test}", newton_test=test)
    for sch in ("bdf1", "bdf2", "bdf4"):
        add(f"chain_{sch}", scheme=sch)
    for prot, tp in (("ramp", 0.3), ("hold", 0.5), ("oscillate", 0.25)):
        add(f"chain_{prot}", protocol=prot, protocol_time=tp)
    add("chain_noforces", forces=False)
    add("global", variant="global")
    add("global_ramp", variant="global", protocol="ramp", protocol_time=0.3)
    add("onchip", variant="onchip", solve32=False, protocol="oscillate", protocol_time=0.25)
    add("onchip_s32", variant="onchip", solve32=True)
    add("onchip_n9", state=lambda: _noise(9, 3), variant="onchip")       # an odd N: one link per trip
    add("dense", solver="dense")
    add("dense_columns", solver="dense", closed_jacobian=False)
    add("dense_fullnewton_hold", solver="dense", reuse_jacobian=False, protocol="hold", protocol_time=0.5)
    add("chain_f32", state=lambda: _shape(N, 3), precision="float32")
    add("global_f32", state=lambda: _shape(N, 3), precision="float32", variant="global")
    add("onchip_f32", state=lambda: _shape(N, 3), precision="float32", variant="onchip")
    add("dense_f32", state=lambda: _shape(N, 3), precision="float32", solver="dense")
    add("chain_mixed", precision="mixed", mixed_switch=0.35)
    add("dense_mixed", precision="mixed", mixed_switch=0.35, solver="dense")
    free = (0.0, 0.0, 0.0, 0.5, 1.0)
    bent = lambda: _shape(N, 3, amp=0.3)              # noqa: E731
    add("free", args=free, state=bent, ends="free", first_step=1e-4, log_times=0)
    add("free_shear", args=free, state=bent, ends="free", flow=((0.0, 1.0), (0.0, 0.0)), first_step=1e-4,
        log_times=0)
    add("free_body_force", args=free, state=bent, ends="free", body_force=(0.3, -1.0), first_step=1e-4, log_times=0)
    add("driven_body_force", body_force=(0.0, -20.0))
    add("driven_extension", flow=((0.5, 0.0), (0.0, -0.5)))
    add("free_thermal", args=(0.0, 0.0, 0.0, 0.5, 0.01, np.array([11, 12, 13])), state=lambda: _noise(N, 3, var=0.0),
        ends="free", kt=1e-3, scheme="bdf1", first_step=1e-3, log_times=0)
    add("driven_thermal_flow", args=drv + (np.array([5, 6, 7]),), kt=1e-4, scheme="bdf1",
        flow=((0.0, 0.3), (0.0, 0.0)))
    n16 = 16
    add("dense_contact", args=(np.array([10.0, 30.0]), np.array([0.0, 0.3]), 0.0, 0.5, 0.9 / np.array([10.0, 30.0])),
        state=lambda: _noise(n16, 2), solver="dense", contact=(0.5 / n16, 1.0), steps=300, clamp_on=False)
    return out


def scenes3d():
    """name -> (start quaternions p0 (runs, N, 4), simulate3d's options as flat keywords, n_times for
    SaveAt.times, and device)."""
    from warp_filament.engine3d import start_quaternions

    rng = np.random.default_rng(3)
    alpha, beta = rng.normal(0.0, 1e-7, (3, N)), rng.normal(0.0, 1e-7, (3, N))
    p3, pplanar = start_quaternions(alpha, beta), start_quaternions(alpha, np.zeros_like(alpha))
    base = dict(steps=200, growth_m=16, n_times=5, device="cpu")
    return {"3d_chain": (p3, base), "3d_chain_planar": (pplanar, base),
            "3d_chain_held": (p3, {**base, "twist_bc": "held"}),
            "3d_chain_moment": (p3, {**base, "end_moment": 2.0}),
            "3d_dense": (p3, {**base, "solver": "dense"}),
            "3d_chain_f32": (start_quaternions(0.05 * np.sin(np.linspace(0.1, 3.0, N))[None].repeat(3, 0)
                                               + 0.01 * np.arange(3)[:, None], 0.02 * np.ones((3, N))),
                             {**base, "precision": "float32"})}


KEYS = ("records", "forces", "status", "newton_max", "tau", "grid", "settle")


def _arrays(r) -> dict:
    return {"records": getattr(r, "q", getattr(r, "p", None)), "forces": r.forces, "status": r.status,
            "newton_max": r.newton_max, "tau": r.tau, "grid": r.grid,
            "settle": getattr(r, "settle_q", getattr(r, "settle_nodes", np.zeros(0)))}


def run(only=None) -> dict:
    from warp_filament import options
    from warp_filament.engine import simulate
    from warp_filament.engine3d import simulate3d
    from warp_filament.options import RunParams

    res = {}
    jobs = [(name, "2d", spec) for name, spec in scenes().items()] + \
           [(name, "3d", spec) for name, spec in scenes3d().items()]
    for name, dim, spec in jobs:
        if only and name not in only:
            continue
        t0 = time.perf_counter()
        if dim == "2d":
            state, args, kw = spec
            th, x1 = state()
            r = simulate(th, x1, RunParams(*args), **options.split(**kw), device="cpu")
        else:
            p0, kw = spec
            kw = dict(kw)
            device = kw.pop("device")
            kw["times"] = kw.pop("n_times")          # the scene's keywords, sorted into the options
            r = simulate3d(p0, np.zeros((p0.shape[0], 3)), RunParams(BU, A, C, 0.5, 0.9 / BU), **options.split(**kw),
                           device=device)
        for key, value in _arrays(r).items():
            res[f"{name}/{key}"] = np.asarray(value)
        print(f"{name:24s} status {r.status.tolist()} newton {r.newton_max.tolist()} "
              f"{r.info.get('variant', '')}  {time.perf_counter() - t0:5.1f} s", flush=True)
    return res


def compare(new: dict, old: dict) -> bool:
    """Prints the table (markdown); True when every array of every scene in both is bitwise equal."""
    same = True
    names = sorted({k.split("/")[0] for k in new} & {k.split("/")[0] for k in old})
    print("| scene | " + " | ".join(KEYS) + " |")
    print("|---" * (len(KEYS) + 1) + "|")
    for name in names:
        cells = []
        for key in KEYS:
            a, b = new.get(f"{name}/{key}"), old.get(f"{name}/{key}")
            if a is None or b is None or a.shape != b.shape:
                cells.append("missing" if a is None or b is None else f"shape {a.shape} vs {b.shape}")
                same = False
            elif a.tobytes() == b.tobytes():
                cells.append("bitwise")
            else:
                same = False
                d = np.abs(a.astype(np.float64) - b.astype(np.float64))
                both_nan = np.isnan(a.astype(float)) & np.isnan(b.astype(float))
                cells.append(f"max |diff| {np.nanmax(np.where(both_nan, 0.0, d)):.3g}")
        print(f"| {name} | " + " | ".join(cells) + " |")
    missing = sorted({k.split("/")[0] for k in old} - {k.split("/")[0] for k in new})
    if missing:
        print("not run here:", ", ".join(missing))
    return same


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="npz file to write")
    p.add_argument("--compare", help="npz file of an earlier run to compare against")
    p.add_argument("--only", nargs="*", help="run only these scenes")
    args = p.parse_args(argv)
    import warp as wp

    wp.config.quiet = True
    import warp_filament

    print("warp_filament from", Path(warp_filament.__file__).parent)
    res = run(args.only)
    np.savez(args.out, **res)
    if args.compare:
        with np.load(args.compare) as f:
            old = {k: f[k] for k in f.files}
        return 0 if compare(res, old) else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
