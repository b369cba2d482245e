"""The 3D physics checks' measured numbers in one JSON (the tests in tests/test_3d_engine.py assert on
the same quantities; this prints their values).  CPU device, chain solver unless stated; the planar
reduction's 2D runs take the update test (the 3D engine accepts on the last correction too).  Feeds
docs/model3d.md ("Checks").

    python studies/physics3d_summary.py --out docs/physics3d_cpu.json
"""
import argparse
import json
import time

import numpy as np
from scipy.integrate import simpson

from warp_filament import options
from warp_filament import reference3d as R3
from warp_filament.engine import simulate
from warp_filament.engine3d import gaussian_start, simulate3d, start_quaternions
from warp_filament.options import Numerics, Physics, Rod, RunParams, SaveAt
from warp_filament.reference import euler_load

N = 30


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    out = {}
    # planar reduction
    rows = []
    for bu, aa, c in [(10.0, 0.3, 1.0), (300.0, 0.0, 100.0)]:
        p0, al = gaussian_start(N, seed=3, var_z=0.0)
        r3 = simulate3d(p0, np.zeros((1, 3)), RunParams(bu, aa, c, 0.5, 0.9 / bu),
                        numerics=Numerics(steps=500, growth_m=16, newton_rtol=1e-13), save=SaveAt(times=11),
                        physics=Physics(clamp_on=True), device="cpu")
        r2 = simulate(np.cumsum(al, axis=1), np.zeros((1, 2)), RunParams(bu, aa, c, 0.5, 0.9 / bu),
                      **options.split(steps=500, growth_m=16, times=11, newton_rtol=1e-13, clamp_on=True,
                                      newton_test="update"), device="cpu")        # update: as the 3D engine accepts
        th2 = np.cumsum(r2.q[0, :, 2:], axis=1)
        th3 = 2 * np.arctan2(r3.p[0, :, :, 3], r3.p[0, :, :, 0])
        d = np.abs(np.mod(th3 - th2 + np.pi, 2 * np.pi) - np.pi).max()
        f3, f2 = r3.forces[0][:, [0, 1, 3, 4]], r2.forces[0]
        rows.append(dict(bu=bu, a=aa, clamp=c, max_angle_diff=float(d),
                         max_force_rel_diff=float((np.abs(f3 - f2).max(axis=1) / np.abs(f2).max(axis=1)).max()),
                         out_of_plane=float(np.abs(r3.p[0, :, :, 1:3]).max())))
    out["planar_vs_2d"] = rows
    # constraint
    bu = 10.0
    p0, _ = gaussian_start(N, seed=4)
    r = simulate3d(p0, np.zeros((1, 3)), RunParams(bu, 0.3, 1.0, 0.5, 0.9 / bu), numerics=Numerics(steps=500, growth_m=16),
                   save=SaveAt(times=51), rod=Rod(twist_ratio=0.7), device="cpu")
    x = r.nodes[0]
    e2e = x[:, -1] - x[:, 0]
    out["constraints"] = dict(end_to_end_error=float(np.abs(e2e - (e2e[0] + np.outer(r.t[0], [-2 * bu, 0, 0]))).max()),
                              link_length_rel_error=float(np.abs(np.linalg.norm(np.diff(x, axis=1), axis=-1) * N - 1).max()),
                              d1_dot_t=float(np.abs(np.einsum("tic,tic->ti", np.diff(x, axis=1) * N, r.d1[0])).max()))
    # Euler, Greenhill
    eu = []
    for c in (0.0, 100.0):
        pc = euler_load(N, c)
        p0, _ = gaussian_start(N)
        for bu_, tf in [(1e-3, 1.0), (1e-4, 10.0)]:
            r = simulate3d(p0, np.zeros((1, 3)), RunParams(bu_, 0.0, c, 0.5, tf), numerics=Numerics(steps=400, growth_m=16),
                           save=SaveAt(times=11), physics=Physics(clamp_on=True), device="cpu")
            eu.append(dict(clamp=c, bu=bu_, force=float(r.forces[0, -1, 0]), discrete_euler_load=pc,
                           excess=float(r.forces[0, -1, 0] / pc - 1)))
    out["euler"] = eu
    gh = []
    p0, _ = gaussian_start(N)
    for m in (0.0, 2.0, 4.0, 5.5):
        for bu_, tf in [(1e-3, 1.0), (1e-4, 10.0)]:
            r = simulate3d(p0, np.zeros((1, 3)), RunParams(bu_, 0.0, 0.0, 0.5, tf), numerics=Numerics(steps=400, growth_m=16),
                           save=SaveAt(times=11), rod=Rod(end_moment=m), device="cpu")
            th = np.pi ** 2 - m * m / 4
            gh.append(dict(moment=m, bu=bu_, force=float(r.forces[0, -1, 0]), greenhill=th,
                           excess=float(r.forces[0, -1, 0] / th - 1)))
    out["greenhill"] = gh
    # energy balance
    eb = []
    for moment in (0.0, 3.0):
        n = 8
        rng = np.random.default_rng(6)
        p0 = start_quaternions(rng.normal(0, 1e-2, n)[None], rng.normal(0, 1e-2, n)[None])
        prm = R3.Params(bu=5.0, a=0.3, clamp=0.0 if moment else 1.0, gamma=0.5, twist_ratio=0.7, spin_drag=1e-2,
                        end_moment=moment)
        r = simulate3d(p0, np.zeros((1, 3)), RunParams(prm.bu, prm.a, prm.clamp, prm.gamma, 0.1),
                       numerics=Numerics(steps=2000, growth_m=32), save=SaveAt(times=401),
                       rod=Rod(twist_ratio=0.7, spin_drag=1e-2, end_moment=moment), device="cpu")
        t = r.t[0]
        e, pw, d = [], [], []
        for j in range(len(t)):
            p, x1 = r.p[0, j], r.nodes[0, j, 0]
            om = R3.rates(p, x1, prm)[0]
            e.append(R3.energy(p, prm))
            d.append(R3.dissipation(p, x1, om, prm))
            pw.append(R3.power_in(p, x1, om, r.forces[0, j, :3], r.forces[0, j, 3:], prm))
        i0 = 40
        lhs = e[-1] - e[i0]
        rhs = simpson(np.array(pw[i0:]) - np.array(d[i0:]), x=t[i0:])
        eb.append(dict(moment=moment, dE=float(lhs), integrated_power_minus_dissipation=float(rhs),
                       rel_mismatch=float(abs(lhs - rhs) / simpson(np.abs(pw[i0:]), x=t[i0:]))))
    out["energy_balance"] = eb
    # convergence order
    n = 8
    rng = np.random.default_rng(5)
    p0 = start_quaternions(rng.normal(0, 1e-3, n)[None], rng.normal(0, 1e-3, n)[None])
    prm = R3.Params(bu=10.0, a=0.5, clamp=1.0, gamma=0.5, twist_ratio=0.7, spin_drag=1e-2)
    T = 0.01
    t0 = time.time()
    ref = R3.solve_reference(p0[0], np.zeros(3), prm, np.array([0.0, T]), rtol=1e-10, atol=1e-14, first_step=1e-12)
    conv = dict(reference_wall_s=time.time() - t0)
    for sch in ("bdf2", "bdf3"):
        errs = []
        for steps, m in [(50, 4), (100, 8), (200, 16), (400, 32)]:
            r = simulate3d(p0, np.zeros((1, 3)), RunParams(prm.bu, prm.a, prm.clamp, prm.gamma, T),
                           numerics=Numerics(scheme=sch, steps=steps, growth_m=m, newton_rtol=1e-13),
                           save=SaveAt(times=2), rod=Rod(twist_ratio=0.7, spin_drag=1e-2), device="cpu")
            errs.append(float(np.abs(r.nodes[0, -1] - ref["nodes"][-1]).max()))
        conv[sch] = dict(steps=[50, 100, 200, 400], errors=errs,
                         orders=np.log2(np.array(errs[:-1]) / np.array(errs[1:])).tolist())
    out["convergence"] = conv
    print(json.dumps(out, indent=1))
    if a.out:
        with open(a.out, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
