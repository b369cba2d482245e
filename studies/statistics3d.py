"""3D class statistics against the precision of the solve, and the unsettled fraction per Bu:
the scene of sweeps/paper_fig6_left_3d.toml (N = 30, a = 0, C = 0, the paper's noise in and out of
the plane, its grid and records) at the given Bu values, R runs each, in one batch per variant.

    python studies/statistics3d.py [--bu 10 800 1200 1800 2800 3000] [--runs 500] [--T 0.9 0.98]
        [--device cuda] [--json docs/statistics3d.json]

Variants: ``float64`` (the reference: the defaults in float64), ``solve32`` (the chain's Newton
elimination in float32 under the float64 residual, ``Kernel.solve32``), ``float32`` (the whole state
in float32), ``update`` (float64 with the update Newton test instead of the default carried one).  For each
variant and Bu: the class counts (``results.class_arrays``: the store's 3D classes), the runs whose
class differs from the float64 run of the same noise, the unsettled fraction and the flagged runs;
for each final time T (t_final = T / Bu) the same.  Feeds docs/results.md ("3D statistics").
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from warp_filament import options, validate
from warp_filament.classify import CLASS_CODES, CLASS_NAMES_3D
from warp_filament.engine3d import simulate3d
from warp_filament.options import RunParams
from warp_filament.results import class_arrays
from warp_filament.scene import initial_states3d
from warp_filament.sweep import _batch_pairs, _sweep_plan, sweep_from_dict

VARIANTS = {"float64": dict(solve32=False), "solve32": dict(solve32=True), "float32": dict(precision="float32"),
            "update": dict(solve32=False, newton_test="update")}


def run_variant(sw, extra, T, device):
    """(point index (runs,), class codes (runs,), status (runs,), wall s) of the sweep's one batch
    with the option keywords ``extra`` and t_final = T / Bu."""
    pi, ri = _batch_pairs(sw, 0)
    _, params, kwargs = _sweep_plan(sw)
    runs, inv = np.unique(ri, return_inverse=True)
    p0, _ = initial_states3d(sw.scene, runs)
    par = params[pi].copy()
    par[:, 4] = T / par[:, 0]                              # (bu, a, C, gamma, t_final)
    t0 = time.perf_counter()
    r = simulate3d(p0[inv], np.zeros((len(pi), 3)), RunParams(*par.T), **options.split(**{**kwargs, **extra}),
                   device=device)
    wall = time.perf_counter() - t0
    return pi, class_arrays(r, sw.scene)["class"], r.status, wall


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sweep", default="sweeps/paper_fig6_left_3d.toml")
    p.add_argument("--bu", type=float, nargs="+", default=[10.0, 800.0, 1200.0, 1800.0, 2800.0, 3000.0])
    p.add_argument("--runs", type=int, default=500)
    p.add_argument("--T", type=float, nargs="+", default=[0.9])
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    p.add_argument("--device", default=None)
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    bus = np.asarray(a.bu, dtype=np.float64)
    d = validate.read_toml(a.sweep, "sweep")
    d["sweep"] = {**d["sweep"], "runs_per_point": a.runs, "batch_runs": len(bus) * a.runs, "axes": {"bu": bus.tolist()}}
    sw = sweep_from_dict(d)
    out = {"sweep": a.sweep, "bu": bus.tolist(), "runs_per_point": a.runs, "rows": []}
    for T in a.T:
        ref = None
        for name in a.variants:
            pi, cls, status, wall = run_variant(sw, VARIANTS[name], T, a.device)
            if name == "float64":
                ref = cls
            for j, bu in enumerate(bus):
                m = pi == j
                row = dict(T=T, variant=name, bu=float(bu), runs=int(m.sum()), wall_s=wall,
                           counts={c: int(np.sum(cls[m] == CLASS_CODES[c])) for c in CLASS_NAMES_3D},
                           flagged=int(np.sum(status[m] != 0)))
                row["unsettled_fraction"] = row["counts"]["unsettled"] / row["runs"]
                if ref is not None:
                    row["class_changes_vs_float64"] = int(np.sum(cls[m] != ref[m]))
                out["rows"].append(row)
                print(json.dumps(row), flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
