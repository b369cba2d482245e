"""Maintainer script: 3D throughput of the checkout on PYTHONPATH at the bench state, for A/B against
another version's checkout (it calls only ``engine.simulate`` and ``engine3d.simulate3d``, which
older versions have too), and one stepping launch for a profiler.

    PYTHONPATH=OTHER_CHECKOUT python tools/bench3d_versions.py --runs 32 --steps 200 [--device cpu]
    PYTHONPATH=.              python tools/bench3d_versions.py --runs 32 --steps 200 [--solve32 1] [--twist-ratio 0.7]
    ncu --profile-from-start off --kernel-name regex:advance --launch-count 1 --section SpeedOfLight ... \\
        python tools/bench3d_versions.py --runs 100000 --profile

The bench state of ``warp-filament bench``: one 2D run buckled at Bu = 10 to t = 0.009, its joint
angles perturbed by 1e-6 per run in the plane and out of it; then uniform steps over 0.02 tau.
Prints one JSON line: filament-steps/s from the stepping kernels' time (``result.wall_s``).
--profile: one launch of 10 steps between cuProfilerStart / cuProfilerStop (CUDA only).
"""
import argparse
import ctypes
import json

import numpy as np
import warp as wp

from warp_filament.engine import simulate
from warp_filament.engine3d import simulate3d, start_quaternions
from warp_filament.options import Kernel, Numerics, Rod, RunParams, SaveAt


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--runs", type=int, default=100000)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--precision", default="float64")
    ap.add_argument("--device", default=None)
    ap.add_argument("--solve32", type=int, default=-1, help="0 / 1: Kernel.solve32 (versions that have it); -1: default")
    ap.add_argument("--twist-ratio", type=float, default=1.0, help="Rod.twist_ratio of the 3D runs")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    dev = a.device or ("cuda" if wp.is_cuda_available() else "cpu")
    n = a.n
    th = np.cumsum(np.random.default_rng(0).normal(0.0, 1e-7, (1, n)), axis=1)
    r = simulate(th, np.zeros((1, 2)), RunParams(10.0, t_final=0.009), numerics=Numerics(steps=200, growth_m=16),
                 save=SaveAt(times=2), device=dev)
    theta = np.cumsum(r.q[0, -1, 2:])
    x1 = np.zeros((a.runs, 3))
    x1[:, :2] = r.q[0, -1, :2]
    rng = np.random.default_rng(1)
    al = np.diff(np.concatenate([[0.0], theta]))[None] + rng.normal(0, 1e-6, (a.runs, n))
    p0 = start_quaternions(al, rng.normal(0, 1e-6, (a.runs, n)))
    kern = {} if a.solve32 < 0 else dict(solve32=bool(a.solve32))

    def go(runs, steps, chunk=250):
        return simulate3d(p0[:runs], x1[:runs], RunParams(10.0, t_final=0.02),
                          numerics=Numerics(steps=steps, growth_m=2, first_step=0.5 / steps, precision=a.precision),
                          save=SaveAt(times=max(2, steps // 100 + 1)), kernel=Kernel(chunk_steps=chunk, **kern),
                          rod=Rod(twist_ratio=a.twist_ratio), device=dev)

    go(8, 20)                                   # compile / load
    if a.profile:
        cu = ctypes.CDLL("libcuda.so.1")
        wp.synchronize()
        cu.cuProfilerStart()
        go(a.runs, 10, chunk=10)
        wp.synchronize()
        cu.cuProfilerStop()
        return 0
    rr = go(a.runs, a.steps)
    steps = rr.info["steps_total"]
    row = dict(device=wp.get_device(dev).name, dimension=3, n=n, runs=a.runs, precision=a.precision, steps=steps,
               solve32=a.solve32, twist_ratio=a.twist_ratio, kernel_s=rr.wall_s,
               filament_steps_per_s=a.runs * steps / rr.wall_s,
               newton_max=int(rr.newton_max.max()), failed=int(np.count_nonzero(rr.status)))
    print(json.dumps(row), flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(row, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
