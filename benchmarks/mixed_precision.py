"""Mixed precision for statistics: float64 through the singular start, float32 after.

    python benchmarks/mixed_precision.py [--bu 1.07 250 3000] [--runs 500] [--steps 4000] [--switch 0.02 [...]]
        [--rtol32 R] [--fp64-steps 8000] [--device cpu] [--json docs/mixed_precision.json]

For each Bu the same ``--runs`` initial states (the paper's noise, seed 0, a = 0, C = 0, N = 30, bdf3,
``--steps`` uniform steps + the geometric start, 51 records) are integrated in float64 and with
``precision = "mixed"`` (float64 up to rescaled time ``--switch``, then the state converted and the
run continued in float32: plain float32 flags paper-noise starts as singular).  Each run is
classified; the table gives the class counts, the runs whose class differs from float64 with the
95 % Wilson interval of that fraction, the largest final node difference, and the wall time of each.
Several ``--switch`` values give one row each; ``--fp64-steps S`` adds a row comparing float64 at S
steps with float64 at ``--steps`` (how many classes a truncation change alone moves, for scale);
``--onchip`` and ``--solve32`` add rows of the on-chip kernel (float64 state; float64 or float32
Newton linear algebra after the first --switch).  Every run takes the update test, as the documented
numbers.  Feeds docs/performance.md ("Single and mixed precision").
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from warp_filament import Scene, run
from warp_filament.classify import CLASS_NAMES, classify
from warp_filament.diagnostics import nodes
from warp_filament.stats import changed_fraction


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bu", type=float, nargs="+", default=[1.07, 250.0, 3000.0])
    p.add_argument("--runs", type=int, default=500)
    p.add_argument("--steps", type=int, default=4000)
    p.add_argument("--switch", type=float, nargs="+", default=[0.02])
    p.add_argument("--fp64-steps", type=int, default=None)
    p.add_argument("--onchip", action="store_true",
                   help="add a row: float64 state on the on-chip kernel with a float64 solve")
    p.add_argument("--solve32", action="store_true",
                   help="add a row: the on-chip kernel, float64 state and residual, the Newton linear algebra in "
                        "float32 after the first --switch (Kernel.solve32)")
    p.add_argument("--rtol32", type=float, default=None, help="Newton tolerance after the switch (default 1e-5)")
    p.add_argument("--device", default=None)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    rows = []
    print("| Bu | variant | float64 (flip/loop/knot/unsettled) | variant's | changed (95 % CI) | max final node diff (L) "
          "| wall float64 / variant (s) |")
    print("|---|---|---|---|---|---|---|")
    for bu in args.bu:
        sc = Scene(bu=bu, runs=args.runs, seed=0, steps=args.steps, output_times=51, newton_test="update")
        t0 = time.perf_counter()
        r64 = run(Scene(**{**sc.to_dict(), "precision": "float64"}), device=args.device)
        w64 = time.perf_counter() - t0
        c64 = classify(r64.tau, r64.q, r64.status)[0]
        others = [(f"mixed, switch {sw:g}", lambda sw=sw: _mixed(sc, sw, args.device, args.rtol32)) for sw in args.switch]
        if args.fp64_steps:
            others.append((f"float64, {args.fp64_steps} steps",
                           lambda: run(Scene(**{**sc.to_dict(), "steps": args.fp64_steps}), device=args.device)))
        if args.onchip:
            others.append(("float64, on-chip, float64 solve",
                           lambda: _mixed(sc, None, args.device, variant="onchip", solve32=False)))
        if args.solve32:
            others.append((f"float64, on-chip, float32 solve after {args.switch[0]:g}",
                           lambda: _mixed(sc, None, args.device, variant="onchip", solve32=True,
                                          mixed_switch=args.switch[0])))
        for label, make in others:
            t0 = time.perf_counter()
            rm = make()
            wm = time.perf_counter() - t0
            cm = classify(rm.tau, rm.q, rm.status)[0]
            ch = changed_fraction(c64, cm)
            ok = (r64.status == 0) & (rm.status == 0)
            dmax = float(np.abs(nodes(rm.q[ok, -1]) - nodes(r64.q[ok, -1])).max()) if ok.any() else float("nan")
            row = {"bu": bu, "runs": args.runs, "variant": label, "switch_tau": rm.info.get("mixed_switch_tau"),
                   "rtol32": args.rtol32, "device": r64.device,
                   "float64": {n: int(np.sum(c64 == i)) for i, n in enumerate(CLASS_NAMES)},
                   "mixed": {n: int(np.sum(cm == i)) for i, n in enumerate(CLASS_NAMES)},
                   "flagged": int(np.sum(rm.status != 0)),
                   "changed": ch.changed, "changed_fraction": ch.fraction, "changed_ci95": [ch.low, ch.high],
                   "max_final_node_diff": dmax, "wall_float64_s": w64, "wall_mixed_s": wm}
            rows.append(row)
            fmt = lambda c: " / ".join(str(c[n]) for n in CLASS_NAMES)  # noqa: E731
            print(f"| {bu:g} | {label} | {fmt(row['float64'])} | {fmt(row['mixed'])} | {ch.changed} = "
                  f"{100 * ch.fraction:.1f} % ({100 * ch.low:.1f} - {100 * ch.high:.1f}) | {dmax:.1e} | "
                  f"{w64:.1f} / {wm:.1f} |", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


def _mixed(sc, switch, device, rtol32=None, **engine):
    """precision "mixed" switching at ``switch`` (None: float64 throughout); engine: more flat option
    keywords of ``options`` (variant, solve32, mixed_switch)."""
    from warp_filament import options
    from warp_filament.api import first_step, noise_seeds, run_params, simulate_kwargs
    from warp_filament.engine import simulate
    from warp_filament.options import RunParams
    from warp_filament.scene import initial_states

    th, x1 = initial_states(sc)
    prec = "float64" if switch is None else "mixed"
    kw = simulate_kwargs(Scene(**{**sc.to_dict(), "precision": prec}), first_step=first_step(sc), steps=sc.n_steps)
    kw.update(engine)
    extra = {} if switch is None else dict(mixed_switch=switch, mixed_newton_rtol=rtol32)
    return simulate(th, x1, RunParams(*run_params(sc), seeds=noise_seeds(sc, np.arange(sc.runs))),
                    **options.split(**kw, **extra), device=device)


if __name__ == "__main__":
    main()
