"""Cost of each effect: time per filament-step with the effect compiled out, compiled in but
inactive, and active, side by side in one run (interleaved, best of --repeat).

    python benchmarks/effects_cost.py [--device cpu] [--runs 64] [--steps 200]

Effects (warp_filament/effects.py): the clamp torque, a drive protocol (hold with
protocol_time = 1: the constant drive through the protocol tables, and a ramp), the contact-force
output (a record every 10 steps here, so that the rate solve at records is visible; the default
cadence records far less often), steric contact (dense solver only, so against the dense base; the
noise start has no touching pair, so this is the cost of the pair search; touching pairs add their
Hessian, see studies/contact_classes.py), a uniform body force (transverse, 10 E_b / L^3).  The
base row is the kernel with every effect compiled out.  Feeds docs/performance.md ("Effects").
"""
from __future__ import annotations

import argparse
import json

import numpy as np
import warp as wp

from warp_filament import options
from warp_filament.engine import simulate
from warp_filament.options import RunParams


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--device", default="cpu")
    p.add_argument("--runs", type=int, default=64)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeat", type=int, default=3)
    a = p.parse_args()
    wp.config.quiet = True
    q = np.random.default_rng(0).normal(0.0, 1e-7, (a.runs, 30))
    th, x1 = np.cumsum(q, axis=1), np.zeros((a.runs, 2))
    base = dict(clamp=0.0, clamp_on=False, forces=False, protocol="constant", protocol_time=None)
    configs = {
        "base (every effect compiled out)": {},
        "clamp compiled in, C = 0": dict(clamp_on=True),
        "clamp C = 1": dict(clamp=1.0, clamp_on=True),
        "protocol tables, hold at tau = 1 (= constant)": dict(protocol="hold", protocol_time=1.0),
        "protocol ramp over 0.3": dict(protocol="ramp", protocol_time=0.3),
        "contact forces at every record": dict(forces=True),
        "dense solver, every effect compiled out": dict(solver="dense"),
        "dense + steric contact compiled in (no pair touching)": dict(solver="dense", contact=(1 / 60, 1.0)),
        "body force (0, -10)": dict(body_force=(0.0, -10.0)),
    }
    n_times = a.steps // 10 + 1

    def go(cfg, runs, steps, growth_m, n_times):
        kw = {**base, **cfg}
        c = kw.pop("clamp")
        return simulate(th[:runs], x1[:runs], RunParams(10.0, 0.0, c, 0.5, 0.09),
                        **options.split(steps=steps, growth_m=growth_m, times=n_times, newton_test="update", **kw),
                        device=a.device)

    for cfg in configs.values():                                 # compile first
        go(cfg, 2, 20, 2, 2)
    best = {k: np.inf for k in configs}
    for _ in range(a.repeat):
        for name, cfg in configs.items():
            r = go(cfg, a.runs, a.steps, 2, n_times)
            best[name] = min(best[name], r.wall_s / (a.runs * r.info["steps_total"]))
    t0 = best["base (every effect compiled out)"]
    for name, t in best.items():
        print(json.dumps({"config": name, "us_per_filament_step": t * 1e6, "ratio": t / t0,
                          "device": wp.get_device(a.device).name}))


if __name__ == "__main__":
    main()
