"""3D against 2D throughput on one device: filament-steps per second (runs x grid steps / wall time of
the stepping, kernels compiled and loaded before timing), same grid, scheme and Newton tolerance.

    python benchmarks/throughput3d.py --device cpu --n 10 20 30 --runs 8 --steps 500 --out docs/throughput3d_cpu.json

2D: engine.simulate (chain solver, the CPU default; also the dense LU as the like-for-like solver);
3D: engine3d.simulate3d, chain solver (O(N), full Newton) with out-of-plane noise on (a genuinely 3D
run) and off (planar start), and the dense LU (simplified Newton) with noise on.  Bu = 10, the paper's
noise, t_final = 0.9 / Bu, records 11; 2D with the update test, as the documented rows.  Feeds
docs/performance.md ("3D filaments against 2D").
"""
import argparse
import json
import platform
import time

import numpy as np

from warp_filament import options
from warp_filament.engine import simulate
from warp_filament.engine3d import simulate3d, start_quaternions
from warp_filament.options import Numerics, RunParams, SaveAt


def case(n, runs, seed=0, var=1e-14, var_z=1e-14):
    rng = np.random.default_rng(seed)
    al = rng.normal(0, np.sqrt(var), (runs, n))
    be = rng.normal(0, np.sqrt(var_z), (runs, n)) if var_z > 0 else np.zeros((runs, n))
    return al, be


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--n", type=int, nargs="+", default=[10, 20, 30])
    ap.add_argument("--runs", type=int, nargs="+", default=[8])
    ap.add_argument("--engines", nargs="+", default=None, help="labels to run (default all), e.g. '2d chain'")
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--bu", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    rows = []

    def save():                                      # after every row: a timed-out run keeps what it measured
        if a.out:
            with open(a.out, "w") as f:
                json.dump(dict(device=a.device, machine=platform.processor() or platform.machine(), bu=a.bu,
                               steps=a.steps, note="wall of simulate() after a warm-up call (compile excluded), best "
                               "of repeats; kernel_: the stepping launches only (result.wall_s, no allocation or "
                               "copies)", rows=rows), f, indent=1)
    def three_d(p0, solver="chain"):                 # 3D: the same grid and records
        return simulate3d(p0, np.zeros((len(p0), 3)), RunParams(a.bu, 0.0, 0.0, 0.5, 0.9 / a.bu),
                          numerics=Numerics(steps=a.steps, growth_m=16, solver=solver), save=SaveAt(times=11),
                          device=a.device)

    def planar(al, solver):                          # 2D: the update test (docs/performance.md's rows)
        return simulate(np.cumsum(al, 1), np.zeros((len(al), 2)), RunParams(a.bu, 0.0, 0.0, 0.5, 0.9 / a.bu),
                        **options.split(steps=a.steps, growth_m=16, times=11, solver=solver, newton_test="update"),
                        device=a.device)
    for n, runs in [(n, runs) for n in a.n for runs in a.runs]:
        for label, fn in [
            ("2d chain", lambda al, be: planar(al, "chain")),
            ("2d dense", lambda al, be: planar(al, "dense")),
            ("3d chain, planar start", lambda al, be: three_d(start_quaternions(al))),
            ("3d chain, 3d noise", lambda al, be: three_d(start_quaternions(al, be))),
            ("3d dense, 3d noise", lambda al, be: three_d(start_quaternions(al, be), "dense"))]:
            if a.engines and label not in a.engines:
                continue
            al, be = case(n, 1)
            fn(al, be)                                   # compile / load
            al, be = case(n, runs, seed=1)
            walls, kwalls, newton, ok, steps = [], [], 0, 0, 0
            for _ in range(a.repeats):
                t0 = time.perf_counter()
                r = fn(al, be)
                walls.append(time.perf_counter() - t0)
                kwalls.append(r.wall_s)
                newton = int(r.newton_max.max())
                ok = int(np.count_nonzero(r.status == 0))
                steps = int(r.info["steps_total"])
            wall, kwall = min(walls), min(kwalls)
            rows.append(dict(n=n, engine=label, runs=runs, steps_total=steps, wall_s=wall, kernel_wall_s=kwall,
                             filament_steps_per_s=runs * steps / wall, us_per_filament_step=1e6 * wall / (runs * steps),
                             kernel_filament_steps_per_s=runs * steps / kwall,
                             newton_max=newton, runs_ok=ok))
            print(f"N={n:3d} runs={runs:7d} {label:24s} {rows[-1]['filament_steps_per_s']:10.4g} filament-steps/s "
                  f"({rows[-1]['us_per_filament_step']:8.1f} us each), newton_max {newton}, ok {ok}/{runs}", flush=True)
            save()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
