"""Trajectory fingerprint: every recorded array of a fixed set of small CPU batches, to show that a
change to the kernels changes no recorded trajectory.

    python bench/trajectory_fingerprint.py --out /tmp/fp_before.npz
    python bench/trajectory_fingerprint.py --out /tmp/fp_after.npz --compare /tmp/fp_before.npz

The scenes cover every solver (chain in separate passes, the fused chain, the on-chip kernel and
its layouts on the CPU device, dense LU with the closed and the column-wise drag Jacobian), the
precisions (float64, float32, mixed), the schemes (bdf1..bdf4), simplified and full Newton, and
every effect (clamp, drive protocols, contact forces on/off, free ends, background flow, thermal
noise, steric contact).  Saved per scene: q (runs, records, N+2), forces (runs, records, 4),
status (runs,), newton_max (runs,), tau (records,), grid (steps+1,).  --compare prints, per scene
and array, "bitwise" or the max abs difference; exit status 1 when any array differs.
With --only NAME... only those scenes are run (a quick check; --compare then skips the others).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))     # this tree's warp_filament, not an installed one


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
BASE = dict(steps=200, growth_m=16, n_times=5, log_times=3, device="cpu")


def scenes():
    """name -> (state function, positional (bu, a, C, gamma, t_final), simulate keywords)."""
    drv = (BU, A, C, 0.5, 0.9 / BU)
    noc = (BU, A, 0.0, 0.5, 0.9 / BU)
    out = {}

    def add(name, args=drv, state=lambda: _noise(N, 3), **kw):
        out[name] = (state, args, {**BASE, **kw})

    add("chain_bdf3", clamp_on=True)
    add("chain_noclamp", args=noc, clamp_on=False)
    add("chain_fullnewton", reuse_jacobian=False)
    for sch in ("bdf1", "bdf2", "bdf4"):
        add(f"chain_{sch}", scheme=sch)
    for prot, tp in (("ramp", 0.3), ("hold", 0.5), ("oscillate", 0.25)):
        add(f"chain_{prot}", protocol=prot, protocol_time=tp)
    add("chain_noforces", forces=False)
    add("fused", fused=True)
    add("fused_ramp_r1", fused=True, storage="global", reuse_first=True, protocol="ramp", protocol_time=0.3)
    add("onchip_f32f", storage="shared")
    add("onchip_f64f", storage="shared", factor_precision="float64", reuse_first=False)
    for lay in ("lean", "lean-global", "lean-t", "lean-global-t", "mid-global-t", "slim-global-t", "thin-global-t"):
        add(f"onchip_{lay}", storage="shared", onchip_layout=lay, protocol="oscillate", protocol_time=0.25)
    for lay in ("mid-global-t", "slim-global-t"):           # the float32 solve after the start, carried test
        add(f"onchip_{lay}_s32", storage="shared", onchip_layout=lay, solve_precision="float32",
            newton_test="carried")
    # an odd N: the on-chip passes take one link per trip
    add("onchip_mid-global-t_n9", state=lambda: _noise(9, 3), storage="shared", onchip_layout="mid-global-t")
    add("dense", solver="dense")
    add("dense_columns", solver="dense", closed_jacobian=False)
    add("dense_fullnewton_hold", solver="dense", reuse_jacobian=False, protocol="hold", protocol_time=0.5)
    add("chain_f32", state=lambda: _shape(N, 3), precision="float32")
    add("fused_f32", state=lambda: _shape(N, 3), precision="float32", fused=True)
    add("onchip_f32", state=lambda: _shape(N, 3), precision="float32", storage="shared")
    for lay in ("mid-global-t", "slim-global-t"):
        add(f"onchip_{lay}_f32", state=lambda: _shape(N, 3), precision="float32", storage="shared",
            onchip_layout=lay, newton_test="carried")
    add("dense_f32", state=lambda: _shape(N, 3), precision="float32", solver="dense")
    add("chain_mixed", precision="mixed", mixed_switch=0.35)
    add("dense_mixed", precision="mixed", mixed_switch=0.35, solver="dense")
    free = (0.0, 0.0, 0.0, 0.5, 1.0)
    bent = lambda: _shape(N, 3, amp=0.3)              # noqa: E731
    add("free", args=free, state=bent, ends="free", first_step=1e-4, log_times=0)
    add("free_shear", args=free, state=bent, ends="free", flow=((0.0, 1.0), (0.0, 0.0)), first_step=1e-4,
        log_times=0)
    add("driven_extension", flow=((0.5, 0.0), (0.0, -0.5)))
    add("free_thermal", args=(0.0, 0.0, 0.0, 0.5, 0.01), state=lambda: _noise(N, 3, var=0.0), ends="free",
        kt=1e-3, scheme="bdf1", first_step=1e-3, noise_seeds=np.array([11, 12, 13]), log_times=0)
    add("driven_thermal_flow", kt=1e-4, scheme="bdf1", flow=((0.0, 0.3), (0.0, 0.0)),
        noise_seeds=np.array([5, 6, 7]))
    n16 = 16
    add("dense_contact", args=(np.array([10.0, 30.0]), np.array([0.0, 0.3]), 0.0, 0.5, 0.9 / np.array([10.0, 30.0])),
        state=lambda: _noise(n16, 2), solver="dense", contact=(0.5 / n16, 1.0), steps=300, clamp_on=False)
    return out


KEYS = ("q", "forces", "status", "newton_max", "tau", "grid")


def run(only=None) -> dict:
    from warp_filament.engine import simulate

    res = {}
    for name, (state, args, kw) in scenes().items():
        if only and name not in only:
            continue
        th, x1 = state()
        t0 = time.perf_counter()
        r = simulate(th, x1, *args, **kw)
        for key in KEYS:
            res[f"{name}/{key}"] = np.asarray(getattr(r, key))
        print(f"{name:24s} status {r.status.tolist()} newton {r.newton_max.tolist()} "
              f"storage {r.info.get('storage')}  {time.perf_counter() - t0:5.1f} s", flush=True)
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
            a, b = new[f"{name}/{key}"], old[f"{name}/{key}"]
            if a.shape != b.shape:
                cells.append(f"shape {a.shape} vs {b.shape}")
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
