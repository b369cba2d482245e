"""One ``advance`` launch per solver for Nsight Compute: a bench batch (buckled Bu = 10 state, N = 30,
1e5 runs, 100 steps in one launch), each solver warmed up first, the profiled region between
cuProfilerStart/Stop.  On the device:

    ncu --profile-from-start off -k regex:advance --section SpeedOfLight ... \\
        python3 bench/onchip_ncu.py --solvers chain-fused chain-onchip
"""
from __future__ import annotations

import argparse
import ctypes

import numpy as np
import warp as wp

from warp_filament.benchmark import SOLVER_KW, buckled
from warp_filament.engine import simulate


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--device", default=None)
    p.add_argument("--runs", type=int, default=100000)
    p.add_argument("--n", type=int, default=30)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--precision", default="float64")
    p.add_argument("--solvers", nargs="+", default=["chain-fused", "chain-onchip"])
    p.add_argument("--newton-test", default="update", help="the Newton acceptance test (validate.NEWTON_TESTS)")
    a = p.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    dev = a.device or ("cuda" if wp.is_cuda_available() else "cpu")
    cuda = ctypes.CDLL("libcuda.so.1") if dev.startswith("cuda") else None
    th0, x10 = buckled(1, a.n, dev, a.precision, "chain")
    th = th0 + np.random.default_rng(1).normal(0.0, 1e-6, (a.runs, a.n))
    x1 = np.repeat(x10, a.runs, axis=0)
    kw = dict(steps=a.steps, growth_m=2, first_step=0.5 / a.steps, n_times=2, device=dev, precision=a.precision,
              chunk_steps=a.steps, newton_test=a.newton_test)
    for s in a.solvers:
        simulate(th[:64], x1[:64], 10.0, 0.0, 0.0, 0.5, 0.02, **kw, **SOLVER_KW[s])      # load the modules
        if cuda is not None:
            wp.synchronize_device(dev)
            cuda.cuProfilerStart()
        r = simulate(th, x1, 10.0, 0.0, 0.0, 0.5, 0.02, **kw, **SOLVER_KW[s])
        if cuda is not None:
            wp.synchronize_device(dev)
            cuda.cuProfilerStop()
        print(s, r.info["storage"], r.info["block_dim"], f"kernel {r.wall_s:.4f} s",
              f"{a.runs * a.steps / r.wall_s:.3e} filament-steps/s", "failed", int(np.count_nonzero(r.status)), flush=True)


if __name__ == "__main__":
    main()
