"""Default-settings accuracy on the 27 accuracy scenes (Bu in {0.1, 10, 100}, a in {0, 0.5, 1},
C in {0, 1, 100}) against the references of benchmarks/reference_set.py.

    python benchmarks/reference_set.py --out out/references.npz     # once, ~20 min
    python benchmarks/accuracy.py --refs out/references.npz [--device cpu] [--md out/accuracy.md]

Error measures: final node positions (max distance, L); f_0x over the last 90 % of the run
(max |error| / max |reference|, records at tau = 0.1, 0.125, ..., 1).  Targets: 1e-3 L and 1 %.
Runs with the update test, as the documented numbers.  Feeds docs/performance.md ("Accuracy at
default settings").
"""
from __future__ import annotations

import argparse
import itertools

import numpy as np
import warp as wp

from warp_filament import Scene, run
from warp_filament.diagnostics import nodes

BUS, AS, CS = (0.1, 10.0, 100.0), (0.0, 0.5, 1.0), (0.0, 1.0, 100.0)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--refs", default="out/references.npz")
    p.add_argument("--device", default="cpu")
    p.add_argument("--md", default=None)
    args = p.parse_args()
    wp.config.quiet = True
    refs = np.load(args.refs)
    lines = ["| Bu | a | C | final nodes (L) | f_0x (rel.) | Newton max | s |", "|---|---|---|---|---|---|---|"]
    worst = [0.0, 0.0]
    for bu, a, c in itertools.product(BUS, AS, CS):
        key = f"bu{bu:g}_a{a:g}_c{c:g}"
        if key + "_q" not in refs:
            continue
        qr, fr = refs[key + "_q"], refs[key + "_f"]
        r = run(Scene(bu=bu, a=a, clamp=c or None, runs=1, output_times=len(qr), newton_test="update"),
                device=args.device)
        pos = np.abs(nodes(r.q[0, -1]) - nodes(qr[-1])).max()
        late = slice(len(qr) // 10, None)
        force = np.abs(r.forces[0, late, 0] - fr[late, 0]).max() / np.abs(fr[late, 0]).max()
        worst = [max(worst[0], pos), max(worst[1], force)]
        lines.append(f"| {bu:g} | {a:g} | {c:g} | {pos:.1e} | {force:.1e} | {r.newton_max[0]} | {r.wall_s:.2f} |")
        print(lines[-1], flush=True)
    lines.append(f"\nworst: final nodes {worst[0]:.1e} L, f_0x {worst[1]:.1e} (targets 1e-3 L, 1e-2)")
    print(lines[-1])
    if args.md:
        with open(args.md, "w") as f:
            f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
